"""Configuration of the admittance controller and its supervisor."""

from __future__ import annotations

from pydantic import Field, model_validator

from wander import params as paper
from wander.config.section import Section


class Bound(Section):
    lo: float
    hi: float

    @model_validator(mode="after")
    def _ordered(self):
        if not self.lo < self.hi:
            raise ValueError(f"lower bound {self.lo} must be below upper bound {self.hi}")
        return self

    def contains(self, v: float) -> bool:
        return self.lo <= v <= self.hi


class ParamBounds(Section):
    # Paper Table I's box for M and D. The rotational bounds contain Table I's
    # ratios applied to that box.
    M: Bound = Field(default_factory=lambda: Bound(lo=paper.M_RANGE.lo, hi=paper.M_RANGE.hi))
    D: Bound = Field(default_factory=lambda: Bound(lo=paper.D_RANGE.lo, hi=paper.D_RANGE.hi))
    Jz: Bound = Field(default_factory=lambda: Bound(lo=1.0, hi=50.0))
    Dz: Bound = Field(default_factory=lambda: Bound(lo=5.0, hi=100.0))
    # eta = 0 would remove all damping along the motion direction.
    eta: Bound = Field(default_factory=lambda: Bound(lo=0.1, hi=1.0))


class InitialParams(Section):
    # LT2 of the paper's evaluation (Section IV-A).
    M: float = Field(paper.LT2.M, gt=0.0)
    D: float = Field(paper.LT2.D, gt=0.0)


class MotionLimits(Section):
    v_xy_max: float = Field(1.0, gt=0.0, le=3.0, description="m/s")
    w_max: float = Field(1.0, gt=0.0, le=3.0, description="rad/s")
    a_xy_max: float = Field(1.0, gt=0.0, le=5.0, description="m/s^2")
    alpha_max: float = Field(2.0, gt=0.0, le=10.0, description="rad/s^2")


class SensorMount(Section):
    """Pose of the FT sensor in the base frame: rotation (roll, pitch, yaw in
    degrees, applied as R = Rz(yaw) Ry(pitch) Rx(roll)) and the sensor
    origin's position (lever arm, metres)."""

    rpy_deg: tuple[float, float, float] = (0.0, 0.0, 0.0)
    lever_arm_m: tuple[float, float, float] = (0.0, 0.0, 0.0)


WRENCH_AXES = ("Fx", "Fy", "Fz", "Tx", "Ty", "Tz")


class SensorRange(Section):
    # Paper Section II-A: 4000 N perpendicular to the torso (x), 1800 N on the
    # other axes. The torque range is not stated there; 150 N m is our default.
    force_n: tuple[float, float, float] = (4000.0, 1800.0, 1800.0)
    torque_nm: tuple[float, float, float] = (150.0, 150.0, 150.0)

    def beyond(self, values) -> list[str]:
        """The axes (Fx, Fy, Fz, Tx, Ty, Tz: as many as values given) whose
        value the sensor cannot measure: beyond its range, or not finite."""
        limits = self.force_n + self.torque_nm
        return [axis for axis, v, r in zip(WRENCH_AXES, values, limits) if not abs(v) <= r]


class AdmittanceConfig(Section):
    initial: InitialParams = Field(default_factory=InitialParams)
    bounds: ParamBounds = Field(default_factory=ParamBounds)
    # The planned parameters (Table I's rule by default): Jz = jz_ratio M,
    # Dz = dz_ratio D, and eta, wherever a request names only M and D.
    jz_ratio: float = Field(paper.JZ_PER_M, gt=0.0, le=10.0)
    dz_ratio: float = Field(paper.DZ_PER_D, gt=0.0, le=10.0)
    eta: float = Field(paper.ETA, gt=0.0, le=1.0)
    limits: MotionLimits = Field(default_factory=MotionLimits)
    # The sensor resolution is about 0.3-0.4 N (Section II-A).
    force_deadband_n: float = Field(1.0, ge=0.0, le=20.0)
    torque_deadband_nm: float = Field(0.15, ge=0.0, le=5.0)
    deadband_hysteresis: float = Field(0.25, ge=0.0, lt=1.0, description="fraction of the band")
    lowpass_hz: float | None = Field(None, gt=0.0, le=500.0)
    mount: SensorMount = Field(default_factory=SensorMount)
    sensor_range: SensorRange = Field(default_factory=SensorRange)
    tare_on_start: bool = True
    tare_samples: int = Field(300, ge=1, le=100_000)
    tare_max_std_n: float = Field(3.0, gt=0.0, le=100.0, description="refuse to tare a person who is moving")
    tare_max_force_n: float = Field(
        40.0, gt=0.0, le=1000.0,
        description="refuse a re-tare under a steady push: the planar force may differ this much from the "
                    "last zero")
    tare_max_torque_nm: float = Field(5.0, gt=0.0, le=100.0, description="the same for the yaw torque")
    wrench_timeout_ms: float = Field(50.0, ge=2.0, le=1000.0)
    transient_timeout_ms: float = Field(
        250.0, ge=0.0, le=2000.0,
        description="a wrench timeout that clears within this long does not wait for the person to come back to "
                    "rest (0: every timeout does)")
    dt_max_s: float = Field(0.02, gt=0.0, le=0.2, description="bound on a step's dt from stamps")
    max_clock_skew_s: float = Field(0.05, gt=0.0, le=60.0, description="stamps further ahead are invalid")
    # 80 ms: no input older than 100 ms is acted on (the stated bound), with a
    # margin; a busy computer's loop latency stays below it.
    max_input_age_ms: float = Field(80.0, ge=1.0, le=1000.0, description="older wrenches are dropped (stale)")
    # Above the age bound: one stream on one clock never jumps more than its ages differ.
    max_stamp_jump_ms: float = Field(
        120.0, ge=1.0, le=10_000.0,
        description="a stamp may run ahead of the last one by the receiver's elapsed time plus this; more is a "
                    "second stream (invalid)")
    watchdog_hz: float = Field(500.0, ge=50.0, le=5000.0)

    def planned(self, m: float, d: float) -> tuple[float, float, float]:
        """(Jz, Dz, eta) for a translational (M, D), by the rule above."""
        return paper.planned(m, d, self.jz_ratio, self.dz_ratio, self.eta)

    @model_validator(mode="after")
    def _initial_inside_bounds(self):
        b = self.bounds
        if not b.M.contains(self.initial.M):
            raise ValueError(f"initial.M = {self.initial.M} is outside bounds.M [{b.M.lo}, {b.M.hi}]")
        if not b.D.contains(self.initial.D):
            raise ValueError(f"initial.D = {self.initial.D} is outside bounds.D [{b.D.lo}, {b.D.hi}]")
        return self
