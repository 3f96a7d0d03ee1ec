"""Message models: one definition per message.

Each model gives validation (pydantic v2), the wire encoding (compact JSON)
and the JSON Schema the recorder registers in MCAP. NaN and infinity are
rejected at parse time (``allow_inf_nan=False``), unknown fields are rejected
(``extra="forbid"``) so a misspelt field is an error rather than a silent
default, and messages are immutable once built.

Units are SI throughout: seconds, metres, radians, newtons, newton-metres,
kilograms. ``stamp`` is seconds since the Unix epoch, taken by the producer
at the moment the data was measured or computed.
"""

from __future__ import annotations

from typing import Literal, Self, TypeVar

from pydantic import BaseModel, ConfigDict, Field

from wander.bus.errors import ErrorCode


class Message(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, frozen=True)

    def to_bytes(self) -> bytes:
        return self.model_dump_json().encode()

    @classmethod
    def from_bytes(cls, data: bytes | bytearray | memoryview) -> Self:
        return cls.model_validate_json(bytes(data))

    @classmethod
    def schema_json(cls) -> dict:
        return cls.model_json_schema()


# Before 2100: a stamp beyond is no clock's, and would poison "the last stamp".
STAMP_MAX = 4_102_444_800.0
Stamp = Field(gt=0.0, lt=STAMP_MAX, description="seconds since the Unix epoch")
# A position or speed no robot reaches: larger values are corrupt, not data.
Length = Field(ge=-1e6, le=1e6, description="m")
Speed = Field(ge=-100.0, le=100.0)
Accel = Field(0.0, ge=-1e4, le=1e4)
Seq = Field(ge=0, description="per-publisher sequence number")


class Vector3(Message):
    x: float = 0.0
    y: float = 0.0
    z: float = 0.0


class Wrench(Message):
    """A 6-axis force/torque sample, in the frame named by ``frame``."""

    stamp: float = Stamp
    seq: int = Seq
    frame: str = "ft_sensor"
    force: Vector3
    torque: Vector3
    saturated: bool = Field(False, description="an axis reached the sensor's range")
    status: int = Field(0, ge=0, description="device status word; non-zero is a fault")

    @classmethod
    def of(cls, stamp: float, seq: int, values, **fields) -> "Wrench":
        """From a 6-vector (Fx, Fy, Fz, Tx, Ty, Tz), as the drivers produce it."""
        fx, fy, fz, tx, ty, tz = (float(v) for v in values)
        return cls(stamp=stamp, seq=seq, force=Vector3(x=fx, y=fy, z=fz), torque=Vector3(x=tx, y=ty, z=tz), **fields)


class VelocityCommand(Message):
    """A base velocity in the robot's body frame."""

    stamp: float = Stamp
    seq: int = Seq
    wrench_seq: int | None = Field(None, ge=0, description="seq of the wrench it was computed from")
    wrench_stamp: float | None = Field(None, gt=0.0, description="stamp of that wrench")
    vx: float
    vy: float
    wz: float
    stopping: bool = Field(False, description="issued by the safety supervisor, not the admittance law")


class Odometry(Message):
    """Pose in the odometry frame; velocity and acceleration in the body frame."""

    stamp: float = Stamp
    seq: int = Seq
    x: float = Length
    y: float = Length
    yaw: float = Field(ge=-1e6, le=1e6, description="rad")
    vx: float = Speed
    vy: float = Speed
    wz: float = Speed
    ax: float = Accel
    ay: float = Accel
    alpha: float = Accel


class AdmittanceParams(Message):
    """Virtual mass and damping of paper eq. 1 and the direction factor eta of eq. 4."""

    M: float = Field(gt=0.0, description="translational virtual mass [kg]")
    D: float = Field(gt=0.0, description="translational damping [N s/m]")
    Jz: float = Field(gt=0.0, description="rotational virtual inertia [kg m^2]")
    Dz: float = Field(gt=0.0, description="rotational damping [N m s/rad]")
    eta: float = Field(ge=0.0, le=1.0, description="damping factor along the motion direction")


class ParamsRequest(Message):
    """A request to change the admittance parameters.

    Omitted Jz, Dz and eta follow the paper's Table I rule from the
    controller's configuration (Table I's rule by default: wander.params)."""

    M: float
    D: float
    Jz: float | None = None
    Dz: float | None = None
    eta: float | None = None
    request_id: str | None = None


class SafetyState(Message):
    stamp: float = Stamp
    seq: int = Seq
    state: Literal["waiting", "ok", "fault", "estop"] = Field(description="waiting: tare pending or not yet back at rest")
    faults: list[str] = Field(default_factory=list)
    estop_latched: bool = False
    waiting_for_rest: bool = False
    tared: bool = False
    reason: str = Field("", description="what motion waits for, in words (empty when ok)")


