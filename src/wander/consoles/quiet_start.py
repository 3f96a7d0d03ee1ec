"""Imported first by the command line: a Ctrl-C while ``wander`` is still
starting (importing) ends it with one line and exit 130, not the traceback
of whatever import it interrupted. ``main`` hands SIGINT back to Python's
KeyboardInterrupt once its error path is in place (``release``). Only the
``wander`` program itself (its script, or ``python -m wander.consoles.cli``)
is changed so: a program that imports the command line (a test) is not."""

from __future__ import annotations

import os
import signal
import sys
from pathlib import Path


def _interrupted_while_starting(*_) -> None:
    os.write(2, b"interrupted\n")
    os._exit(130)  # nothing is open yet that needs closing


def release() -> None:
    """From here a Ctrl-C is a KeyboardInterrupt again (said by the error path)."""
    if signal.getsignal(signal.SIGINT) is _interrupted_while_starting:
        signal.signal(signal.SIGINT, signal.default_int_handler)


# The command line's package: ``python -m`` of it (or of its ``__main__``).
_PACKAGE = "wander.consoles.cli"


def _module_run() -> str | None:
    """The module of ``python -m MODULE``, from the interpreter's own arguments."""
    args = getattr(sys, "orig_argv", [])
    for i, arg in enumerate(args[1:], 1):
        if arg.startswith("-m"):  # -m MODULE, or -mMODULE
            return arg[2:] or (args[i + 1] if i + 1 < len(args) else None)
    return None


def _is_the_program() -> bool:
    argv0 = sys.argv[0] if sys.argv and sys.argv[0] else ""
    if Path(argv0).name == "wander":  # the console script
        return True
    # ``python -m wander.consoles.cli`` imports the package while it locates
    # its __main__, and sys.argv[0] is "-m" until then.
    if argv0 == "-m":
        return _module_run() in (_PACKAGE, _PACKAGE + ".__main__")
    path = Path(argv0)  # python .../consoles/cli/__main__.py
    return path.name == "__main__.py" and path.parent.name == "cli" and path.parent.parent.name == "consoles"


# Only where Ctrl-C would have raised KeyboardInterrupt (not where a parent set it ignored).
if _is_the_program() and signal.getsignal(signal.SIGINT) is signal.default_int_handler:
    signal.signal(signal.SIGINT, _interrupted_while_starting)
