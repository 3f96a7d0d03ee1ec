"""The admittance service: the pipeline behind Zenoh.

One lock serialises every call into the pipeline (wrench thread, watchdog,
e-stop, parameter and tare queries), and each command is published while the
lock is held, so commands leave in the order they were computed.
"""

from __future__ import annotations

import threading
import time

from wander.admittance.pipeline import AdmittancePipeline
from wander.bus.errors import InputRejected, RejectKind, RequestRejected
from wander.bus.messages import (
    AdmittanceParams,
    AdmittanceValues,
    EStop,
    EStopRelease,
    Odometry,
    ParamsRequest,
    SafetyState,
    TareReply,
    TareRequest,
    Wrench,
)
from wander.bus.runtime import Service, Timing

SAFETY_REPEAT_S = 1.0


class AdmittanceNode(Service):
    name = "admittance"
    control_loop = True

    def setup(self) -> None:
        k = self.keys
        self.pipeline = AdmittancePipeline(self.cfg.admittance, source=self.name)
        self.lock = threading.Lock()
        self.step_timing = Timing()
        self._safety_seq = 0
        self._last_state: tuple | None = None
        self._tare_done = threading.Condition(self.lock)

        self.cmd_pub = self.publisher(k.cmd_vel)
        self.params_pub = self.publisher(k.params)
        self.safety_pub = self.publisher(k.safety)
        self.fault_pub = self.publisher(k.fault)
        self.released_pub = self.publisher(k.estop_released)

        self.subscribe(k.wrench, self.on_wrench)
        self.subscribe(k.estop, self.on_estop)
        self.subscribe(k.odom, self.on_odom)
        self.serve(k.params_set, self.on_params_set)
        self.serve(k.params_get, lambda: self.pipeline.params)
        self.serve(k.safety_get, self._safety_now)
        self.serve(k.estop_release, self.on_estop_release)
        self.serve(k.tare, self.on_tare)
        self.every(1.0 / self.cfg.admittance.watchdog_hz, self.on_tick, "watchdog")
        self.every(SAFETY_REPEAT_S, self._publish_safety, "safety")
        self.params_pub.put(self.pipeline.params)

    # ----- inputs ----------------------------------------------------------------
    def on_wrench(self, w: Wrench) -> None:
        with self.lock:
            t0 = time.perf_counter()
            cmd = self.pipeline.on_wrench(w, time.monotonic(), time.time())
            self.step_timing.record(t0, time.perf_counter())
            self.cmd_pub.put(cmd)
            self._after_change()
            if self.pipeline.tare_outcome is not None:
                self._tare_done.notify_all()

    def on_tick(self) -> None:
        with self.lock:
            cmd = self.pipeline.on_tick(time.monotonic(), time.time())
            if cmd is not None:
                self.cmd_pub.put(cmd)
            self._after_change()

    def on_odom(self, o: Odometry) -> None:
        with self.lock:
            self.pipeline.observe_odometry(o.stamp, o.vx, o.vy, o.wz)

    def on_estop(self, msg: EStop) -> None:
        if not msg.engaged:
            raise InputRejected(RejectKind.INVALID, "a release on the engage key is ignored: use estop/release")
        with self.lock:
            self.cmd_pub.put(self.pipeline.engage_estop(time.time(), msg.source, msg.reason))
            self._after_change()
        self.log.warning("E-STOP engaged by %s: %s", msg.source, msg.reason)

    def on_estop_release(self, req: EStopRelease) -> SafetyState:
        """Release the latch, and announce it to the base bridge, whose latch
        follows only this announcement. Idempotent: a release with nothing
        latched here is announced again, so that a base bridge latched alone
        (a split latch) is released too."""
        with self.lock:
            was_engaged = self.pipeline.estop_engaged
            self.pipeline.release_estop(time.time(), req.source, req.reason)
            self.released_pub.put(EStop(stamp=time.time(), engaged=False, source=req.source, reason=req.reason))
            self._after_change()
            state = self._safety_now()
        if was_engaged:
            self.log.warning("e-stop released by %s: %s", req.source, req.reason)
        else:
            self.log.info("release announced again by %s (the controller was not latched)", req.source)
        return state

    def on_params_set(self, req: ParamsRequest) -> AdmittanceParams:
        with self.lock:
            applied = self.pipeline.set_params(req)
            self.params_pub.put(applied)
        self.log.info("parameters applied: %s", applied.model_dump())
        return applied

    def on_tare(self, req: TareRequest) -> TareReply:
        samples = req.samples or self.cfg.admittance.tare_samples
        rate_guess_hz = 100.0  # a generous floor on the sensor rate, for the wait below
        with self.lock:
            self.pipeline.start_tare(samples)
            done = self._tare_done.wait_for(
                lambda: self.pipeline.tare_outcome is not None, timeout=samples / rate_guess_hz + 1.0
            )
            if not done:
                self.pipeline.cancel_tare()
                raise RequestRejected("tare timed out: no wrench samples arrived")
            outcome = self.pipeline.tare_outcome
            if not outcome.ok:
                raise RequestRejected(f"tare refused: {outcome.reason}")
            force, torque = self.pipeline.tare_bias()
        return TareReply(force=force, torque=torque, samples=outcome.samples)

    # ----- state publication ---------------------------------------------------------
    def _safety_now(self) -> SafetyState:
        self._safety_seq += 1
        return self.pipeline.safety_state(time.time(), self._safety_seq)

    def _after_change(self) -> None:
        """Publish fault events and the safety state when it changed (lock held)."""
        for ev in self.pipeline.drain_events():
            self.fault_pub.put(ev)
            log = self.log.info if not ev.active else self.log.warning
            log("fault %s %s %s", ev.code, "raised" if ev.active else "cleared", ev.detail)
        key = self.pipeline.safety_key()
        if key != self._last_state:
            self._last_state = key
            self.safety_pub.put(self._safety_now())

    def _publish_safety(self) -> None:
        with self.lock:
            self.safety_pub.put(self._safety_now())

    def values(self) -> AdmittanceValues:
        s = self.step_timing.summary()
        p = self.pipeline.params
        with self.lock:
            reason = self.pipeline.waiting_for()
        return AdmittanceValues(step_us_median=s.work_us_median, step_us_max=s.work_us_max, M=p.M, D=p.D,
                                state=self._last_state[0] if self._last_state else "waiting", reason=reason)
