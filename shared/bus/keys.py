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

from wander.config.section import REPLAY_ID_PREFIX, validate_robot_id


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
    # Payloads larger than this are dropped unread (counted): a control
    # message is a few hundred bytes; sessions and surrogate grids are larger.
    max_bytes: int = 4096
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
    estop = KeySpec("estop", "pub", "EStop", "any console; supervisor; base bridge (a failed standstill check)", "engage (engaged=true); an engaged=false here is ignored and counted")
    estop_released = KeySpec("estop/released", "pub", "EStop", "admittance", "the release, announced by the controller after an explicit release; the base bridge's latch follows it")
    base_state_get = KeySpec("base/state/get", "query", "-> BaseState", "base_bridge", "the base bridge's latch and watchdog")
    estop_release = KeySpec("estop/release", "query", "EStopRelease -> SafetyState", "admittance", "explicit release of the latched e-stop")
    session_start = KeySpec("optimizer/session/start", "query", "SessionStart -> SessionState", "optimizer", "start a tuning session", max_bytes=1 << 20)
    session_status = KeySpec("optimizer/session/status", "query", "-> SessionState", "optimizer", "the session's state", max_bytes=1 << 20)
    session_apply = KeySpec("optimizer/session/apply", "query", "ApplySet -> SessionState", "optimizer", "put set A (best) or B (candidate) on the robot, confirmed by the controller", max_bytes=1 << 20)
    session_answer = KeySpec("optimizer/session/answer", "query", "Answer -> SessionState", "optimizer", "answer the current comparison (idempotent by answer_id)", max_bytes=1 << 20)
    session_undo = KeySpec("optimizer/session/undo", "query", "-> SessionState", "optimizer", "take back the last answer", max_bytes=1 << 20)
    session_finish = KeySpec("optimizer/session/finish", "query", "-> SessionState", "optimizer", "end the session; the best goes to the subject's profile", max_bytes=1 << 20)
    session_abandon = KeySpec("optimizer/session/abandon", "query", "-> SessionState", "optimizer", "close the open session without a result", max_bytes=1 << 20)
    session_surrogate = KeySpec("optimizer/session/surrogate", "query", "-> SurrogateGrid", "optimizer", "the learnt surrogate on a grid, for the picture", max_bytes=1 << 20)
    session_state = KeySpec("optimizer/session/state", "pub", "SessionState", "optimizer", "the session's state, on change", max_bytes=1 << 20)
    profiles_list = KeySpec("optimizer/profiles/list", "query", "-> ProfileList", "optimizer", "stored subject profiles", max_bytes=1 << 20)
    profiles_apply = KeySpec("optimizer/profiles/apply", "query", "ProfileRequest -> AdmittanceParams", "optimizer", "put a subject's stored parameters on the robot", max_bytes=1 << 20)
    record_start = KeySpec("recorder/start", "query", "RecordStart -> RecordStatus", "recorder", "start a recording (files are written where the recorder runs)")
    record_stop = KeySpec("recorder/stop", "query", "-> RecordStatus", "recorder", "stop the recording")
    record_mark = KeySpec("recorder/mark", "query", "Mark -> RecordStatus", "recorder", "a session event on the recording's /events channel")
    record_status = KeySpec("recorder/status", "query", "-> RecordStatus", "recorder", "what is being recorded")

    # families: one key per service
    diagnostics_family = KeySpec("diag/{service}", "pub", "Diagnostics", "every service", "counters and loop timing, 1 Hz", max_bytes=65536)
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

    def max_bytes(self, key: str) -> int:
        """The payload bound of one of this robot's keys (a family's by its
        prefix); FOREIGN_MAX_BYTES for a key that is not ours (ROS 2)."""
        suffix = key[len(self.prefix) + 1:] if key.startswith(self.prefix + "/") else None
        for spec in KEY_TABLE:
            if suffix == spec.suffix or (suffix and "{" in spec.suffix
                                         and suffix.startswith(spec.suffix.split("{")[0])):
                return spec.max_bytes
        return FOREIGN_MAX_BYTES


# A foreign key's payload (a ROS 2 Odometry is under 1 KiB).
FOREIGN_MAX_BYTES = 65536
# rmw_zenoh's liveliness tokens (ROS 2 discovery) live under this verbatim
# chunk, which Zenoh's "**" does not match (rmw_zenoh, liveliness_utils.cpp).
ROS2_LIVELINESS_PREFIX = "@ros2_lv"

KEY_TABLE: tuple[KeySpec, ...] = tuple(v for v in vars(Keys).values() if isinstance(v, KeySpec))

# What a replay republishes: telemetry a metric, a plot or a recorder reads.
# Never the keys that act on a robot or that only its services may announce
# (commands, parameters, the safety state, the e-stop and its release),
# whatever the target id: a replay is a picture of a session, not a driver.
REPLAYED = ("wrench", "odom", "fault", "session_state")
# Every replay robot id's keys (REPLAY_ID_PREFIX: "replay", "replay-2", ...):
# the replay identity's grants on the robot's router.
REPLAY_KEYS = tuple(f"wander/{REPLAY_ID_PREFIX}$*/{getattr(Keys, n).suffix}" for n in REPLAYED)


def markdown_table() -> str:
    rows = ["| key (under `wander/<robot_id>/`) | kind | message | owner | what | max bytes |",
            "|---|---|---|---|---|---|"]
    for s in KEY_TABLE:
        rows.append(f"| `{s.suffix}` | {s.kind} | {s.message} | {s.owner} | {s.description} | {s.max_bytes} |")
    return "\n".join(rows)
