"""Message models: one definition per message.

Each model gives validation (pydantic v2), the wire encoding (compact JSON)
and the JSON Schema the recorder registers in MCAP. NaN and infinity are
rejected at parse time (``allow_inf_nan=False``), unknown fields are rejected
(``extra="forbid"``) so a misspelt field is an error rather than a silent
default, and messages are immutable once built.

Units are SI throughout: seconds, metres, radians, newtons, newton-metres,
kilograms. ``stamp`` is seconds since the Unix epoch, taken by the producer
at the moment the data was measured or computed. Every field's description
ends with its unit in brackets (``[N]``, ``[m/s]``; ``[-]`` for a number
without unit, a flag or a text), so the JSON Schema in a recording, the
Foxglove live view and the CSV export all say it (wander.bus.schemas reads it).
"""

from __future__ import annotations

from typing import Annotated, Any, Literal, Self, TypeVar

from pydantic import BaseModel, BeforeValidator, ConfigDict, Field

from wander.names import SUBJECT_PATTERN, SUBJECT_RULE
from wander.bus.errors import ErrorCode
from wander.params import H_MAX


class Message(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, frozen=True)

    def to_bytes(self) -> bytes:
        # model_dump_json's own serializer, without its str round trip (the loop's rate)
        return self.__pydantic_serializer__.to_json(self)

    @classmethod
    def new(cls, **fields: Any) -> Self:
        """``cls(**fields)``: the same validation, without pydantic's
        ``__init__`` around it (a message a step, at the loop's rate)."""
        return cls.__pydantic_validator__.validate_python(fields)

    @classmethod
    def from_bytes(cls, data: bytes | bytearray | memoryview) -> Self:
        return cls.model_validate_json(bytes(data))

    @classmethod
    def schema_json(cls) -> dict:
        return cls.model_json_schema()


# Before 2100: a stamp beyond is no clock's, and would poison "the last stamp".
STAMP_MAX = 4_102_444_800.0
Stamp = Field(gt=0.0, lt=STAMP_MAX, description="when it was measured or computed, seconds since the Unix epoch [s]")
Seq = Field(ge=0, description="per-publisher sequence number [-]")
# A position or speed no robot reaches: larger values are corrupt, not data.
_LENGTH, _SPEED, _ACCEL = dict(ge=-1e6, le=1e6), dict(ge=-100.0, le=100.0), dict(ge=-1e4, le=1e4)


def _text(what: str, default: Any = ..., **kw) -> Any:
    """A field without unit: a text, flag, identifier or count."""
    return Field(default, description=f"{what} [-]", **kw)


class Vector3(Message):
    """Three components; the field that holds one names their unit (Force and Torque say it on each)."""

    x: float = Field(0.0, description="x component [-]")
    y: float = Field(0.0, description="y component [-]")
    z: float = Field(0.0, description="z component [-]")


class Force(Vector3):
    x: float = Field(0.0, description="force along x [N]")
    y: float = Field(0.0, description="force along y [N]")
    z: float = Field(0.0, description="force along z [N]")


class Torque(Vector3):
    x: float = Field(0.0, description="torque about x [N m]")
    y: float = Field(0.0, description="torque about y [N m]")
    z: float = Field(0.0, description="torque about z [N m]")


def _components(v: Any) -> Any:
    # A plain Vector3 (as the drivers and tests build them) becomes the unit-bearing kind.
    return v.model_dump() if isinstance(v, Vector3) else v


ForceVector = Annotated[Force, BeforeValidator(_components)]
TorqueVector = Annotated[Torque, BeforeValidator(_components)]


