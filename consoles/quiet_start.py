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


def _is_the_program() -> bool:
    name = Path(sys.argv[0]).name if sys.argv and sys.argv[0] else ""
    return name == "wander" or (name == "cli.py" and Path(sys.argv[0]).parent.name == "consoles")


# Only where Ctrl-C would have raised KeyboardInterrupt (not where a parent set it ignored).
if _is_the_program() and signal.getsignal(signal.SIGINT) is signal.default_int_handler:
    signal.signal(signal.SIGINT, _interrupted_while_starting)
