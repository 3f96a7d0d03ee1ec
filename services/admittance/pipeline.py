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

import numpy as np

from wander.config.admittance import AdmittanceConfig
from wander.admittance.law import Gains, zoh_step
from wander.motion import decelerate, limit_command
from wander.admittance.supervisor import Supervisor
from wander.admittance.wrench_filter import WrenchFilter
from wander.bus.errors import InputRejected, RejectKind, RequestRejected
from wander.bus.messages import AdmittanceParams, FaultEvent, ParamsRequest, SafetyState, Vector3, VelocityCommand, Wrench

# While stopped for silence, a zero command is still repeated this often, so
# the base keeps hearing a live controller that wants it stopped.
IDLE_REPEAT_S = 0.02


@dataclass(frozen=True)
class TareOutcome:
    """How a tare ended: ``ok`` with the new bias, or refused with the reason
    (the previous bias kept)."""

    ok: bool
    reason: str
    bias: tuple[float, ...]
    samples: int


class AdmittancePipeline:
    def __init__(self, cfg: AdmittanceConfig, source: str = "admittance"):
        self.cfg = cfg
        jz, dz, eta = cfg.planned(cfg.initial.M, cfg.initial.D)
        self.gains = Gains(M=cfg.initial.M, D=cfg.initial.D, Jz=jz, Dz=dz, eta=eta)
        self.filter = WrenchFilter(cfg)
        self._range = cfg.sensor_range.force_n + cfg.sensor_range.torque_nm
        self.supervisor = Supervisor(source)
        self.v = np.zeros(3)
        self.last_stamp: float | None = None
        self.last_rx: float | None = None
        self.last_tick_rx: float | None = None
        self.last_idle_pub_rx = -math.inf
        self.seq = 0
        self.allowed = False
        self.tare_outcome: TareOutcome | None = None
        if cfg.tare_on_start:
            self.filter.tare.start(cfg.tare_samples)
        else:
            self.filter.tare.done = True

    # ----- inputs -------------------------------------------------------------
    def validate(self, w: Wrench, wall: float) -> tuple[float, ...]:
        """The six values, or InputRejected (range, future stamp, stale stamp)."""
        f, t = w.force, w.torque
        values = (f.x, f.y, f.z, t.x, t.y, t.z)
        for x, r in zip(values, self._range):
            if abs(x) > r:
                axes = ",".join(n for n, v, r in zip(("Fx", "Fy", "Fz", "Tx", "Ty", "Tz"), values, self._range)
                                if abs(v) > r)
                raise InputRejected(RejectKind.INVALID, f"wrench beyond the sensor range on {axes}")
        if w.stamp > wall + self.cfg.max_clock_skew_s:
            raise InputRejected(RejectKind.INVALID, f"wrench stamp {w.stamp - wall:.3f} s in the future")
        if self.last_stamp is not None and w.stamp <= self.last_stamp:
            raise InputRejected(RejectKind.STALE, "wrench stamp not after the last one")
        return values

    def on_wrench(self, w: Wrench, rx: float, wall: float) -> VelocityCommand:
        raw = self.validate(w, wall)
        dt = 0.0 if self.last_stamp is None else min(w.stamp - self.last_stamp, self.cfg.dt_max_s)
        self.last_stamp, self.last_rx, self.last_tick_rx = w.stamp, rx, rx
        sup = self.supervisor
        sup.clear_fault("wrench_timeout", wall)
        if w.saturated:
            sup.raise_fault("saturated", "the FT sensor reached its range", wall)
        else:
            sup.clear_fault("saturated", wall)
        if w.status != 0:
            sup.raise_fault("sensor_status", f"device status 0x{w.status:08x}", wall)
        else:
            sup.clear_fault("sensor_status", wall)
        self._feed_tare(raw)
        t_ext = self.filter(raw, dt)
        self._advance(t_ext, dt)
        return self._command(wall, w.seq, w.stamp)

    def on_tick(self, rx: float, wall: float) -> VelocityCommand | None:
        """The silence watchdog; call it often (``watchdog_hz``)."""
        if self.last_rx is None:
            return None
        if rx - self.last_rx <= self.cfg.wrench_timeout_ms * 1e-3:
            return None
        dt = min(max(rx - (self.last_tick_rx or rx), 0.0), self.cfg.dt_max_s)
        self.last_tick_rx = rx
        self.supervisor.raise_fault(
            "wrench_timeout", f"no valid wrench for more than {self.cfg.wrench_timeout_ms:g} ms", wall
        )
        self._advance((0.0, 0.0, 0.0), dt)
        if not self.v.any() and rx - self.last_idle_pub_rx < IDLE_REPEAT_S:
            return None
        self.last_idle_pub_rx = rx
        return self._command(wall, None, None)

    # ----- the law under supervision -----------------------------------------
    def _advance(self, t_ext: tuple[float, float, float], dt: float) -> None:
        tare = self.filter.tare
        self.allowed = self.supervisor.motion_allowed(
            ready=tare.done and not tare.pending, at_rest=self.filter.deadband.at_rest
        )
        if self.supervisor.estop:
            self.v = np.zeros(3)
        elif self.allowed:
            # The limited command is the law's state (no wind-up), so a
            # limit releasing never makes the command jump.
            self.v = limit_command(self.cfg.limits, self.v, zoh_step(self.gains, self.v, t_ext, dt), dt)
        else:
            self.v = decelerate(self.cfg.limits, self.v, dt)

    def _command(self, wall: float, wrench_seq: int | None, wrench_stamp: float | None) -> VelocityCommand:
        self.seq += 1
        return VelocityCommand(
            stamp=wall,
            seq=self.seq,
            wrench_seq=wrench_seq,
            wrench_stamp=wrench_stamp,
            vx=float(self.v[0]),
            vy=float(self.v[1]),
            wz=float(self.v[2]),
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
        std = block.std(axis=0)
        if float(std[:3].max()) > self.cfg.tare_max_std_n:
            self.tare_outcome = TareOutcome(
                False,
                f"not at rest: force std-dev {std[:3].max():.2f} N > {self.cfg.tare_max_std_n:g} N; tare kept",
                tuple(tare.bias.tolist()),
                len(block),
            )
            return
        tare.bias = block.mean(axis=0)
        tare.done = True
        self.supervisor.need_rest = True
        self.tare_outcome = TareOutcome(True, "", tuple(tare.bias.tolist()), len(block))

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
        self.v = np.zeros(3)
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

    def safety_key(self) -> tuple:
        """What the safety state depends on, cheaply (checked at 1 kHz)."""
        sup = self.supervisor
        name = "estop" if sup.estop else "fault" if sup.faults else "ok" if self.allowed else "waiting"
        return (name, tuple(sorted(sup.faults)), sup.estop, sup.need_rest, self.filter.tare.done)

    def safety_state(self, wall: float, seq: int) -> SafetyState:
        return self.supervisor.state(wall, seq, tared=self.filter.tare.done, allowed=self.allowed)