class Wrench(Message):
    """A 6-axis force/torque sample, in the frame named by ``frame``."""

    stamp: float = Stamp
    seq: int = Seq
    frame: str = _text("frame the force and torque are in", "ft_sensor")
    force: ForceVector = Field(description="force on the sensor [N]")
    torque: TorqueVector = Field(description="torque on the sensor [N m]")
    saturated: bool = _text("an axis reached the sensor's range", False)
    status: int = _text("device status word; non-zero is a fault", 0, ge=0)

    @classmethod
    def of(cls, stamp: float, seq: int, values, **fields) -> "Wrench":
        """From a 6-vector (Fx, Fy, Fz, Tx, Ty, Tz), as the drivers produce it."""
        fx, fy, fz, tx, ty, tz = values.tolist() if hasattr(values, "tolist") else (float(v) for v in values)
        # one validation of the whole (nested dicts), not one per part: the sensor rate
        return cls.__pydantic_validator__.validate_python({"stamp": stamp, "seq": seq,
                                                          "force": {"x": fx, "y": fy, "z": fz},
                                                          "torque": {"x": tx, "y": ty, "z": tz}, **fields})


class VelocityCommand(Message):
    """A base velocity in the robot's body frame."""

    stamp: float = Stamp
    seq: int = Seq
    wrench_seq: int | None = _text("seq of the wrench it was computed from", None, ge=0)
    wrench_stamp: float | None = Field(None, gt=0.0, description="stamp of that wrench [s]")
    vx: float = Field(description="forward velocity, body frame [m/s]")
    vy: float = Field(description="leftward velocity, body frame [m/s]")
    wz: float = Field(description="yaw rate [rad/s]")
    stopping: bool = _text("issued by the safety supervisor, not the admittance law", False)


class Odometry(Message):
    """Pose in the odometry frame; velocity and acceleration in the body frame."""

    stamp: float = Stamp
    seq: int = Seq
    x: float = Field(description="position x, odometry frame [m]", **_LENGTH)
    y: float = Field(description="position y, odometry frame [m]", **_LENGTH)
    yaw: float = Field(description="heading, odometry frame [rad]", **_LENGTH)
    vx: float = Field(description="forward velocity, body frame [m/s]", **_SPEED)
    vy: float = Field(description="leftward velocity, body frame [m/s]", **_SPEED)
    wz: float = Field(description="yaw rate [rad/s]", **_SPEED)
    ax: float = Field(0.0, description="forward acceleration, body frame [m/s^2]", **_ACCEL)
    ay: float = Field(0.0, description="leftward acceleration, body frame [m/s^2]", **_ACCEL)
    alpha: float = Field(0.0, description="yaw acceleration [rad/s^2]", **_ACCEL)


class AdmittanceParams(Message):
    """Virtual mass and damping of paper eq. 1 and the direction factor eta of eq. 4."""

    M: float = Field(gt=0.0, description="translational virtual mass [kg]")
    D: float = Field(gt=0.0, description="translational damping [N s/m]")
    Jz: float = Field(gt=0.0, description="rotational virtual inertia [kg m^2]")
    Dz: float = Field(gt=0.0, description="rotational damping [N m s/rad]")
    eta: float = Field(ge=0.0, le=1.0, description="damping factor along the motion direction (eq. 4) [-]")


class ParamsRequest(Message):
    """A request to change the admittance parameters.

    Omitted Jz, Dz and eta follow the paper's Table I rule from the
    controller's configuration (Table I's rule by default: wander.params)."""

    M: float = Field(description="translational virtual mass [kg]")
    D: float = Field(description="translational damping [N s/m]")
    Jz: float | None = Field(None, description="rotational virtual inertia; None: Table I's rule [kg m^2]")
    Dz: float | None = Field(None, description="rotational damping; None: Table I's rule [N m s/rad]")
    eta: float | None = Field(None, description="damping factor along the motion direction; None: the default [-]")
    request_id: str | None = _text("the requester's id for it", None)


class SafetyState(Message):
    stamp: float = Stamp
    seq: int = Seq
    state: Literal["waiting", "ok", "fault", "estop"] = _text("waiting: tare pending or not yet back at rest")
    faults: list[str] = _text("the active faults' codes", default_factory=list)
    estop_latched: bool = _text("the controller's e-stop latch is engaged", False)
    waiting_for_rest: bool = _text("motion waits for the force to come back inside the dead band", False)
    tared: bool = _text("the FT sensor was tared since start", False)
    reason: str = _text("what motion waits for, in words (empty when ok)", "")


