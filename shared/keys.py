"""Every Zenoh key expression of the stack, in one place.

All keys live under ``wander/<robot_id>/`` so that several robots can share
one network. The README's key table is generated from ``KEY_TABLE`` and a
test keeps the two identical.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

_ROBOT_ID = re.compile(r"^[A-Za-z0-9_-]{1,64}$")


@dataclass(frozen=True)
class KeySpec:
    name: str
    suffix: str
    kind: str  # "pub" (publish/subscribe), "query" (queryable), "liveliness"
    message: str
    owner: str
    description: str


KEY_TABLE: tuple[KeySpec, ...] = (
    KeySpec("wrench", "sensor/wrench", "pub", "Wrench", "sensor_bridge", "FT samples, sensor frame, 1 kHz"),
    KeySpec("cmd_vel", "admittance/cmd_vel", "pub", "VelocityCommand", "admittance", "base velocity command, body frame"),
    KeySpec("odom", "base/odom", "pub", "Odometry", "base_bridge", "pose, velocity, acceleration, >= 100 Hz"),
    KeySpec("params", "admittance/params", "pub", "AdmittanceParams", "admittance", "current parameters, on change"),
    KeySpec("params_set", "admittance/params/set", "query", "ParamsRequest -> AdmittanceParams", "admittance", "change parameters, whole or not at all"),
    KeySpec("params_get", "admittance/params/get", "query", "-> AdmittanceParams", "admittance", "current parameters"),
    KeySpec("tare", "admittance/tare", "query", "TareRequest -> TareReply", "admittance", "re-zero the FT sensor at rest"),
    KeySpec("safety", "safety/state", "pub", "SafetyState", "admittance", "supervisor state, on change and at 1 Hz"),
    KeySpec("safety_get", "safety/state/get", "query", "-> SafetyState", "admittance", "supervisor state on request"),
    KeySpec("fault", "safety/fault", "pub", "FaultEvent", "any service", "a fault raised or cleared"),
    KeySpec("estop", "estop", "pub", "EStop", "any console; supervisor", "engage (engaged=true); release is announced (false)"),
    KeySpec("estop_release", "estop/release", "query", "EStopRelease -> SafetyState", "admittance", "explicit release of the latched e-stop"),
    KeySpec("session_start", "optimizer/session/start", "query", "SessionStart -> SessionState", "optimizer", "start a tuning session"),
    KeySpec("session_status", "optimizer/session/status", "query", "-> SessionState", "optimizer", "the session's state"),
    KeySpec("session_apply", "optimizer/session/apply", "query", "ApplySet -> SessionState", "optimizer", "put set A (best) or B (candidate) on the robot, confirmed by the controller"),
    KeySpec("session_answer", "optimizer/session/answer", "query", "Answer -> SessionState", "optimizer", "answer the current comparison (idempotent by answer_id)"),
    KeySpec("session_undo", "optimizer/session/undo", "query", "-> SessionState", "optimizer", "take back the last answer"),
    KeySpec("session_finish", "optimizer/session/finish", "query", "-> SessionState", "optimizer", "end the session; the best goes to the subject's profile"),
    KeySpec("session_surrogate", "optimizer/session/surrogate", "query", "-> SurrogateGrid", "optimizer", "the learnt surrogate on a grid, for the picture"),
    KeySpec("session_state", "optimizer/session/state", "pub", "SessionState", "optimizer", "the session's state, on change"),
    KeySpec("profiles_list", "optimizer/profiles/list", "query", "-> ProfileList", "optimizer", "stored subject profiles"),
    KeySpec("profiles_apply", "optimizer/profiles/apply", "query", "ProfileRequest -> AdmittanceParams", "optimizer", "put a subject's stored parameters on the robot"),
    KeySpec("record_start", "recorder/start", "query", "RecordStart -> RecordStatus", "recorder", "start a recording (files are written where the recorder runs)"),
    KeySpec("record_stop", "recorder/stop", "query", "-> RecordStatus", "recorder", "stop the recording"),
    KeySpec("record_mark", "recorder/mark", "query", "Mark -> RecordStatus", "recorder", "a session event on the recording's /events channel"),
    KeySpec("record_status", "recorder/status", "query", "-> RecordStatus", "recorder", "what is being recorded"),
    KeySpec("diagnostics", "diag/{service}", "pub", "Diagnostics", "every service", "counters and loop timing, 1 Hz"),
    KeySpec("alive", "alive/{service}", "liveliness", "-", "every service", "liveliness token while the service runs"),
)

_BY_NAME = {spec.name: spec for spec in KEY_TABLE}


def validate_robot_id(robot_id: str) -> str:
    if not _ROBOT_ID.match(robot_id):
        raise ValueError(
            f"robot_id {robot_id!r} must be 1-64 characters of letters, digits, '_' or '-'"
        )
    return robot_id


class Keys:
    """The key expressions of one robot."""

    def __init__(self, robot_id: str):
        self.robot_id = validate_robot_id(robot_id)
        self.prefix = f"wander/{robot_id}"

    def _key(self, name: str, **fields: str) -> str:
        return f"{self.prefix}/{_BY_NAME[name].suffix.format(**fields)}"

    def __getattr__(self, name: str) -> str:
        # every key without a {field} in its suffix is an attribute
        spec = _BY_NAME.get(name)
        if spec is None or "{" in spec.suffix:
            raise AttributeError(name)
        return self._key(name)

    def diagnostics(self, service: str = "*") -> str:
        return self._key("diagnostics", service=service)

    def alive(self, service: str = "*") -> str:
        return self._key("alive", service=service)

    @property
    def everything(self) -> str:
        return f"{self.prefix}/**"


def markdown_table() -> str:
    rows = ["| key (under `wander/<robot_id>/`) | kind | message | owner | what |", "|---|---|---|---|---|"]
    for s in KEY_TABLE:
        rows.append(f"| `{s.suffix}` | {s.kind} | {s.message} | {s.owner} | {s.description} |")
    return "\n".join(rows)
