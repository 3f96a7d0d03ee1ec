"""Every Zenoh key expression of the stack, in one place.

All keys live under ``wander/<robot_id>/`` so that several robots can share
one network. Each key is a class attribute of ``Keys``, defined once: on an
instance it is the full key expression (``Keys("wander1").wrench`` is
``"wander/wander1/sensor/wrench"``), so a misspelt key is an AttributeError
that a linter or type checker finds. The README's key table is generated
from ``KEY_TABLE`` and a test keeps the two identical.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import overload

from wander.config.section import validate_robot_id


@dataclass(frozen=True)
class KeySpec:
    """One key: on the ``Keys`` class the spec itself, on an instance its
    full key expression. A suffix with ``{service}`` is a family, reached
    through ``Keys.diagnostics(service)`` and ``Keys.alive(service)``."""

    suffix: str
    kind: str  # "pub" (publish/subscribe), "query" (queryable), "liveliness"
    message: str
    owner: str
    description: str
    name: str = field(default="", compare=False)

    def __set_name__(self, owner, name: str) -> None:
        object.__setattr__(self, "name", name)

    @overload
    def __get__(self, obj: None, objtype=None) -> "KeySpec": ...
    @overload
    def __get__(self, obj: "Keys", objtype=None) -> str: ...
    def __get__(self, obj, objtype=None):
        if obj is None:
            return self
        return f"{obj.prefix}/{self.suffix}"


class Keys:
    """The key expressions of one robot."""

    wrench = KeySpec("sensor/wrench", "pub", "Wrench", "sensor_bridge", "FT samples, sensor frame, 1 kHz")
    cmd_vel = KeySpec("admittance/cmd_vel", "pub", "VelocityCommand", "admittance", "base velocity command, body frame")
    odom = KeySpec("base/odom", "pub", "Odometry", "base_bridge", "pose, velocity, acceleration, >= 100 Hz")
    params = KeySpec("admittance/params", "pub", "AdmittanceParams", "admittance", "current parameters, on change")
    params_set = KeySpec("admittance/params/set", "query", "ParamsRequest -> AdmittanceParams", "admittance", "change parameters, whole or not at all")
    params_get = KeySpec("admittance/params/get", "query", "-> AdmittanceParams", "admittance", "current parameters")
    tare = KeySpec("admittance/tare", "query", "TareRequest -> TareReply", "admittance", "re-zero the FT sensor at rest")
    safety = KeySpec("safety/state", "pub", "SafetyState", "admittance", "supervisor state, on change and at 1 Hz")
    safety_get = KeySpec("safety/state/get", "query", "-> SafetyState", "admittance", "supervisor state on request")
    fault = KeySpec("safety/fault", "pub", "FaultEvent", "any service", "a fault raised or cleared")
    estop = KeySpec("estop", "pub", "EStop", "any console; supervisor", "engage (engaged=true); release is announced (false)")
    estop_release = KeySpec("estop/release", "query", "EStopRelease -> SafetyState", "admittance", "explicit release of the latched e-stop")
    session_start = KeySpec("optimizer/session/start", "query", "SessionStart -> SessionState", "optimizer", "start a tuning session")
    session_status = KeySpec("optimizer/session/status", "query", "-> SessionState", "optimizer", "the session's state")
    session_apply = KeySpec("optimizer/session/apply", "query", "ApplySet -> SessionState", "optimizer", "put set A (best) or B (candidate) on the robot, confirmed by the controller")
    session_answer = KeySpec("optimizer/session/answer", "query", "Answer -> SessionState", "optimizer", "answer the current comparison (idempotent by answer_id)")
    session_undo = KeySpec("optimizer/session/undo", "query", "-> SessionState", "optimizer", "take back the last answer")
    session_finish = KeySpec("optimizer/session/finish", "query", "-> SessionState", "optimizer", "end the session; the best goes to the subject's profile")
    session_surrogate = KeySpec("optimizer/session/surrogate", "query", "-> SurrogateGrid", "optimizer", "the learnt surrogate on a grid, for the picture")
    session_state = KeySpec("optimizer/session/state", "pub", "SessionState", "optimizer", "the session's state, on change")
    profiles_list = KeySpec("optimizer/profiles/list", "query", "-> ProfileList", "optimizer", "stored subject profiles")
    profiles_apply = KeySpec("optimizer/profiles/apply", "query", "ProfileRequest -> AdmittanceParams", "optimizer", "put a subject's stored parameters on the robot")
    record_start = KeySpec("recorder/start", "query", "RecordStart -> RecordStatus", "recorder", "start a recording (files are written where the recorder runs)")
    record_stop = KeySpec("recorder/stop", "query", "-> RecordStatus", "recorder", "stop the recording")
    record_mark = KeySpec("recorder/mark", "query", "Mark -> RecordStatus", "recorder", "a session event on the recording's /events channel")
    record_status = KeySpec("recorder/status", "query", "-> RecordStatus", "recorder", "what is being recorded")

    # families: one key per service
    diagnostics_family = KeySpec("diag/{service}", "pub", "Diagnostics", "every service", "counters and loop timing, 1 Hz")
    alive_family = KeySpec("alive/{service}", "liveliness", "-", "every service", "liveliness token while the service runs")

    def __init__(self, robot_id: str):
        self.robot_id = validate_robot_id(robot_id)
        self.prefix = f"wander/{robot_id}"

    def diagnostics(self, service: str = "*") -> str:
        return f"{self.prefix}/{Keys.diagnostics_family.suffix.format(service=service)}"

    def alive(self, service: str = "*") -> str:
        return f"{self.prefix}/{Keys.alive_family.suffix.format(service=service)}"

    @property
    def everything(self) -> str:
        return f"{self.prefix}/**"


KEY_TABLE: tuple[KeySpec, ...] = tuple(v for v in vars(Keys).values() if isinstance(v, KeySpec))


def markdown_table() -> str:
    rows = ["| key (under `wander/<robot_id>/`) | kind | message | owner | what |", "|---|---|---|---|---|"]
    for s in KEY_TABLE:
        rows.append(f"| `{s.suffix}` | {s.kind} | {s.message} | {s.owner} | {s.description} |")
    return "\n".join(rows)
