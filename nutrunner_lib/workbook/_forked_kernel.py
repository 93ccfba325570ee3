"""The process a forked kernel's manager sees: it asks the kernel parent for a kernel and stands in.

Run as ``python -I -S _forked_kernel.py SOCKET -f CONNECTION_FILE`` (the standard library only,
so that it starts in a few milliseconds). It sends the kernel parent (:mod:`.kernels`) its
arguments, folder and environment, and its standard streams; the parent forks a kernel that
uses them. This process then passes every signal its manager sends (an interrupt is SIGINT) on
to the kernel's process group, and ends with the kernel's exit status when the parent says the
kernel ended. Killed, it ends the kernel: the parent sees its connection close and kills the
kernel's group. Where the parent declines (another folder or environment) or cannot be
reached, this process becomes a kernel started the usual way (``python -m ipykernel_launcher``).
"""
import json
import os
import signal
import socket
import struct
import sys


def _usual(args) -> None:
    """Become a kernel started the usual way (never returns)."""
    os.execv(sys.executable, [sys.executable, "-m", "ipykernel_launcher", *args])


def _line(stream) -> str:
    """One line from the parent (buffered: two may come in one packet); "" once it closed."""
    try:
        return stream.readline().decode().strip()
    except OSError:
        return ""


def main(argv) -> int:
    path, args = argv[0], argv[1:]
    conn = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    try:
        conn.connect(path)
        request = json.dumps({"argv": args, "cwd": os.getcwd(),
                              "env": dict(os.environ)}).encode()
        socket.send_fds(conn, [struct.pack("!I", len(request)) + request], [0, 1, 2])
        stream = conn.makefile("rb")
        reply = _line(stream)
    except OSError:
        reply = ""
    if not reply.startswith("pid "):     # declined, or no parent to ask: the usual kernel
        conn.close()
        _usual(args)
    pid = int(reply.split()[1])

    def forward(signum, _frame):
        try:
            os.killpg(pid, signum)     # the kernel leads its own group, as a usual kernel's
        except OSError:                # (not yet, in its first instant): the kernel alone
            try:
                os.kill(pid, signum)
            except OSError:
                pass

    for name in ("SIGINT", "SIGTERM", "SIGHUP", "SIGQUIT", "SIGUSR1", "SIGUSR2"):
        signal.signal(getattr(signal, name), forward)
    ended = _line(stream)             # "exit CODE" when the kernel ends
    if ended.startswith("exit "):
        code = int(ended.split()[1])
        return code if code >= 0 else 128 - code
    return 1


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
