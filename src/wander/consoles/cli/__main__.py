"""``python -m wander.consoles.cli``: the ``wander`` program."""

import sys

from wander.consoles.cli import main

if __name__ == "__main__":
    sys.exit(main())