class FaultEvent(Message):
    stamp: float = Stamp
    source: str
    code: str
    detail: str = ""
    active: bool = Field(True, description="false when the fault clears")


class EStop(Message):
    """Engage (``engaged=True``) from any console; the supervisor publishes
    ``engaged=False`` only after an explicit release through its queryable."""

    stamp: float = Stamp
    engaged: bool = True
    source: str = "unknown"
    reason: str = ""


class BaseState(Message):
    """The base bridge's own safety state: its latch and its watchdog."""

    stamp: float = Stamp
    estop_latched: bool
    mode: Literal["ok", "silent", "estop"]
    cmd_timeout: bool = Field(description="no valid command for base_bridge.cmd_timeout_ms")


class EStopRelease(Message):
    source: str = "unknown"
    reason: str = ""


class TareRequest(Message):
    samples: int | None = Field(None, ge=1, le=100_000, description="None: the controller's admittance.tare_samples")


class TareReply(Message):
    force: Vector3
    torque: Vector3
    samples: int


class Rejection(Message):
    """The error reply of every queryable: why a request was refused."""

    reason: str
    field: str | None = None
    code: ErrorCode = ErrorCode.REFUSED


class LoopTiming(Message):
    period_ms_mean: float = 0.0
    period_ms_max: float = 0.0
    work_us_median: float = 0.0
    work_us_max: float = 0.0


class ServiceValues(Message):
    """Base of a service's own figures in its Diagnostics (``values``)."""


V = TypeVar("V", bound=ServiceValues)


class AdmittanceValues(ServiceValues):
    step_us_median: float = Field(0.0, description="controller step, median [us]")
    step_us_max: float = Field(0.0, description="controller step, max [us]")
    M: float
    D: float
    state: str
    reason: str = Field("", description="what motion waits for")


class BaseBridgeValues(ServiceValues):
    x: float
    y: float
    yaw: float
    speed: float = Field(description="planar speed [m/s]")
    estop: bool
    cmd_timeout: bool


class Diagnostics(Message):
    stamp: float = Stamp
    seq: int = Seq
    service: str
    uptime_s: float
    received: dict[str, int] = Field(default_factory=dict)
    accepted: dict[str, int] = Field(default_factory=dict, description="received and acted on")
    dropped_invalid: dict[str, int] = Field(default_factory=dict)
    dropped_stale: dict[str, int] = Field(default_factory=dict)
    published: dict[str, int] = Field(default_factory=dict)
    last_rejection: str = ""
    loops: dict[str, LoopTiming] = Field(default_factory=dict)
    values: dict[str, float | int | str | bool] = Field(default_factory=dict)

    def values_as(self, model: type[V]) -> V:
        """The service's figures as its own model (ValidationError if they are not)."""
        return model.model_validate(self.values)

    @property
    def dropped(self) -> int:
        return sum(self.dropped_invalid.values()) + sum(self.dropped_stale.values())


class SessionStart(Message):
    """Start a tuning session (paper Section IV-A, optimisation phase)."""

    subject: str = Field(min_length=1, max_length=64, pattern=r"^[A-Za-z0-9_.-]+$")
    body_mass_kg: float = Field(ge=20.0, le=250.0)
    height_m: float = Field(ge=1.0, le=2.3)
    max_evals: int = Field(16, ge=2, le=100, description="points compared; 16 = the paper's H_max 15 + 1")
    seed: int = 0
    use_prior: bool = Field(True, description="first point from the stored population's fit, when there is one")
    hyperparameters: dict[str, float | int | str | list[float] | list[int]] = Field(default_factory=dict)


class WindowMeasurement(Message):
    """What an answerer measured of one trial (the simulated subject): the
    window [t0, t1] it measured and the effort and jerk in it."""

    t0: float = Stamp
    t1: float = Stamp
    effort_n: float = Field(ge=0.0, description="mean planar force [N]")
    jerk: float = Field(ge=0.0, description="mean jerk magnitude of the base [m/s^3]")
    samples: int = Field(0, ge=0, description="force samples in the window")


class Answer(Message):
    """pi(B, A): -1 B (the candidate) is better, 0 the same, +1 A (the best) is better."""

    answer_id: str = Field(min_length=1, max_length=64)
    iteration: int = Field(ge=1, description="the comparison this answers, 1-based")
    pi: Literal[-1, 0, 1]
    measured: dict[Literal["A", "B"], WindowMeasurement] = Field(
        default_factory=dict, description="optional: the windows the answerer measured (the simulated subject)")