class FaultEvent(Message):
    stamp: float = Stamp
    source: str = _text("the service that raised it")
    code: str = _text("the fault's code, e.g. wrench_timeout")
    detail: str = _text("what happened, in words", "")
    active: bool = _text("false when the fault clears", True)


class EStop(Message):
    """Engage (``engaged=True``) from any console; the supervisor publishes
    ``engaged=False`` only after an explicit release through its queryable."""

    stamp: float = Stamp
    engaged: bool = _text("true: engage; false: the controller's release announcement", True)
    source: str = _text("who (a console, the supervisor)", "unknown")
    reason: str = _text("why, in words", "")


class BaseState(Message):
    """The base bridge's own safety state: its latch and its watchdog."""

    stamp: float = Stamp
    estop_latched: bool = _text("the base bridge's e-stop latch is engaged")
    mode: Literal["ok", "silent", "estop"] = _text("the base bridge's watchdog state")
    cmd_timeout: bool = _text("no valid command for base_bridge.cmd_timeout_ms")
    standstill_fault: str = _text("the standstill check that failed and latched (base_bridge.standstill), or empty",
                                  "")
    standstill_detail: str = _text("its figures, in words", "")
    hard_stop: bool = _text("the base's own hard stop is engaged (BaseDriver.hard_stop)", False)
    hard_stop_available: bool = _text("the driver has a hard stop (a ROS 2 base: base_bridge.ros2.hard_stop_topic)",
                                      True)
    release_check: str = _text("what the last release after a standstill fault checked, and its outcome", "")


class EStopRelease(Message):
    source: str = _text("who", "unknown")
    reason: str = _text("why, in words", "")


class TareRequest(Message):
    samples: int | None = _text("samples to average; None: the controller's admittance.tare_samples", None,
                                ge=1, le=100_000)


class TareReply(Message):
    force: ForceVector = Field(description="the force bias removed [N]")
    torque: TorqueVector = Field(description="the torque bias removed [N m]")
    samples: int = _text("samples averaged")


class Rejection(Message):
    """The error reply of every queryable: why a request was refused."""

    reason: str = _text("why, in words")
    field: str | None = _text("the request's field at fault, if one", None)
    code: ErrorCode = _text("the error code", ErrorCode.REFUSED)


class LoopTiming(Message):
    period_ms_mean: float = Field(0.0, description="loop period, mean [ms]")
    period_ms_max: float = Field(0.0, description="loop period, max [ms]")
    work_us_median: float = Field(0.0, description="work per iteration, median [us]")
    work_us_max: float = Field(0.0, description="work per iteration, max [us]")


class ServiceValues(Message):
    """Base of a service's own figures in its Diagnostics (``values``)."""


V = TypeVar("V", bound=ServiceValues)


class AdmittanceValues(ServiceValues):
    step_us_median: float = Field(0.0, description="controller step, median [us]")
    step_us_max: float = Field(0.0, description="controller step, max [us]")
    M: float = Field(description="translational virtual mass [kg]")
    D: float = Field(description="translational damping [N s/m]")
    state: str = _text("the supervisor's state")
    reason: str = _text("what motion waits for", "")


class BaseBridgeValues(ServiceValues):
    x: float = Field(description="position x, odometry frame [m]")
    y: float = Field(description="position y, odometry frame [m]")
    yaw: float = Field(description="heading [rad]")
    speed: float = Field(description="planar speed [m/s]")
    estop: bool = _text("the base bridge's e-stop latch is engaged")
    cmd_timeout: bool = _text("no valid command for base_bridge.cmd_timeout_ms")
    standstill_fault: str = _text("the standstill check latched, or empty", "")
    travelled: float = Field(0.0, description="the base's path length as its driver knows it [m] (the simulated "
                                              "base: its true path, whatever its odometry says; else 0)")
    fault_began: float = Field(0.0, description="when the simulated base's fault began (wall clock [s]; "
                                                 "base_bridge.model.fault), or 0")


