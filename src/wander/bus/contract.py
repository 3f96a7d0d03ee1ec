"""The bus contract: every channel of the stack (its key, kind, message
models, QoS, byte bound, owner and lab grants), in one place.

All keys live under ``wander/<robot_id>/`` so that several robots can share
one network. Each key is a class attribute of ``Keys``, defined once: on an
instance it is the full key expression (``Keys("wander1").wrench`` is
``"wander/wander1/sensor/wrench"``), so a misspelt key is an AttributeError
that a linter or type checker finds. docs/reference.md's key table is generated
from ``KEY_TABLE`` and a test keeps the two identical.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import overload

from wander.bus import messages as m
from wander.config.section import REPLAY_ID_PREFIX, validate_robot_id


# What a lab identity may do with a channel (wander.bus.security makes the
# router's allow-lists of these):
#   publish   put samples on it
#   read      receive its samples (pub keys) or ask it (query keys)
#   serve     answer queries on it (declare the queryable)
#   token     declare its liveliness token
PUBLISH, READ, SERVE, TOKEN = "publish", "read", "serve", "token"
_READ, _NONE, _SEND = frozenset({READ}), frozenset(), frozenset({PUBLISH, READ})

# How a publisher sends (wander.bus.session.QOS gives each its Zenoh
# congestion control and priority): control data never dropped and first,
# state never dropped, telemetry dropped under a burst.
CONTROL_QOS, STATE_QOS, TELEMETRY_QOS = "control", "state", "telemetry"

# Lab links' rate limits, per link and key, applied by the router before
# anything reaches a robot service: a flood from any identity is cut to this
# (Zenoh downsampling keeps the first message of each period).
ESTOP_MAX_HZ = 50.0
QUERY_MAX_HZ = 50.0  # reading queries (a console confirming an e-stop asks at 10 Hz)
# Queries that act on the robot: a person asks a few a second at most, and
# each takes the controller's lock beside the 1 kHz loop.
ACTING_QUERY_MAX_HZ = 5.0
PUBLISH_MAX_HZ = 50.0  # session state and the lab services' diagnostics


@dataclass(frozen=True)
class KeySpec:
    """One channel of the bus contract: on the ``Keys`` class the spec
    itself, on an instance its full key expression. A suffix with
    ``{service}`` is a family, reached through ``Keys.diagnostics(service)``
    and ``Keys.alive(service)``; its lab grants are per member (by which
    services a lab identity may host: wander.bus.security)."""

    suffix: str
    kind: str  # "pub" (publish/subscribe), "query" (queryable), "liveliness"
    owner: str
    description: str
    model: type[m.Message] | None  # pub: the message; query: the reply
    request: type[m.Message] | None = None  # query: the request (None: it takes no payload)
    qos: str = STATE_QOS  # pub: how its publisher sends
    # Payloads larger than this are dropped unread (counted): a control
    # message is a few hundred bytes; sessions and surrogate grids are larger.
    max_bytes: int = 4096
    operator: frozenset[str] = _READ  # the operator's grants (a query: ask; +serve where the lab hosts its owner)
    viewer: frozenset[str] | None = None  # the viewer's (default: read a pub key, nothing of a query)
    lab_max_hz: float | None = None  # the router's rate limit on lab links (default by kind)
    name: str = field(default="", compare=False)

    @property
    def label(self) -> str:
        """What its counters are kept under: the attribute's name (a family's without ``_family``)."""
        return self.name.removesuffix("_family")

    @property
    def viewer_grants(self) -> frozenset[str]:
        if self.viewer is not None:
            return self.viewer
        return _READ if self.kind == "pub" else _NONE

    @property
    def lab_rate_hz(self) -> float:
        return self.lab_max_hz or (QUERY_MAX_HZ if self.kind == "query" else PUBLISH_MAX_HZ)

    @property
    def message(self) -> str:
        """The message in words, for the key table: ``Request -> Reply`` for a query."""
        if self.kind == "query":
            return f"{self.request.__name__ + ' ' if self.request else ''}-> {self.model.__name__}"
        return self.model.__name__ if self.model else "-"

    def __set_name__(self, owner, name: str) -> None:
        object.__setattr__(self, "name", name)

    @overload
    def __get__(self, obj: None, objtype=None) -> "KeySpec": ...
    @overload
    def __get__(self, obj: "Keys", objtype=None) -> str: ...
    def __get__(self, obj, objtype=None):
        if obj is None:
            return self
        return Channel(f"{obj.prefix}/{self.suffix}", self)


class Channel(str):
    """A channel bound to one robot: its full key expression (a str, usable
    wherever a key is), with its contract entry (``spec``) and the label its
    counters go by (the ``Keys`` attribute's name)."""

    spec: KeySpec | None
    label: str

    def __new__(cls, key: str, spec: KeySpec | None = None, label: str | None = None) -> "Channel":
        obj = super().__new__(cls, key)
        obj.spec = spec
        obj.label = label or (spec.label if spec is not None else key)
        return obj

    def __reduce__(self):
        return (Channel, (str(self), self.spec, self.label))


class Keys:
    """The key expressions of one robot."""

    wrench = KeySpec("sensor/wrench", "pub", "sensor_bridge", "FT samples, sensor frame, 1 kHz", model=m.Wrench, qos=CONTROL_QOS)
    cmd_vel = KeySpec("admittance/cmd_vel", "pub", "admittance", "base velocity command, body frame", model=m.VelocityCommand, qos=CONTROL_QOS)
    odom = KeySpec("base/odom", "pub", "base_bridge", "pose, velocity, acceleration, >= 100 Hz", model=m.Odometry)
    params = KeySpec("admittance/params", "pub", "admittance", "current parameters, on change", model=m.AdmittanceParams)
    params_set = KeySpec("admittance/params/set", "query", "admittance", "change parameters, whole or not at all", request=m.ParamsRequest, model=m.AdmittanceParams, lab_max_hz=ACTING_QUERY_MAX_HZ)
    params_get = KeySpec("admittance/params/get", "query", "admittance", "current parameters", model=m.AdmittanceParams, viewer=_READ)
    tare = KeySpec("admittance/tare", "query", "admittance", "re-zero the FT sensor at rest", request=m.TareRequest, model=m.TareReply, lab_max_hz=ACTING_QUERY_MAX_HZ)
    safety = KeySpec("safety/state", "pub", "admittance", "supervisor state, on change and at 1 Hz", model=m.SafetyState)
    safety_get = KeySpec("safety/state/get", "query", "admittance", "supervisor state on request", model=m.SafetyState, viewer=_READ)
    fault = KeySpec("safety/fault", "pub", "any service", "a fault raised or cleared", model=m.FaultEvent)
    estop = KeySpec("estop", "pub", "any console; supervisor; base bridge (a failed standstill check)", "engage (engaged=true); an engaged=false here is ignored and counted", model=m.EStop, qos=CONTROL_QOS, operator=_SEND, viewer=_SEND, lab_max_hz=ESTOP_MAX_HZ)
    estop_released = KeySpec("estop/released", "pub", "admittance", "the release, announced by the controller after an explicit release; the base bridge's latch follows it", model=m.EStop, qos=CONTROL_QOS)
    base_state_get = KeySpec("base/state/get", "query", "base_bridge", "the base bridge's latch and watchdog", model=m.BaseState, viewer=_READ)
    estop_release = KeySpec("estop/release", "query", "admittance", "explicit release of the latched e-stop", request=m.EStopRelease, model=m.SafetyState, lab_max_hz=ACTING_QUERY_MAX_HZ)
    session_start = KeySpec("optimizer/session/start", "query", "optimizer", "start a tuning session", request=m.SessionStart, model=m.SessionState, max_bytes=1 << 20)
    session_status = KeySpec("optimizer/session/status", "query", "optimizer", "the session's state", model=m.SessionState, max_bytes=1 << 20, viewer=_READ)
    session_apply = KeySpec("optimizer/session/apply", "query", "optimizer", "put set A (best) or B (candidate) on the robot, confirmed by the controller", request=m.ApplySet, model=m.SessionState, max_bytes=1 << 20, lab_max_hz=ACTING_QUERY_MAX_HZ)
    session_answer = KeySpec("optimizer/session/answer", "query", "optimizer", "answer the current comparison (idempotent by answer_id)", request=m.Answer, model=m.SessionState, max_bytes=1 << 20)
    session_undo = KeySpec("optimizer/session/undo", "query", "optimizer", "take back the last answer", model=m.SessionState, max_bytes=1 << 20)
    session_finish = KeySpec("optimizer/session/finish", "query", "optimizer", "end the session; the best goes to the subject's profile", model=m.SessionState, max_bytes=1 << 20)
    session_abandon = KeySpec("optimizer/session/abandon", "query", "optimizer", "close the open session without a result", model=m.SessionState, max_bytes=1 << 20)
    session_surrogate = KeySpec("optimizer/session/surrogate", "query", "optimizer", "the learnt surrogate on a grid, for the picture", model=m.SurrogateGrid, max_bytes=1 << 20, viewer=_READ)
    session_state = KeySpec("optimizer/session/state", "pub", "optimizer", "the session's state, on change", model=m.SessionState, max_bytes=1 << 20, operator=_SEND)
    profiles_list = KeySpec("optimizer/profiles/list", "query", "optimizer", "stored subject profiles", model=m.ProfileList, max_bytes=1 << 20)
    profiles_apply = KeySpec("optimizer/profiles/apply", "query", "optimizer", "put a subject's stored parameters on the robot", request=m.ProfileRequest, model=m.AdmittanceParams, max_bytes=1 << 20, lab_max_hz=ACTING_QUERY_MAX_HZ)
    record_start = KeySpec("recorder/start", "query", "recorder", "start a recording (files are written where the recorder runs)", request=m.RecordStart, model=m.RecordStatus)
    record_stop = KeySpec("recorder/stop", "query", "recorder", "stop the recording", model=m.RecordStatus)
    record_mark = KeySpec("recorder/mark", "query", "recorder", "a session event on the recording's /events channel", request=m.Mark, model=m.RecordStatus)
    record_status = KeySpec("recorder/status", "query", "recorder", "what is being recorded", model=m.RecordStatus, viewer=_READ)

    # families: one key per service
    diagnostics_family = KeySpec("diag/{service}", "pub", "every service", "counters and loop timing, 1 Hz", model=m.Diagnostics, qos=TELEMETRY_QOS, max_bytes=65536)
    alive_family = KeySpec("alive/{service}", "liveliness", "every service", "liveliness token while the service runs", model=None)

    def __init__(self, robot_id: str):
        self.robot_id = validate_robot_id(robot_id)
        self.prefix = f"wander/{robot_id}"

    def diagnostics(self, service: str = "*") -> Channel:
        family = Keys.diagnostics_family
        return Channel(f"{self.prefix}/{family.suffix.format(service=service)}", family)

    def alive(self, service: str = "*") -> Channel:
        family = Keys.alive_family
        return Channel(f"{self.prefix}/{family.suffix.format(service=service)}", family)

    @property
    def everything(self) -> str:
        return f"{self.prefix}/**"

    def spec(self, key: str) -> KeySpec | None:
        """The channel of one of this robot's keys (a family's by its
        prefix); None for a key that is not ours (ROS 2)."""
        suffix = key[len(self.prefix) + 1:] if key.startswith(self.prefix + "/") else None
        for spec in KEY_TABLE:
            if suffix == spec.suffix or (suffix and "{" in spec.suffix
                                         and suffix.startswith(spec.suffix.split("{")[0])):
                return spec
        return None

    def max_bytes(self, key: str) -> int:
        """The payload bound of one of this robot's keys; FOREIGN_MAX_BYTES
        for a key that is not ours (ROS 2)."""
        spec = self.spec(key)
        return FOREIGN_MAX_BYTES if spec is None else spec.max_bytes


def label_of(key: str, spec: KeySpec | None) -> str:
    """What a key's counters go by: a bound channel's label, else its
    contract entry's, else (a foreign key) the key itself."""
    return getattr(key, "label", None) or (spec.label if spec is not None else key)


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
