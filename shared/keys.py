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

    @property
    def wrench(self) -> str: return self._key("wrench")
    @property
    def cmd_vel(self) -> str: return self._key("cmd_vel")
    @property
    def odom(self) -> str: return self._key("odom")
    @property
    def params(self) -> str: return self._key("params")
    @property
    def params_set(self) -> str: return self._key("params_set")
    @property
    def params_get(self) -> str: return self._key("params_get")
    @property
    def tare(self) -> str: return self._key("tare")
    @property
    def safety(self) -> str: return self._key("safety")
    @property
    def safety_get(self) -> str: return self._key("safety_get")
    @property
    def fault(self) -> str: return self._key("fault")
    @property
    def estop(self) -> str: return self._key("estop")
    @property
    def estop_release(self) -> str: return self._key("estop_release")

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
