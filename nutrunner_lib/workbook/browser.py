"""The browser that prints the report's PDF: where to find it, and how it prints.

Any Chromium-based browser prints: Chromium, Google Chrome, Microsoft Edge, or the Chromium
that ``playwright install chromium`` downloads. :func:`find_browser` looks, in this order, at
``--browser PATH``, the environment variable ``NUTRUNNER_BROWSER``, the programs on ``PATH``,
the usual install places of the platform (Linux, macOS, Windows) and Playwright's own cache.
Printing goes through Playwright (the DevTools protocol): A4 or Letter, a footer with the page
number and the commit, a document outline, and no request outside the page.
"""
from __future__ import annotations

import contextlib
import os
import shutil
import sys
from dataclasses import dataclass
from pathlib import Path

from .notebooks import optional

__all__ = ["ENV_VAR", "BrowserNotFound", "find_browser", "candidates", "PAPER", "Printer"]

ENV_VAR = "NUTRUNNER_BROWSER"
#: Programs looked up on PATH, in order.
NAMES = ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable", "chrome",
         "microsoft-edge", "microsoft-edge-stable", "msedge")
#: Paper sizes for the browser (its own "A4" is 8.27 x 11.7 in, a point taller than ISO A4).
PAPER = {"a4": {"width": "210mm", "height": "297mm"}, "letter": {"format": "Letter"}}


class BrowserNotFound(RuntimeError):
    """No Chromium-based browser was found (or the one named is not a program)."""


def _playwright_cache(system: str, environ, home: Path) -> Path:
    if environ.get("PLAYWRIGHT_BROWSERS_PATH") not in (None, "", "0"):
        return Path(environ["PLAYWRIGHT_BROWSERS_PATH"])
    if system == "win32":
        return Path(environ.get("LOCALAPPDATA", home / "AppData" / "Local")) / "ms-playwright"
    if system == "darwin":
        return home / "Library" / "Caches" / "ms-playwright"
    return Path(environ.get("XDG_CACHE_HOME", home / ".cache")) / "ms-playwright"


def candidates(system: str | None = None, environ=None, home: Path | None = None,
               root: Path = Path("/")) -> list[Path]:
    """The usual install places of Chromium, Chrome and Edge, most common first.

    ``system`` takes ``sys.platform`` values (``linux``, ``darwin``, ``win32``); Playwright's
    browsers come last (newest first). ``root`` prefixes the absolute places of Linux and
    macOS (tests use a temporary folder).
    """
    system = system or sys.platform
    environ = os.environ if environ is None else environ
    home = Path(home or environ.get("HOME") or environ.get("USERPROFILE") or Path.home())
    places: list[Path] = []
    if system == "win32":
        bases = [environ.get(v) for v in ("PROGRAMFILES", "PROGRAMFILES(X86)", "LOCALAPPDATA")]
        for base in filter(None, bases):
            for rel in (("Google", "Chrome", "Application", "chrome.exe"),
                        ("Microsoft", "Edge", "Application", "msedge.exe"),
                        ("Chromium", "Application", "chrome.exe")):
                places.append(Path(base).joinpath(*rel))
        pattern = ("chromium-*", "chrome-win*", "chrome.exe")
    elif system == "darwin":
        for apps in (root / "Applications", home / "Applications"):
            for app, exe in (("Google Chrome", "Google Chrome"), ("Chromium", "Chromium"),
                             ("Microsoft Edge", "Microsoft Edge"),
                             ("Google Chrome Canary", "Google Chrome Canary")):
                places.append(apps / f"{app}.app" / "Contents" / "MacOS" / exe)
        pattern = ("chromium-*", "chrome-mac*", "*.app/Contents/MacOS/*")
    else:
        for folder in ("usr/bin", "usr/local/bin", "snap/bin", "opt/google/chrome",
                       "opt/microsoft/msedge", "usr/lib/chromium"):
            for name in (*NAMES, "chrome"):
                places.append(root / folder / name)
        pattern = ("chromium-*", "chrome-linux*", "chrome")
    cache = _playwright_cache(system, environ, home)
    if cache.is_dir():
        versions = sorted(cache.glob(pattern[0]), key=lambda p: p.name, reverse=True)
        for v in versions:
            places.extend(sorted(v.glob(f"{pattern[1]}/{pattern[2]}")))
    return places


