"""The whole controller as a pure object: validated wrench in, velocity
command out, with the supervisor deciding whether the law may move the robot.

No I/O and no clocks of its own: every call is given the sample's receipt
time on a monotonic clock (``rx``, for the silence watchdog) and the wall
time (``wall``, for the stamps of what it produces). The node, the
in-process simulation and the tests all drive this same object.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from wander.config.admittance import AdmittanceConfig
from wander.admittance.law import Gains, zoh_step
from wander.motion import limited
from wander.admittance.supervisor import Supervisor
from wander.admittance.wrench_filter import WrenchFilter
from wander.bus.errors import InputRejected, RejectKind, RequestRejected
from wander.bus.stamps import StampBounds, check_stamp
from wander.bus.messages import AdmittanceParams, FaultEvent, ParamsRequest, SafetyState, Vector3, VelocityCommand, Wrench

# While stopped for silence, a zero command is still repeated this often, so
# the base keeps hearing a live controller that wants it stopped.
IDLE_REPEAT_S = 0.02
# Odometry older than this says nothing about the base's velocity now.
ODOM_FRESH_S = 0.1
# The controller's own threads stalled at least this long (a frozen process):
# what it last commanded is history, the base's measured velocity is not.
STALL_S = 0.05
# Out-of-order wrenches this many within this window mean two streams interleave
# on the wrench key (a second publisher): a fault, not a silent starvation.
INTERLEAVED_DROPS = 10
INTERLEAVED_WINDOW_S = 0.1
INTERLEAVED_CLEAR_S = 1.0
ZERO_VELOCITY = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class TareOutcome:
    """How a tare ended: ``ok`` with the new bias, or refused with the reason
    (the previous bias kept)."""

    ok: bool
    reason: str
    bias: tuple[float, ...]
    samples: int


class MeasuredVelocity(NamedTuple):
    """The base's measured velocity (body frame) from odometry, and its stamp."""

    stamp: float
    vx: float
    vy: float
    wz: float


class SafetyKey(NamedTuple):
    """What the safety state depends on: a change of any is a new state to publish."""

    name: str  # "estop", "fault", "ok" or "waiting"
    faults: tuple[str, ...]
    estop: bool
    need_rest: bool
    tared: bool


