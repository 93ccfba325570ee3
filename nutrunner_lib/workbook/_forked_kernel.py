"""The process a forked kernel's manager sees: it asks the kernel parent for a kernel and stands in.

Run as ``python -I -S _forked_kernel.py SOCKET -f CONNECTION_FILE`` (the standard library only,
so that it starts in a few milliseconds). It sends the kernel parent (:mod:`.kernels`) its
arguments, folder and environment, and its standard streams; the parent forks a kernel that
uses them. This process then passes on every signal its manager sends (an interrupt is SIGINT)
and ends when the kernel ends. The kernel ends when this process does, even killed: it watches
the connection this process holds.
"""
import json
import os
import signal
import socket
import struct
import sys


def main(argv) -> int:
    path, args = argv[0], argv[1:]
    conn = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    try:
        conn.connect(path)
    except OSError as exc:
        print(f"forked kernel: no kernel parent at {path}: {exc}", file=sys.stderr)
        return 1
    request = json.dumps({"argv": args, "cwd": os.getcwd(), "env": dict(os.environ)}).encode()
    socket.send_fds(conn, [struct.pack("!I", len(request)) + request], [0, 1, 2])
    reply = b""
    while not reply.endswith(b"\n"):
        chunk = conn.recv(64)
        if not chunk:
            print("forked kernel: the kernel parent closed before starting a kernel",
                  file=sys.stderr)
            return 1
        reply += chunk
    pid = int(reply)

    def forward(signum, _frame):
        try:
            os.kill(pid, signum)
        except ProcessLookupError:
            pass

    for name in ("SIGINT", "SIGTERM", "SIGHUP", "SIGQUIT", "SIGUSR1", "SIGUSR2"):
        signal.signal(getattr(signal, name), forward)
    while True:                     # the kernel's end closes its copy of the connection
        try:
            if not conn.recv(64):
                return 0
        except InterruptedError:
            continue


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
