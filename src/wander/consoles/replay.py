"""``wander replay FILE.mcap``: a recording published back onto the bus, as
it ran, so that every live tool (the Foxglove bridge, a console, a recorder)
sees it as it saw the session.

It is published under a replay robot id (``replay`` by default; any id
starting with ``replay``), which no control-loop service starts under, so it
can never drive a robot; the replay refuses any other id, and checks all
along that no control-loop service is alive under its target (one that
appears mid-replay stops it). Only telemetry is replayed (``REPLAYED``:
wrench, odometry, faults, the session's state), never the keys that command
a robot or that only its services announce (commands, parameters, the
safety state, the e-stop and its release). Each message goes out at its receipt time in the recording,
scaled by ``--rate``; its stamps (``stamp``, ``wrench_stamp``) are moved by
the same mapping, so they are fresh for the receivers, which bound stamps
against their clock, and at rate 1 every difference between stamps (what the
metrics are computed from) is the recording's. /events, foreign keys and the
keys not replayed are counted as skipped.
"""

from __future__ import annotations

import json
import re
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Iterator

from mcap.reader import make_reader

from wander.bus.inputs import Inputs
from wander.bus.contract import REPLAYED, Keys
from wander.config.section import REPLAY_ID_PREFIX
from wander.processes import CONTROL_LOOP

DEFAULT_REPLAY_ID = REPLAY_ID_PREFIX
# A replay stops where any of these is alive under the target id: they would act on it.
CONTROL_SERVICES = CONTROL_LOOP
_REPLAYED_SUFFIXES = frozenset(getattr(Keys, n).suffix for n in REPLAYED)
SHIFTED_FIELDS = ("stamp", "wrench_stamp")
STOP_CHECK_S = 0.1  # how often a wait between two messages looks at the stop condition
SETTLE_S = 1.0  # how long a replay listens for a robot under its target before it sends
_TOPIC = re.compile(r"^wander/([A-Za-z0-9_-]{1,64})/(.+)$")


def retarget(topic: str, target: Keys) -> str | None:
    """The topic under the target robot's prefix, for a replayed key of ours; None otherwise."""
    m = _TOPIC.match(topic)
    if m is None or m.group(2) not in _REPLAYED_SUFFIXES:
        return None
    return f"{target.prefix}/{m.group(2)}"


def shift_stamps(payload: bytes, moved: Callable[[float], float]) -> bytes:
    """The payload with its top-level stamps moved; unchanged bytes where it has none."""
    if b'stamp"' not in payload:
        return payload
    doc = json.loads(payload)
    if not isinstance(doc, dict) or not any(isinstance(doc.get(f), (int, float)) for f in SHIFTED_FIELDS):
        return payload
    for f in SHIFTED_FIELDS:
        v = doc.get(f)
        if isinstance(v, (int, float)) and not isinstance(v, bool):
            doc[f] = moved(float(v))
    return json.dumps(doc, separators=(",", ":")).encode()


@dataclass
class Recorded:
    topic: str
    log_ns: int
    data: bytes


def read_recording(path: Path) -> Iterator[Recorded]:
    with open(path, "rb") as fh:
        for _, channel, msg in make_reader(fh).iter_messages(log_time_order=True):
            yield Recorded(channel.topic, msg.log_time, msg.data)


def replay(path: Path, publish: Callable[[str, bytes], None], target: Keys, rate: float = 1.0,
           loop: bool = False, stop: Callable[[], bool] = lambda: False,
           clock: Callable[[], float] = time.time, sleep: Callable[[float], None] = time.sleep) -> dict:
    """Publish the recording through ``publish(key, payload)`` on its own timeline.
    Returns counts: published, skipped (not our published keys), passes, seconds."""
    if not rate > 0:
        raise ValueError("--rate must be positive")
    counts = {"published": 0, "skipped": 0, "passes": 0, "seconds": 0.0}
    started = clock()
    while not stop():
        wall0, t0 = clock(), None
        for rec in read_recording(path):
            if stop():
                break
            key = retarget(rec.topic, target)
            if key is None:
                counts["skipped"] += 1
                continue
            t = rec.log_ns * 1e-9
            if t0 is None:
                t0 = t
            due = wall0 + (t - t0) / rate
            # in slices: a stop (Ctrl-C, a robot appearing) is heard across a gap in the recording
            while (delay := due - clock()) > 0 and not stop():
                sleep(min(delay, STOP_CHECK_S))
            if stop():
                break
            publish(key, shift_stamps(rec.data, lambda s: wall0 + (s - t0) / rate))  # noqa: B023 - called here, at once
            counts["published"] += 1
        counts["passes"] += 1
        if not loop or t0 is None:
            break
    counts["seconds"] = clock() - started
    return counts


class ControlWatch:
    """Whether a control-loop service is alive under the replay's target id,
    checked all along: a liveliness subscriber (a token that appears is seen
    at once) and a query at start (tokens declared before it)."""

    def __init__(self, session, target: Keys):
        self.target = target
        self._seen: set[str] = set()
        self._inputs = Inputs(session, target, name="replay-watch")
        self._inputs.liveliness(target.alive("*"), self._note, history=True)
        for reply in session.liveliness().get(target.alive("*"), timeout=1.0):
            if reply.ok is not None:
                self._note(str(reply.ok.key_expr), True)
        # A fresh session's first query can go out before its routes exist (a
        # busy machine): the subscriber's history then brings the tokens a
        # moment later. Nothing is sent before this settles.
        deadline = time.monotonic() + SETTLE_S
        while not self._seen and time.monotonic() < deadline:
            time.sleep(0.05)

    def _note(self, key: str, alive: bool) -> None:
        name = key.rsplit("/", 1)[-1]
        if name in CONTROL_SERVICES:
            self._seen = self._seen | {name} if alive else self._seen - {name}

    def live(self) -> set[str]:
        return set(self._seen)

    def describe(self) -> str:
        return (f"{', '.join(sorted(self._seen))} alive under robot id {self.target.robot_id!r}; a replay there "
                "would act on it. Replay under another replay id (--robot-id replay-2).")

    def close(self) -> None:
        self._inputs.close()