class AdmittancePipeline:
    def __init__(self, cfg: AdmittanceConfig, source: str = "admittance"):
        self.cfg = cfg
        jz, dz, eta = cfg.planned(cfg.initial.M, cfg.initial.D)
        self.gains = Gains(M=cfg.initial.M, D=cfg.initial.D, Jz=jz, Dz=dz, eta=eta)
        self.filter = WrenchFilter(cfg)
        self.sensor_range = cfg.sensor_range
        self.stamp_bounds = StampBounds(cfg.max_input_age_ms * 1e-3, cfg.max_clock_skew_s, cfg.max_stamp_jump_ms * 1e-3)
        self.supervisor = Supervisor(source, transient_s=cfg.transient_timeout_ms * 1e-3)
        self._v: tuple[float, float, float] = ZERO_VELOCITY  # the law's state, (vx, vy, wz) as floats (``v``)
        self.last_stamp: float | None = None
        self.last_wall: float | None = None
        self.last_rx: float | None = None
        self.last_seen_rx: float | None = None  # the last call of any kind: stalls show as gaps here
        self.measured: MeasuredVelocity | None = None
        self._order_drops: list[float] = []  # receipt times of recent out-of-order wrenches
        self.last_tick_rx: float | None = None
        self.last_idle_pub_rx = -math.inf
        self.seq = 0
        self.allowed = False
        self.tare_outcome: TareOutcome | None = None
        if cfg.tare_on_start:
            self.filter.tare.start(cfg.tare_samples)
        else:
            self.filter.tare.done = True

    @property
    def v(self) -> np.ndarray:
        """The commanded velocity, body frame (vx, vy, wz): the law's state."""
        return np.array(self._v)

    # ----- inputs -------------------------------------------------------------
    def validate(self, stamp: float, values: tuple[float, ...], wall: float) -> None:
        """InputRejected for a sample of these six values: beyond the sensor
        range, stamped in the future, older than ``max_input_age_ms``, not
        after the last one, or ahead of it by more than the receiver's clock
        advanced (plus ``max_stamp_jump_ms``: a second stream must not make
        the real one stale)."""
        axes = self.sensor_range.beyond(values)
        if axes:
            raise InputRejected(RejectKind.INVALID, f"wrench beyond the sensor range on {','.join(axes)}")
        last = None if self.last_stamp is None else (self.last_stamp, self.last_wall)
        check_stamp("wrench", stamp, wall, last, self.stamp_bounds)

    def observe_odometry(self, stamp: float, vx: float, vy: float, wz: float) -> None:
        """The base's measured velocity (body frame), for resuming after a gap."""
        if self.measured is None or stamp > self.measured.stamp:
            self.measured = MeasuredVelocity(stamp, vx, vy, wz)

    def _resync(self, wall: float) -> None:
        """After a gap, continue from what the base does, not from what this
        controller last asked: zero when nothing fresh is known (the base
        bridge's own acceleration limit then ramps the base)."""
        m = self.measured
        fresh = m is not None and abs(wall - m.stamp) <= ODOM_FRESH_S
        self._v = (m.vx, m.vy, m.wz) if fresh else ZERO_VELOCITY

    def on_wrench(self, w: Wrench, rx: float, wall: float) -> VelocityCommand:
        """A wrench received (``rx``: the receiver's monotonic clock, ``wall``: its wall clock)."""
        f, t = w.force, w.torque
        self.take_sample(w.stamp, (f.x, f.y, f.z, t.x, t.y, t.z), w.saturated, w.status, rx, wall)
        return self._command(wall, w.seq, w.stamp)

    def take_sample(self, stamp: float, raw: tuple[float, ...], saturated: bool, status: int, rx: float,
                    wall: float) -> tuple[float, float, float, bool]:
        """``on_wrench`` for a wrench's fields, without the command's message, for an in-process loop
        that hands its simulated sensor's sample over and the command on (the
        command's stamp is ``wall``): (vx, vy, wz, stopping)."""
        try:
            self.validate(stamp, raw, wall)
        except InputRejected as exc:
            if exc.kind is RejectKind.STALE and self.last_stamp is not None and stamp <= self.last_stamp:
                self._out_of_order(rx, wall)
            raise
        if "second_wrench_stream" in self.supervisor.faults and \
                (not self._order_drops or rx - self._order_drops[-1] > INTERLEAVED_CLEAR_S):
            self.supervisor.clear_fault("second_wrench_stream", wall)
        dt = 0.0 if self.last_stamp is None else min(stamp - self.last_stamp, self.cfg.dt_max_s)
        # The law integrates in stamp time (the sensed signal's own clock); the
        # limits act in receipt time, so no backlog or burst can step the command.
        dt_limit = dt if self.last_rx is None else min(dt, max(rx - self.last_rx, 0.0))
        if self._gap(rx) or (self.last_rx is not None and rx - self.last_rx > self.cfg.wrench_timeout_ms * 1e-3):
            self._resync(wall)
        self.last_stamp, self.last_wall, self.last_rx, self.last_tick_rx = stamp, wall, rx, rx
        sup = self.supervisor
        sup.clear_fault("wrench_timeout", wall)
        if saturated:
            sup.raise_fault("saturated", "the FT sensor reached its range", wall)
        else:
            sup.clear_fault("saturated", wall)
        if status != 0:
            sup.raise_fault("sensor_status", f"device status 0x{status:08x}", wall)
        else:
            sup.clear_fault("sensor_status", wall)
        self._feed_tare(raw)
        t_ext = self.filter(raw, dt)
        self._advance(t_ext, dt, dt_limit)
        vx, vy, wz = self._v
        return vx, vy, wz, not self.allowed

    def _out_of_order(self, rx: float, wall: float) -> None:
        drops = [t for t in self._order_drops if rx - t <= INTERLEAVED_WINDOW_S] + [rx]
        self._order_drops = drops
        if len(drops) >= INTERLEAVED_DROPS:
            self.supervisor.raise_fault("second_wrench_stream",
                                        f"{len(drops)} wrenches out of order within {1e3 * INTERLEAVED_WINDOW_S:.0f} ms: "
                                        "two streams on the wrench key", wall)

    def _gap(self, rx: float) -> bool:
        """Whether this controller itself stood still (frozen) since its last call."""
        stalled = self.last_seen_rx is not None and rx - self.last_seen_rx > STALL_S
        self.last_seen_rx = rx
        return stalled

    def on_tick(self, rx: float, wall: float) -> VelocityCommand | None:
        """The silence watchdog; call it often (``watchdog_hz``)."""
        stalled = self._gap(rx)
        if self.last_rx is None:
            return None
        if rx - self.last_rx <= self.cfg.wrench_timeout_ms * 1e-3:
            return None
        if stalled:
            self._resync(wall)
        dt = min(max(rx - (self.last_tick_rx or rx), 0.0), self.cfg.dt_max_s)
        self.last_tick_rx = rx
        self.supervisor.raise_fault(
            "wrench_timeout", f"no valid wrench for more than {self.cfg.wrench_timeout_ms:g} ms", wall
        )
        self._advance((0.0, 0.0, 0.0), dt)
        if self._v == ZERO_VELOCITY and rx - self.last_idle_pub_rx < IDLE_REPEAT_S:
            return None
        self.last_idle_pub_rx = rx
        return self._command(wall, None, None)

    # ----- the law under supervision -----------------------------------------
    def _advance(self, t_ext: tuple[float, float, float], dt: float, dt_limit: float | None = None) -> None:
        """One step of the law (over ``dt``) within the limits (over ``dt_limit``, default dt)."""
        dt_limit = dt if dt_limit is None else dt_limit
        tare = self.filter.tare
        self.allowed = self.supervisor.motion_allowed(
            ready=tare.done and not tare.pending, at_rest=self.filter.deadband.at_rest
        )
        if self.supervisor.estop:
            self._v = ZERO_VELOCITY
        elif self.allowed:
            # The limited command is the law's state (no wind-up), so a
            # limit releasing never makes the command jump.
            self._v = limited(self.cfg.limits, self._v, zoh_step(self.gains, self._v, t_ext, dt), dt_limit)
        else:
            self._v = limited(self.cfg.limits, self._v, ZERO_VELOCITY, dt_limit)

    def _command(self, wall: float, wrench_seq: int | None, wrench_stamp: float | None) -> VelocityCommand:
        self.seq += 1  # the commands sent are numbered
        return VelocityCommand.new(
            stamp=wall,
            seq=self.seq,
            wrench_seq=wrench_seq,
            wrench_stamp=wrench_stamp,
            vx=self._v[0],
            vy=self._v[1],
            wz=self._v[2],
            stopping=not self.allowed,
        )

    # ----- tare -----------------------------------------------------------
    def start_tare(self, samples: int) -> None:
        self.tare_outcome = None
        self.filter.tare.start(samples)

    def _feed_tare(self, raw: tuple[float, ...]) -> None:
        tare = self.filter.tare
        block = tare.feed(raw)
        if block is None:
            return
        refused = self._tare_refusal(block)
        if refused:
            self.tare_outcome = TareOutcome(False, f"{refused}; tare kept", tuple(tare.bias.tolist()), len(block))
            return
        tare.bias = block.mean(axis=0)
        tare.done = True
        self.supervisor.need_rest = True
        self.tare_outcome = TareOutcome(True, "", tuple(tare.bias.tolist()), len(block))

    def _tare_refusal(self, block: np.ndarray) -> str:
        """Why this block is no zero ("" if it is one): the person moved, or
        pushed steadily. A push shows as a mean far from the last zero in the
        base frame; the first tare has no zero to compare with (a sensor's
        offset and the weight it carries are unknown until then)."""
        cfg = self.cfg
        std = block.std(axis=0)
        if float(std[:3].max()) > cfg.tare_max_std_n:
            return f"not at rest: force std-dev {std[:3].max():.2f} N > {cfg.tare_max_std_n:g} N"
        if not self.filter.tare.done:
            return ""
        fx, fy, tz = self.filter.transform.planar(*(block.mean(axis=0) - self.filter.tare.bias))
        push, twist = math.hypot(fx, fy), abs(tz)
        if push > cfg.tare_max_force_n:
            return f"a steady push of {push:.0f} N (> {cfg.tare_max_force_n:g} N): nobody may push while taring"
        if twist > cfg.tare_max_torque_nm:
            return f"a steady twist of {twist:.1f} N m (> {cfg.tare_max_torque_nm:g} N m)"
        return ""

    def cancel_tare(self) -> None:
        self.filter.tare.cancel()

    def tare_bias(self) -> tuple[Vector3, Vector3]:
        b = self.filter.tare.bias
        return Vector3(x=b[0], y=b[1], z=b[2]), Vector3(x=b[3], y=b[4], z=b[5])

    # ----- parameters -----------------------------------------------------------
    @property
    def params(self) -> AdmittanceParams:
        g = self.gains
        return AdmittanceParams(M=g.M, D=g.D, Jz=g.Jz, Dz=g.Dz, eta=g.eta)

    def resolve_params(self, req: ParamsRequest) -> Gains:
        """The full parameter set a request asks for, or RequestRejected
        naming every violation; nothing is applied here."""
        cfg = self.cfg
        jz, dz, eta = cfg.planned(req.M, req.D)
        values = {
            "M": req.M,
            "D": req.D,
            "Jz": jz if req.Jz is None else req.Jz,
            "Dz": dz if req.Dz is None else req.Dz,
            "eta": eta if req.eta is None else req.eta,
        }
        problems, first = [], None
        for name, value in values.items():
            bound = getattr(cfg.bounds, name)
            if not math.isfinite(value) or not bound.contains(value):
                problems.append(f"{name} = {value:g} is outside [{bound.lo:g}, {bound.hi:g}]")
                first = first or name
        if problems:
            raise RequestRejected("; ".join(problems), first)
        return Gains(**values)

    def set_params(self, req: ParamsRequest) -> AdmittanceParams:
        if self.supervisor.estop:
            raise RequestRejected("the e-stop is engaged; release it before changing parameters")
        # Applied whole; the velocity state is kept, so the switch is bumpless.
        self.gains = self.resolve_params(req)
        return self.params

    # ----- e-stop and state ----------------------------------------------------
    def engage_estop(self, wall: float, who: str, reason: str) -> VelocityCommand:
        self.supervisor.engage_estop(wall, who, reason)
        self._v = ZERO_VELOCITY
        self.allowed = False
        return self._command(wall, None, None)

    def release_estop(self, wall: float, who: str, reason: str) -> None:
        self.supervisor.release_estop(wall, who, reason)

    @property
    def estop_engaged(self) -> bool:
        return self.supervisor.estop

    def drain_events(self) -> list[FaultEvent]:
        """Faults raised or cleared since the last call, in order."""
        return self.supervisor.drain_events()

    def safety_key(self) -> SafetyKey:
        """What the safety state depends on, cheaply (checked at 1 kHz)."""
        sup = self.supervisor
        name = "estop" if sup.estop else "fault" if sup.faults else "ok" if self.allowed else "waiting"
        return SafetyKey(name, tuple(sorted(sup.faults)), sup.estop, sup.need_rest, self.filter.tare.done)

    def safety_state(self, wall: float, seq: int) -> SafetyState:
        return self.supervisor.state(wall, seq, tared=self.filter.tare.done, allowed=self.allowed,
                                     reason=self.waiting_for())

    def waiting_for(self) -> str:
        """What motion waits for, in words an operator can act on ("" when moving is allowed)."""
        sup, tare, cfg = self.supervisor, self.filter.tare, self.cfg
        if sup.estop:
            return f"e-stop engaged by {sup.estop_by}; release with: wander estop --release"
        if sup.faults:
            return "fault: " + "; ".join(f"{code} ({detail})" for code, detail in sorted(sup.faults.items()))
        if tare.pending:
            return "taring: the person must stand still"
        if not tare.done:
            return "waiting for the tare (wander tare, nobody pushing)"
        if self.allowed:
            return ""
        force, torque = self.filter.deadband.magnitude
        return (f"waiting for the force to return inside the dead band: |F| = {force:.0f} N "
                f"(band {cfg.force_deadband_n:g} N), |tau_z| = {torque:.1f} N m (band {cfg.torque_deadband_nm:g} N m)")
