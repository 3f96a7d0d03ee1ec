"""The simulated base's failures (issue 29, point 4) and the closed loop that
runs the base bridge's safety line in-process (point 3): each fault does
what it says, the brakes act whatever the fault, and in the closed loop the
standstill monitor catches each fault as the services do."""

from __future__ import annotations

import numpy as np
import pytest

from wander.base_bridge.base_faults import BACKWARDS_S, JUMP_M, MOTION_FAULTS, ODOMETRY_FAULTS, FaultyBase
from wander.bus.messages import Odometry
from wander.config import WanderConfig
from wander.config.base_bridge import BaseModelConfig
from wander.evaluation.closed_loop import ClosedLoop

DT = 0.005


def cruise(fault: str, seconds: float = 2.0, after: float = 1.0, v: float = 0.5) -> FaultyBase:
    b = FaultyBase(BaseModelConfig(fault=fault, fault_after_s=after))
    for _ in range(round(seconds / DT)):
        b.step((v, 0.0, 0.0), DT)
    return b


def run(b: FaultyBase, target, seconds: float) -> None:
    for _ in range(round(seconds / DT)):
        b.step(target, DT)


def test_no_fault_before_its_time_of_commanded_motion():
    b = FaultyBase(BaseModelConfig(fault="keeps_last", fault_after_s=1.0))
    run(b, (0.0, 0.0, 0.0), 5.0)  # standing: no commanded motion, no fault
    assert not b.active
    run(b, (0.3, 0.0, 0.0), 0.99)
    assert not b.active
    run(b, (0.3, 0.0, 0.0), 0.02)
    assert b.active and b.active_since == pytest.approx(5.0 + 1.0, abs=DT)


def test_a_healthy_base_stops_and_each_motion_fault_does_not():
    healthy = cruise("none")
    run(healthy, (0.0, 0.0, 0.0), 1.0)
    assert abs(healthy.base.vel[0]) < 1e-3
    for fault in ("ignores_zero", "keeps_last"):
        b = cruise(fault)
        run(b, (0.0, 0.0, 0.0), 1.0)
        assert b.base.vel[0] == pytest.approx(0.5, abs=0.01), fault  # still at its last command
    b = cruise("keeps_last")
    run(b, (0.2, 0.0, 0.0), 1.0)
    assert b.base.vel[0] == pytest.approx(0.5, abs=0.01)  # deaf to any command, not only zero
    b = cruise("coasts")
    v0 = float(b.base.vel[0])
    run(b, (0.0, 0.0, 0.0), 1.0)
    assert v0 - float(b.base.vel[0]) == pytest.approx(b.cfg.coast_decel * 1.0, abs=0.01)  # friction alone


@pytest.mark.parametrize("fault", MOTION_FAULTS)
def test_the_brakes_stop_the_base_whatever_the_fault(fault):
    b = cruise(fault)
    b.base.braked = True
    stops_in = float(b.base.vel[0]) / b.cfg.brake_xy  # 0.5 m/s at 2.5 m/s^2: 0.2 s (a coasting base: less)
    run(b, (0.5, 0.0, 0.0), stops_in - 0.01)
    assert b.base.vel[0] > 0.0
    run(b, (0.5, 0.0, 0.0), 0.02)
    assert b.base.vel[0] == pytest.approx(0.0, abs=1e-9)
    assert max(abs(a) for a in b.base.acc) <= b.cfg.brake_xy + 1e-9


def _odom(b: FaultyBase, stamp: float) -> Odometry:
    return b.base.odometry(stamp, 1)


def test_odometry_faults_as_their_names_say():
    assert cruise("odometry_freezes").report(_odom(cruise("none"), 1.0)) is None
    b = cruise("odometry_jumps")
    o = _odom(b, 1.0)
    assert b.report(o).x == pytest.approx(o.x + JUMP_M)
    b = cruise("odometry_backwards")
    assert b.report(_odom(b, 10.0)).stamp == pytest.approx(10.0 - BACKWARDS_S)
    b = cruise("odometry_10hz")
    sent = [s for s in np.arange(10.0, 11.0, DT) if b.report(_odom(b, float(s))) is not None]
    assert len(sent) == 10 and all(b - a >= 0.1 - 1e-9 for a, b in zip(sent, sent[1:]))


def _closed_loop(fault: str) -> ClosedLoop:
    cfg = WanderConfig()
    cfg.sensor_bridge.person.path = "push_forward"
    cfg.base_bridge.model.fault = fault
    cfg.base_bridge.model.fault_after_s = 1.0
    return ClosedLoop(cfg)


@pytest.mark.parametrize("fault", MOTION_FAULTS + ODOMETRY_FAULTS)
def test_the_closed_loop_runs_the_base_bridges_safety_line(fault):
    loop = _closed_loop(fault)
    stop_at = None
    while loop.t < 12.0 and not loop.faults:
        loop.step()
        if loop.faulty.active and stop_at is None and fault in MOTION_FAULTS:
            stop_at = loop.t + 0.1
        if stop_at is not None and loop.t >= stop_at and not loop.watchdog.estop:
            loop.pipeline.engage_estop(loop.epoch + loop.t, "test", "stop request")
            loop.watchdog.engage()
    assert loop.faults, f"{fault}: not detected"
    since = stop_at if fault in MOTION_FAULTS else loop.faulty.active_since
    assert loop.faults[0].at - since <= 0.5
    assert loop.base.braked and loop.pipeline.estop_engaged
    for _ in range(2000):  # 2 s more: it stands
        loop.step()
    assert abs(loop.base.vel[0]) < 1e-6


def test_no_false_alarm_in_the_closed_loop_without_a_fault():
    loop = _closed_loop("none")
    loop.run(15.0, trace_every=100)
    assert loop.faults == [] and not loop.base.braked
    assert loop.base.pose[0] == pytest.approx(1.0, abs=0.1)  # push_forward's metre
