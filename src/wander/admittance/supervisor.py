"""The safety supervisor's state: faults, the latched e-stop, and the rule
that motion resumes only once the person is back at rest.

Motion is allowed when there is no active fault, no e-stop, the sensor is
tared, and -- after start, a fault, an e-stop release or a tare -- the
person's force has been seen inside the dead band. The last rule keeps the
robot from lurching into a push that was held while it was stopped.
"""

from __future__ import annotations

from wander.bus.messages import FaultEvent, SafetyState


class Supervisor:
    def __init__(self, source: str = "admittance", transient_s: float = 0.0):
        """``transient_s``: a ``wrench_timeout`` that clears within this long
        (a dropout: the command ramped only that long, and resumes from the
        base's measured velocity under the acceleration limits) does not ask
        the person to come back to rest first; a person who pushes on would
        otherwise stand frozen after every dropout of a busy link."""
        self.source = source
        self.transient_s = transient_s
        self.faults: dict[str, str] = {}
        self._raised: dict[str, tuple[float, bool]] = {}  # code -> (raised at, need_rest before)
        self.estop = False
        self.estop_by = ""  # who engaged it and why, for the operator
        self.need_rest = True
        self.events: list[FaultEvent] = []

    def raise_fault(self, code: str, detail: str, wall: float) -> None:
        if code not in self.faults:
            self.faults[code] = detail
            self._raised[code] = (wall, self.need_rest)
            self.events.append(FaultEvent(stamp=wall, source=self.source, code=code, detail=detail, active=True))
        self.need_rest = True

    def clear_fault(self, code: str, wall: float) -> None:
        if code in self.faults:
            del self.faults[code]
            raised_at, rest_before = self._raised.pop(code)
            transient = code == "wrench_timeout" and wall - raised_at <= self.transient_s and not self.faults
            self.need_rest = rest_before if transient else True
            self.events.append(FaultEvent(stamp=wall, source=self.source, code=code, active=False))

    def engage_estop(self, wall: float, who: str, reason: str) -> None:
        if not self.estop:
            self.events.append(
                FaultEvent(stamp=wall, source=self.source, code="estop", detail=f"by {who}: {reason}", active=True)
            )
        self.estop = True
        self.estop_by = f"{who}: {reason}" if reason else who
        self.need_rest = True

    def release_estop(self, wall: float, who: str, reason: str) -> None:
        if self.estop:
            self.events.append(
                FaultEvent(stamp=wall, source=self.source, code="estop", detail=f"released by {who}: {reason}", active=False)
            )
        self.estop = False
        self.estop_by = ""  # who engaged it and why, for the operator
        self.need_rest = True

    def motion_allowed(self, ready: bool, at_rest: bool) -> bool:
        if self.estop or self.faults or not ready:
            return False
        if self.need_rest and at_rest:
            self.need_rest = False
        return not self.need_rest

    def drain_events(self) -> list[FaultEvent]:
        out, self.events = self.events, []
        return out

    def state(self, wall: float, seq: int, tared: bool, allowed: bool, reason: str = "") -> SafetyState:
        if self.estop:
            name = "estop"
        elif self.faults:
            name = "fault"
        elif allowed:
            name = "ok"
        else:
            name = "waiting"
        return SafetyState(
            stamp=wall,
            seq=seq,
            state=name,
            faults=sorted(self.faults),
            estop_latched=self.estop,
            waiting_for_rest=self.need_rest,
            tared=tared,
            reason=reason,
        )
