"""The lab's side of the partition row of ``wander bench faults``: a Zenoh
client on the lab host (its own network namespace) that hears the robot's
odometry through the robot's router and writes, one line each, the
monotonic times at which it heard it (at most one line every 20 ms). The
clock is the kernel's, shared by every namespace of the machine, so the
bench can put these times beside its own.

    python -m wander.evaluation.bench.lab_watch ENDPOINT ROBOT_ID
"""

from __future__ import annotations

import signal
import sys
import threading
import time


from wander.bus.inputs import Fifo, Inputs
from wander.bus.contract import Keys
from wander.bus.session import open_session
from wander.config import ZenohConfig

LINE_EVERY_S = 0.02


def main(argv: list[str]) -> int:
    endpoint, robot_id = argv
    session = open_session(ZenohConfig(mode="client", connect=[endpoint], listen=[], multicast_scouting=False,
                                       lease_ms=1000))
    stop = threading.Event()
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    keys = Keys(robot_id)
    inputs = Inputs(session, keys, name="lab-watch")
    odom = inputs.mailbox(keys.odom, queue=Fifo(10_000))
    last = 0.0
    while not stop.is_set():
        if not odom.take():
            time.sleep(0.002)
            continue
        now = time.monotonic()
        if now - last >= LINE_EVERY_S:
            print(f"{now:.6f}", flush=True)
            last = now
    inputs.close()
    session.close()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