class Diagnostics(Message):
    stamp: float = Stamp
    seq: int = Seq
    service: str = _text("the service's name")
    uptime_s: float = Field(description="time since the service started [s]")
    received: dict[str, int] = _text("samples and queries received, per input (counts)", default_factory=dict)
    accepted: dict[str, int] = _text("received and acted on, per input (counts)", default_factory=dict)
    dropped_invalid: dict[str, int] = _text("dropped as invalid, per input (counts)", default_factory=dict)
    dropped_stale: dict[str, int] = _text("dropped as too old or out of order, per input (counts)",
                                          default_factory=dict)
    published: dict[str, int] = _text("samples published, per output (counts)", default_factory=dict)
    last_rejection: str = _text("the last drop's reason", "")
    loops: dict[str, LoopTiming] = _text("timing of each periodic loop (units in LoopTiming)", default_factory=dict)
    values: dict[str, float | int | str | bool] = _text(
        "the service's own figures (their units: the service's values model, e.g. AdmittanceValues)",
        default_factory=dict)

    def values_as(self, model: type[V]) -> V:
        """The service's figures as its own model (ValidationError if they are not)."""
        return model.model_validate(self.values)

    @property
    def dropped(self) -> int:
        return sum(self.dropped_invalid.values()) + sum(self.dropped_stale.values())


class SessionStart(Message):
    """Start a tuning session (paper Section IV-A, optimisation phase)."""

    subject: str = _text(f"subject id ({SUBJECT_RULE})", min_length=1, max_length=64, pattern=SUBJECT_PATTERN)
    body_mass_kg: float = Field(ge=20.0, le=250.0, description="the subject's body mass [kg]")
    height_m: float = Field(ge=1.0, le=2.3, description="the subject's height [m]")
    max_evals: int = _text(f"points compared; {H_MAX + 1} = the paper's H_max {H_MAX} + 1", H_MAX + 1, ge=2, le=100)
    seed: int = _text("the optimizer's random seed", 0)
    use_prior: bool = _text("first point from the stored population's fit, when there is one", True)
    hyperparameters: dict[str, float | int | str | list[float] | list[int]] = _text(
        "optimizer hyperparameters (docs/tuning.md's table gives each one's meaning)", default_factory=dict)
    request_id: str = _text("the same id on a retried start (its reply was lost) gets the session it started",
                            "", max_length=64, pattern=r"^[A-Za-z0-9_-]*$")


class WindowMeasurement(Message):
    """What an answerer measured of one trial (the simulated subject): the
    window [t0, t1] it measured and the effort and jerk in it."""

    t0: float = Field(gt=0.0, lt=STAMP_MAX, description="window start, seconds since the Unix epoch [s]")
    t1: float = Field(gt=0.0, lt=STAMP_MAX, description="window end, seconds since the Unix epoch [s]")
    effort_n: float = Field(ge=0.0, description="mean planar force [N]")
    jerk: float = Field(ge=0.0, description="mean jerk magnitude of the base [m/s^3]")
    samples: int = _text("force samples in the window", 0, ge=0)


class Answer(Message):
    """pi(B, A): -1 B (the candidate) is better, 0 the same, +1 A (the best) is better; graded,
    -2 B much better, +2 A much better."""

    answer_id: str = _text("the answer's id (idempotent)", min_length=1, max_length=64)
    iteration: int = _text("the comparison this answers, 1-based", ge=1)
    pi: Literal[-2, -1, 0, 1, 2] = _text("pi(B, A) of paper eq. 6: -1 B better, 0 the same, +1 A better; "
                                         "graded: -2 B much better, +2 A much better")
    measured: dict[Literal["A", "B"], WindowMeasurement] = _text(
        "optional: the windows the answerer measured (the simulated subject)", default_factory=dict)


