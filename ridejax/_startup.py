"""The ``ridejax`` console script's first act: a Ctrl-C while the package still imports.

``import ridejax`` imports JAX, which takes seconds; a Ctrl-C in that time would raise
KeyboardInterrupt inside the import (a traceback) or inside one of JAX's garbage-collector
callbacks (printed as "Exception ignored" and lost: the command then ran to the end).
When the process is the console script, ``ridejax/__init__.py`` calls
:func:`guard_imports` before anything else: until :func:`ridejax.cli.entry` takes over,
SIGINT says what every interrupted command says and exits 130.  Standard library only.
"""

from __future__ import annotations

import json
import os
import signal
import sys

__all__ = ["is_console_script", "guard_imports", "release", "interrupted_lines"]

# What pip names the script: ``ridejax`` (POSIX), ``ridejax.exe`` / ``ridejax-script.py``.
_SCRIPT_NAMES = ("ridejax", "ridejax.exe", "ridejax-script.py", "ridejax-script.pyw")
INTERRUPTED = "interrupted by the user; nothing was written"


def is_console_script() -> bool:
    """True when this process was started as the ``ridejax`` command."""
    return bool(sys.argv) and os.path.basename(sys.argv[0]) in _SCRIPT_NAMES


def interrupted_lines(argv: list[str]) -> tuple[str | None, str]:
    """``(stdout JSON or None, stderr line)`` of a command interrupted before it parsed
    its arguments: the command is the first word that is not an option."""
    words = [a for a in argv if not a.startswith("-")][:1]
    out = (json.dumps({"interrupted": True, "command": words[0] if words else None,
                       "message": INTERRUPTED}) if "--json" in argv else None)
    return out, f"{' '.join(['ridejax', *words])}: interrupted"


def _on_sigint(signum, frame):
    out, err = interrupted_lines(sys.argv[1:])
    # Nothing has started that could need cleaning up; no Python code after this line.
    if out is not None:
        os.write(1, (out + "\n").encode())
    os.write(2, (err + "\n").encode())
    os._exit(130)


def guard_imports() -> None:
    """Make SIGINT exit 130 with the command's message, until ``entry()`` restores it."""
    if is_console_script() and signal.getsignal(signal.SIGINT) is signal.default_int_handler:
        signal.signal(signal.SIGINT, _on_sigint)


def release() -> None:
    """Back to Python's KeyboardInterrupt, if :func:`guard_imports` took SIGINT (a
    process that ignores SIGINT, e.g. started in the background, keeps ignoring it)."""
    if signal.getsignal(signal.SIGINT) is _on_sigint:
        signal.signal(signal.SIGINT, signal.default_int_handler)
