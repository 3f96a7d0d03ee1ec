"""``wander metrics --live``: the paper's metrics (E_L, E_A, J_mean) of the
live bus, window by window, computed exactly as for a recording
(wander.evaluation.recordings.metrics_of), so a replayed session reads as
the session did. The samples are drained from Zenoh's queues on this
thread, never in a Zenoh callback."""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import zenoh

from wander.bus.inputs import Fifo, Inputs
from wander.bus.contract import Keys
from wander.evaluation.recordings import metrics_of
from wander.recorder.reading import arrays, odom_row, wrench_row

QUEUE = 200_000  # a 10 s window of 1 kHz wrench with room to spare


@dataclass
class Window:
    """The samples of one window, as rows of a recording's arrays (reading.load)."""
    wrench: list[tuple] = field(default_factory=list)
    odom: list[tuple] = field(default_factory=list)
    invalid: int = 0

    def metrics(self, jerk_filter_hz: float | None = None) -> dict:
        counts = {"wrench_samples": len(self.wrench), "odom_samples": len(self.odom), "invalid": self.invalid}
        if not self.wrench or not self.odom:
            return counts
        rec = arrays(sorted(self.wrench), sorted(self.odom))
        # the window's odometry span, as a recording without trial marks is read
        start, end = rec["odom"][0, 0], rec["odom"][-1, 0]
        return {**metrics_of(rec, start, end, jerk_filter_hz).as_dict(), **counts}


def live_windows(session: zenoh.Session, keys: Keys, seconds: float, windows: int,
                 jerk_filter_hz: float | None = None):
    """Yield one metrics dict per window of ``seconds`` (``windows`` of them; 0: until interrupted)."""
    with Inputs(session, keys, name="metrics-live") as inputs:
        streams = ((inputs.mailbox(keys.wrench, queue=Fifo(QUEUE)), wrench_row, "wrench"),
                   (inputs.mailbox(keys.odom, queue=Fifo(QUEUE)), odom_row, "odom"))
        done = 0
        while windows == 0 or done < windows:
            w = Window()
            invalid_before = _invalid(inputs)
            end = time.monotonic() + seconds
            while time.monotonic() < end:
                idle = True
                for box, row, name in streams:
                    for msg in box.take():
                        getattr(w, name).append(row(msg.model_dump()))
                        idle = False
                if idle:
                    time.sleep(0.01)
            done += 1
            w.invalid = _invalid(inputs) - invalid_before
            yield {"window": done, "seconds": seconds, **w.metrics(jerk_filter_hz)}


def _invalid(inputs: Inputs) -> int:
    """Samples dropped so far as invalid (too large, or not their model)."""
    return sum(inputs.counters.snapshot()["dropped_invalid"].values())