class Trial(Message):
    """One set on the robot, as the controller confirmed it: from its
    confirmation (applied_at) to the next change, an answer, an e-stop or a
    restart (ended_at; None while it runs)."""

    trial_id: str = _text("the trial's id")
    iteration: int = _text("comparisons answered when it started: it belongs to comparison iteration + 1", ge=0)
    which: Literal["A", "B"] = _text("set A (the best) or B (the candidate)")
    params: AdmittanceParams = _text("the parameters the controller confirmed (units in AdmittanceParams)")
    applied_at: float = Field(gt=0.0, lt=STAMP_MAX, description="the controller's confirmation, Unix time [s]")
    ended_at: float | None = Field(None, description="when it ended, Unix time; None while it runs [s]")
    end_reason: str | None = _text("why it ended", None)
    discarded: str | None = _text("why it does not count (an interrupted trial), or None", None)

    def ran_s(self, now: float) -> float:
        """How long it has run [s]."""
        return (self.ended_at if self.ended_at is not None else now) - self.applied_at


class ApplySet(Message):
    which: Literal["A", "B"] = _text("set A (the best) or B (the candidate)")


class ProfileRequest(Message):
    subject: str = _text(f"subject id ({SUBJECT_RULE})", min_length=1, max_length=64, pattern=SUBJECT_PATTERN)


class AnsweredComparison(Message):
    answer_id: str = _text("the answer's id")
    iteration: int = _text("the comparison it answered, 1-based")
    pi: int = _text("pi(B, A) of paper eq. 6: -1 B better, 0 the same, +1 A better (graded: -2 / +2 much better)")
    a: AdmittanceParams = _text("set A, the best then (units in AdmittanceParams)")
    b: AdmittanceParams = _text("set B, the candidate (units in AdmittanceParams)")
    retest: bool = _text("B was a set already tested: the recommendation against its runner-up", False)
    best: AdmittanceParams | None = _text(
        "the best after this answer, set A of the next comparison: the set this answer preferred (or kept), "
        "unless ``doubt`` says why not (units in AdmittanceParams)", None)
    doubt: str | None = _text("why the best after this answer is not the set it preferred, and what comes next "
                              "(None: it is)", None)
    time: float | None = Field(None, description="when the optimizer accepted it, Unix time [s]")
    trials: dict[Literal["A", "B"], Trial] = _text("the two trials it judged", default_factory=dict)
    measured: dict[Literal["A", "B"], WindowMeasurement] = _text("the windows the answerer measured",
                                                                 default_factory=dict)


class PersonConsistency(Message):
    """How often the person's answers disagree with the optimizer's model (the optimizer's consistency)."""

    wrong_share: float = Field(ge=0.0, le=1.0, description="share of comparisons of two random sets the person would "
                               "answer wrong, at the noise level the answers show [-]")
    low: float = Field(ge=0.0, le=1.0, description="its 90 % interval, low end [-]")
    high: float = Field(ge=0.0, le=1.0, description="its 90 % interval, high end [-]")
    disbelieved: int = Field(ge=0, description="answers so far the model disbelieves [-]")
    words: str = _text("the same, in words")