class Trial(Message):
    """One set on the robot, as the controller confirmed it: from its
    confirmation (applied_at) to the next change, an answer, an e-stop or a
    restart (ended_at; None while it runs)."""

    trial_id: str
    iteration: int = Field(ge=0, description="comparisons answered when it started: it belongs to comparison iteration + 1")
    which: Literal["A", "B"]
    params: AdmittanceParams
    applied_at: float = Stamp
    ended_at: float | None = None
    end_reason: str | None = None
    discarded: str | None = Field(None, description="why it does not count (an interrupted trial), or None")

    def ran_s(self, now: float) -> float:
        """How long it has run [s]."""
        return (self.ended_at if self.ended_at is not None else now) - self.applied_at


class ApplySet(Message):
    which: Literal["A", "B"]


class ProfileRequest(Message):
    subject: str = Field(min_length=1, max_length=64, pattern=r"^[A-Za-z0-9_.-]+$")


class AnsweredComparison(Message):
    answer_id: str
    iteration: int
    pi: int
    a: AdmittanceParams
    b: AdmittanceParams
    retest: bool = Field(False, description="B was a set already tested: the recommendation against its runner-up")
    time: float | None = Field(None, description="when the optimizer accepted it")
    trials: dict[Literal["A", "B"], Trial] = Field(default_factory=dict, description="the two trials it judged")
    measured: dict[Literal["A", "B"], WindowMeasurement] = Field(default_factory=dict)


class SessionState(Message):
    stamp: float = Stamp
    seq: int = Seq
    session_id: str | None = None
    subject: str | None = None
    iteration: int = Field(0, description="comparisons answered so far")
    max_comparisons: int = 0
    active: Literal["A", "B"] | None = None
    active_since: float | None = None
    a: AdmittanceParams | None = Field(None, description="the best so far")
    b: AdmittanceParams | None = Field(None, description="the candidate")
    retest: bool = Field(False, description="the open comparison re-tests B, a set already tested, against A")
    region: list[tuple[float, float]] | None = Field(
        None, description="per optimised variable, the (low, high) range that likely holds the optimum (the optimizer's optimum_region)")
    answers: list[AnsweredComparison] = Field(default_factory=list)
    finished: bool = False
    abandoned: bool = Field(False, description="closed without a result (wander tune --abandon)")
    min_trial_s: float = Field(0.0, description="each set of a comparison runs at least this long before an answer")
    trials: list[Trial] = Field(default_factory=list, description="the open comparison's trials, oldest first")
    on_robot: AdmittanceParams | None = Field(None, description="what the controller last confirmed it runs")
    note: str = Field("", description="what the last change did, in words (a discarded trial, the profile written)")


class SurrogateGrid(Message):
    """The learnt surrogate over the (M, D) box, for pictures."""

    session_id: str
    subject: str
    m: list[float]
    d: list[float]
    f: list[list[float]] = Field(description="f[i][j] at (m[j], d[i])")
    samples: list[list[float]]
    best: list[float]
    region: list[tuple[float, float]] | None = Field(
        None, description="(M low, M high) and (D low, D high) that likely hold the optimum (the optimizer's optimum_region)")


class RecordStart(Message):
    name: str | None = Field(None, pattern=r"^[A-Za-z0-9_.-]{1,80}$", description="file name stem; default a time stamp")
    subject: str | None = None
    condition: str | None = None
    metadata: dict[str, str] = Field(default_factory=dict)


class Mark(Message):
    """A session event for the recording's /events channel."""

    kind: str = Field(min_length=1, max_length=64)
    detail: dict[str, str | float | int | bool | None] = Field(default_factory=dict)


class RecordStatus(Message):
    recording: bool
    name: str | None = None
    files: list[str] = Field(default_factory=list)
    messages: int = 0
    dropped: int = 0


class ProfileResult(Message):
    """One finished session's result, kept in the profile's history."""

    date: str
    session_id: str
    params: AdmittanceParams


class Profile(Message):
    subject: str
    body_mass_kg: float
    height_m: float
    date: str
    params: AdmittanceParams
    session_id: str
    history: list[ProfileResult] = Field(default_factory=list, description="every finished session's result, oldest first")


class ProfileList(Message):
    profiles: list[Profile] = Field(default_factory=list)


ALL_MESSAGES: tuple[type[Message], ...] = (
    Wrench,
    VelocityCommand,
    Odometry,
    AdmittanceParams,
    ParamsRequest,
    SafetyState,
    FaultEvent,
    EStop,
    BaseState,
    EStopRelease,
    TareRequest,
    TareReply,
    Rejection,
    Diagnostics,
    SessionStart,
    WindowMeasurement,
    Answer,
    Trial,
    ApplySet,
    ProfileRequest,
    SessionState,
    SurrogateGrid,
    RecordStart,
    Mark,
    RecordStatus,
    Profile,
    ProfileList,
)