def _is_program(path: Path, system: str) -> bool:
    return path.is_file() and (system == "win32" or os.access(path, os.X_OK))


def find_browser(explicit: str | os.PathLike | None = None, *, system: str | None = None,
                 environ=None, home: Path | None = None, root: Path = Path("/"),
                 which=shutil.which) -> Path:
    """The browser that prints the PDF.

    Parameters
    ----------
    explicit : path, optional
        ``--browser PATH``; it must be a program.
    system, environ, home, root, which
        The platform, environment, home folder, file-system root and ``PATH`` look-up to
        search (defaults: this machine's).

    Raises
    ------
    BrowserNotFound
        With a one-line message that says what was looked for and how to name a browser.
    """
    system = system or sys.platform
    environ = os.environ if environ is None else environ
    for given, label in ((explicit, "--browser"), (environ.get(ENV_VAR), ENV_VAR)):
        if given:
            path = Path(given).expanduser()
            if _is_program(path, system):
                return path
            found = which(str(given))
            if found:
                return Path(found)
            raise BrowserNotFound(f"{label}: {str(given)!r} is not a program (expected the "
                                  f"path of Chromium, Google Chrome or Microsoft Edge)")
    for name in NAMES:
        found = which(name)
        if found:
            return Path(found)
    for place in candidates(system, environ, home, root):
        if _is_program(place, system):
            return place
    raise BrowserNotFound(f"no Chromium, Google Chrome or Microsoft Edge found; install one, "
                          f"or name it with --browser PATH or the environment variable "
                          f"{ENV_VAR}")


@dataclass
class Printer:
    """A headless browser that prints HTML files to PDF; use as a context manager.

    Nothing but ``file:`` and ``data:`` URLs is loaded: every other request is refused.
    """

    executable: Path
    paper: str = "a4"
    footer: str = ""

    def __post_init__(self):
        if self.paper not in PAPER:
            raise ValueError(f"paper: expected one of {sorted(PAPER)}, got {self.paper!r}")

    def __enter__(self):
        sync = optional("playwright.sync_api", extra="report")
        self._stack = contextlib.ExitStack()
        try:
            pw = self._stack.enter_context(sync.sync_playwright())
            self._browser = pw.chromium.launch(executable_path=str(self.executable),
                                               args=["--disable-gpu"])
            self._stack.callback(self._browser.close)
            context = self._browser.new_context()
            context.route("**/*", lambda route: route.continue_()
                          if route.request.url.startswith(("file:", "data:"))
                          else route.abort())
            self._page = context.new_page()
        except BaseException:
            self._stack.close()
            raise
        return self

    def __exit__(self, *exc):
        self._stack.close()

    def print(self, html_path: Path, pdf_path: Path, draft: bool = False) -> None:
        """Print one HTML file to a PDF file.

        A ``draft`` (for the page numbers of its destinations only) has the same layout
        without the tags and the outline, about a third quicker.
        """
        self._page.goto(Path(html_path).resolve().as_uri(), wait_until="load")
        footer = (f"<div style='font-family: DejaVu Sans, Arial, sans-serif; font-size: 9pt; "
                  f"font-variant-ligatures: none; "
                  f"color: #444; width: 100%; margin: 0 15mm; display: flex; "
                  f"justify-content: space-between'><span>{self.footer}</span>"
                  f"<span><span class='pageNumber'></span> / <span class='totalPages'></span>"
                  f"</span></div>")
        self._page.pdf(path=str(pdf_path), **PAPER[self.paper],
                       margin={"top": "15mm", "bottom": "17mm", "left": "15mm",
                               "right": "15mm"},
                       display_header_footer=True, header_template="<span></span>",
                       footer_template=footer, print_background=True, outline=not draft,
                       tagged=not draft)