class SessionState(Message):
    stamp: float = Stamp
    seq: int = Seq
    session_id: str | None = _text("the session's id", None)
    subject: str | None = _text("subject id", None)
    iteration: int = _text("comparisons answered so far", 0)
    max_comparisons: int = _text("comparisons in the session", 0)
    active: Literal["A", "B"] | None = _text("the set on the robot", None)
    active_since: float | None = Field(None, description="since when, Unix time [s]")
    a: AdmittanceParams | None = _text("the best so far (units in AdmittanceParams)", None)
    b: AdmittanceParams | None = _text("the candidate (units in AdmittanceParams)", None)
    retest: bool = _text("the open comparison re-tests B, a set already tested, against A", False)
    doubt: str | None = _text("why A, the best, is not the set the last answer preferred (None: it is)", None)
    region: list[tuple[float, float]] | None = _text(
        "per optimised variable, the (low, high) range that likely holds the optimum (the optimizer's "
        "optimum_region), in that variable's unit (M: kg, D: N s/m)", None)
    answers: list[AnsweredComparison] = _text("every comparison answered", default_factory=list)
    consistency: PersonConsistency | None = _text("how often the answers disagree with the model (None: too few "
                                                  "answers yet)", None)
    settled: str | None = _text("when more comparisons are unlikely to change the best: why, and the offer to "
                                "finish (None otherwise)", None)
    finished: bool = _text("the session ended with a result", False)
    abandoned: bool = _text("closed without a result (wander tune --abandon)", False)
    min_trial_s: float = Field(0.0, description="each set of a comparison runs at least this long before an answer [s]")
    trials: list[Trial] = _text("the open comparison's trials, oldest first", default_factory=list)
    on_robot: AdmittanceParams | None = _text("what the controller last confirmed it runs", None)
    note: str = _text("what the last change did, in words (a discarded trial, the profile written)", "")


class SurrogateGrid(Message):
    """The learnt surrogate over the (M, D) box, for pictures."""

    session_id: str = _text("the session's id")
    subject: str = _text("subject id")
    m: list[float] = Field(description="grid of virtual masses [kg]")
    d: list[float] = Field(description="grid of dampings [N s/m]")
    f: list[list[float]] = _text("the surrogate f_hat (eq. 7), f[i][j] at (m[j], d[i])")
    samples: list[list[float]] = _text("the tested (M, D) sets, in kg and N s/m")
    best: list[float] = _text("the best (M, D), in kg and N s/m")
    region: list[tuple[float, float]] | None = _text(
        "(M low, M high) in kg and (D low, D high) in N s/m that likely hold the optimum (the optimizer's "
        "optimum_region)", None)


class RecordStart(Message):
    name: str | None = _text("file name stem; default a time stamp", None, pattern=r"^[A-Za-z0-9_.-]{1,80}$")
    subject: str | None = _text(f"subject id ({SUBJECT_RULE})", None, max_length=64, pattern=SUBJECT_PATTERN)
    condition: str | None = _text("condition, e.g. LT1", None)
    metadata: dict[str, str] = _text("more session metadata", default_factory=dict)


class Mark(Message):
    """A session event for the recording's /events channel."""

    kind: str = _text("the event, e.g. condition_start", min_length=1, max_length=64)
    detail: dict[str, str | float | int | bool | None] = _text("what goes with it", default_factory=dict)


class RecordStatus(Message):
    recording: bool = _text("a recording is open")
    name: str | None = _text("its name", None)
    files: list[str] = _text("its files", default_factory=list)
    messages: int = _text("messages written", 0)
    dropped: int = _text("samples this recording lost on the bus (gaps in seq); the service's total is in its "
                         "diagnostics", 0)


class ProfileResult(Message):
    """One finished session's result, kept in the profile's history."""

    date: str = _text("when, ISO 8601")
    session_id: str = _text("the session's id")
    params: AdmittanceParams = _text("the result (units in AdmittanceParams)")


class Profile(Message):
    subject: str = _text(f"subject id ({SUBJECT_RULE})", max_length=64, pattern=SUBJECT_PATTERN)
    body_mass_kg: float = Field(description="the subject's body mass [kg]")
    height_m: float = Field(description="the subject's height [m]")
    date: str = _text("when, ISO 8601")
    params: AdmittanceParams = _text("the personalised parameters (units in AdmittanceParams)")
    session_id: str = _text("the session that found them")
    history: list[ProfileResult] = _text("every finished session's result, oldest first", default_factory=list)


class ProfileList(Message):
    profiles: list[Profile] = _text("stored profiles", default_factory=list)


ALL_MESSAGES: tuple[type[Message], ...] = (
    Vector3,
    Force,
    Torque,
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
