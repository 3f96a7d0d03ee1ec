"""The operator's one-shot actions on the robot, each confirmed by the parts
that act on it: engaging and releasing the e-stop, and reading both latches.

A one-shot console must not send before its routes exist, and must never
report what it did not see: every action here waits for its targets, checks
the outcome on the services themselves, and says who confirmed and who did
not, with the real time it took.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import zenoh

from wander.bus.errors import RequestRejected
from wander.bus.contract import Keys
from wander.bus.messages import BaseState, EStop, EStopRelease, SafetyState
from wander.bus.session import CONTROL, Unreachable, alive_services, request
from wander.consoles.failures import START_THE_STACK

# The e-stop's stated deadline: engaged (or released) and confirmed by both
# latches within this long, or the console says it failed.
ESTOP_DEADLINE_S = 0.5
# One confirmation query; short, so that a lost sample is sent again in time.
CONFIRM_QUERY_S = 0.1
CONTROLLER, BASE = "admittance", "base_bridge"


@dataclass
class Latches:
    """Both latches as their services report them (None: no answer)."""

    controller: SafetyState | None
    base: BaseState | None

    @property
    def engaged(self) -> dict[str, bool | None]:
        return {CONTROLLER: None if self.controller is None else self.controller.estop_latched,
                BASE: None if self.base is None else self.base.estop_latched}

    @property
    def split(self) -> bool:
        c, b = self.engaged.values()
        return c is not None and b is not None and c != b


@dataclass
class Outcome:
    """Who confirmed an action within the deadline, and who did not."""

    action: str
    confirmed: list[str] = field(default_factory=list)
    missing: list[str] = field(default_factory=list)
    waited_s: float = 0.0
    latches: Latches | None = None

    @property
    def ok(self) -> bool:
        return not self.missing

    def describe(self, from_start_s: float | None = None) -> str:
        """``from_start_s``: the time since the command was started (Enter),
        said first where known; the time on the bus follows it."""
        took = (f"{from_start_s:.2f} s after Enter ({self.waited_s:.2f} s on the bus)" if from_start_s is not None
                else f"{self.waited_s:.2f} s")
        if self.ok:
            base = self.latches.base if self.latches is not None else None
            checked = (f"; the base bridge {base.release_check}" if base is not None and base.release_check
                       and self.action == "e-stop released" else "")
            return f"{self.action} confirmed by {' and '.join(self.confirmed)} in {took}{checked}"
        got = f"; confirmed by {', '.join(self.confirmed)} only" if self.confirmed else ""
        base = self.latches.base if self.latches is not None else None
        why = (f" The base bridge: {base.release_check}." if base is not None and base.release_check
               and self.action == "e-stop released" and BASE in self.missing else "")
        return (f"{self.action} NOT CONFIRMED by {', '.join(self.missing)} within {took}{got}.{why} "
                "Check the robot: use its hardware e-stop if it may move.")


def process_age_s() -> float | None:
    """Seconds since this process started (Linux: its start time in
    /proc/self/stat against the boot clock, to 10 ms); None elsewhere."""
    import os

    try:
        with open("/proc/self/stat") as fh:
            fields = fh.read().rsplit(")", 1)[1].split()
        started = int(fields[19]) / os.sysconf("SC_CLK_TCK")  # field 22, starttime; fields[0] is field 3
        return max(0.0, time.clock_gettime(time.CLOCK_BOOTTIME) - started)
    except (OSError, ValueError, IndexError, AttributeError):
        return None


def read_latches(session: zenoh.Session, keys: Keys, timeout_s: float = CONFIRM_QUERY_S) -> Latches:
    def ask(key, model):
        try:
            return request(session, key, None, model, timeout_s=timeout_s)
        except (Unreachable, RequestRejected):
            return None

    return Latches(ask(keys.safety_get, SafetyState), ask(keys.base_state_get, BaseState))


def engage_estop(session: zenoh.Session, keys: Keys, source: str, reason: str,
                 deadline_s: float = ESTOP_DEADLINE_S) -> Outcome:
    """Publish the engage, then query both latches, publishing again until
    both say latched or the deadline passes."""
    start = time.monotonic()
    pub = session.declare_publisher(keys.estop, **CONTROL)
    try:
        while True:
            pub.put(EStop(stamp=time.time(), engaged=True, source=source, reason=reason).to_bytes())
            latches = read_latches(session, keys)
            done = [name for name, latched in latches.engaged.items() if latched]
            elapsed = time.monotonic() - start
            if len(done) == 2 or elapsed >= deadline_s:
                return Outcome("e-stop engaged", done, [n for n in (CONTROLLER, BASE) if n not in done],
                               elapsed, latches)
    finally:
        pub.undeclare()


def release_estop(session: zenoh.Session, keys: Keys, source: str, reason: str,
                  deadline_s: float = ESTOP_DEADLINE_S) -> Outcome:
    """The controller's explicit release (which it announces to the base
    bridge), then both latches read until both are released."""
    start = time.monotonic()
    request(session, keys.estop_release, EStopRelease(source=source, reason=reason), SafetyState,
            timeout_s=deadline_s)
    while True:
        latches = read_latches(session, keys)
        done = [name for name, latched in latches.engaged.items() if latched is False]
        elapsed = time.monotonic() - start
        if len(done) == 2 or elapsed >= deadline_s:
            return Outcome("e-stop released", done, [n for n in (CONTROLLER, BASE) if n not in done],
                           elapsed, latches)


def wait_for_services(session: zenoh.Session, keys: Keys, names, timeout_s: float) -> None:
    """Until every named service's liveliness token is seen, or Unreachable
    naming the missing ones and the time really waited."""
    start = time.monotonic()
    want, seen = set(names), set()
    while True:
        seen = alive_services(session, keys.alive(), timeout_s=min(0.5, timeout_s))
        elapsed = time.monotonic() - start
        if want <= seen:
            return
        if elapsed >= timeout_s:
            hint = (START_THE_STACK if not seen else
                    f"is --robot-id right ({keys.robot_id!r}), and does the profile running there include it?")
            raise Unreachable(f"{', '.join(sorted(want - seen))} not alive after {elapsed:.2f} s "
                              f"(alive: {', '.join(sorted(seen)) or 'none'}); {hint}")
        time.sleep(0.05)
