"""How a started process tells the one that started it what it bound.

A starter that picks a "free" port and hands it to a child races every other
process on the machine: the port can be taken between the pick and the
child's bind (an outgoing connection's ephemeral port is enough), and the
child then dies or, worse, the starter talks to whoever took it. So a child
binds port 0 itself and writes what it got, as JSON, to the file named by
``WANDER_READY_FILE``; the starter waits for that file (``wander.processes``).
"""

from __future__ import annotations

import json
import os

READY_FILE_ENV = "WANDER_READY_FILE"


def announce(facts: dict) -> None:
    """Write ``facts`` to the ready file, if this process was given one.
    Written whole (a temporary file renamed over it), so a reader never sees half."""
    path = os.environ.get(READY_FILE_ENV)
    if not path:
        return
    tmp = f"{path}.{os.getpid()}.tmp"
    with open(tmp, "w") as f:
        json.dump(facts, f)
    os.replace(tmp, path)


def ephemeral(endpoint: str) -> bool:
    """A ``proto/host:0`` endpoint: the system chooses the port at bind."""
    return endpoint.split("#")[0].rsplit(":", 1)[-1] == "0"
