"""The closed loop over real Zenoh between real OS processes."""

from __future__ import annotations

import math
import signal
import time

import pytest

from wander.bus.errors import RequestRejected
from wander.bus.messages import (
    BaseState,
    AdmittanceParams,
    EStop,
    EStopRelease,
    FaultEvent,
    Odometry,
    ParamsRequest,
    SafetyState,
    TareReply,
    TareRequest,
    VelocityCommand,
)
from wander.bus.session import request

pytestmark = pytest.mark.integration

A_MAX = 1.0  # default |a_xy| limit, m/s^2
V_MAX = 1.0


def speed(c) -> float:
    return math.hypot(c.vx, c.vy)


def test_person_pushes_forward_robot_follows_within_limits_and_comes_to_rest(make_stack, make_bus):
    stack = make_stack(sensor_bridge={"person": {"path": "push_forward"}})
    bus = make_bus(stack)
    cmds = bus.record(bus.keys.cmd_vel, VelocityCommand)
    odom = bus.record(bus.keys.odom, Odometry)
    bus.wait_for(lambda: odom and odom[-1].msg.x > 0.5, 20.0, "the robot to move forward")
    bus.wait_for(lambda: odom[-1].msg.x > 0.9 and all(abs(h.msg.vx) < 1e-3 for h in odom[-100:]),
                 15.0, "the robot to come to rest after the push")
    final = odom[-1].msg
    assert final.x == pytest.approx(1.0, abs=0.05)
    assert abs(final.y) < 0.02 and abs(final.yaw) < 0.02
    c = [h.msg for h in cmds]
    assert max(speed(m) for m in c) <= V_MAX + 1e-9
    assert max(speed(m) for m in c) > 0.2
    # acceleration between consecutive commands, with dt from their wrench stamps
    pairs = [(a, b) for a, b in zip(c, c[1:]) if a.wrench_stamp and b.wrench_stamp and b.wrench_seq == a.wrench_seq + 1]
    assert len(pairs) > 1000
    for a, b in pairs:
        dt = min(b.wrench_stamp - a.wrench_stamp, 0.02)
        assert math.hypot(b.vx - a.vx, b.vy - a.vy) <= A_MAX * dt + 1e-9


def _moving_stack(make_stack, path_file, **extra):
    path = path_file([{"pause": 2.0}, {"move": [30.0, 0, 0], "duration": 40.0}])
    return make_stack(sensor_bridge={"person": {"path": path}}, **extra)


def test_kill_9_of_the_sensor_bridge_stops_the_command_and_the_base(make_stack, make_bus, path_file):
    stack = _moving_stack(make_stack, path_file)
    bus = make_bus(stack)
    cmds = bus.record(bus.keys.cmd_vel, VelocityCommand)
    odom = bus.record(bus.keys.odom, Odometry)
    bus.wait_for(lambda: cmds and speed(cmds[-1].msg) > 0.3, 30.0, "the robot to walk at > 0.3 m/s")
    v_kill = speed(cmds[-1].msg)
    stack.procs["sensor_bridge"].send_signal(signal.SIGKILL)
    t_kill = time.monotonic()
    budget = 0.050 + v_kill / A_MAX
    zero = bus.wait_for(
        lambda: next((h for h in cmds if h.rx > t_kill and speed(h.msg) == 0.0 and h.msg.wz == 0.0), None),
        budget + 2.0, "a zero command after the kill")
    t_zero = zero.rx - t_kill
    print(f"\nsensor bridge killed at {v_kill:.3f} m/s: command zero after {1e3 * t_zero:.1f} ms "
          f"(budget 50 ms + ramp {1e3 * v_kill / A_MAX:.0f} ms)")
    assert t_zero <= budget + 0.030  # delivery jitter on a loaded 2-core machine
    # the ramp was at the deceleration limit: from the last command computed
    # from a wrench (one still in flight at the kill may arrive after it), the
    # watchdog's commands never rise
    last_from_wrench = next(h for h in reversed(cmds) if h.msg.wrench_seq is not None)
    after = [speed(last_from_wrench.msg)] + [speed(h.msg) for h in cmds
                                             if h.rx > last_from_wrench.rx and h.msg.wrench_seq is None]
    assert len(after) > 1 and all(b <= a + 1e-12 for a, b in zip(after, after[1:]))
    bus.wait_for(lambda: all(math.hypot(h.msg.vx, h.msg.vy) < 1e-3 for h in odom[-20:]) and odom[-1].rx > zero.rx,
                 2.0, "the base to stop")
    st = request(bus.session, bus.keys.safety_get, None, SafetyState)
    assert st.state == "fault" and "wrench_timeout" in st.faults


def test_estop_zeroes_the_next_command_latches_and_releases_explicitly(make_stack, make_bus, path_file):
    stack = _moving_stack(make_stack, path_file)
    bus = make_bus(stack)
    cmds = bus.record(bus.keys.cmd_vel, VelocityCommand)
    odom = bus.record(bus.keys.odom, Odometry)
    bus.wait_for(lambda: cmds and speed(cmds[-1].msg) > 0.3, 30.0, "the robot to walk at > 0.3 m/s")
    pub = bus.publisher(bus.keys.estop)
    t_stop = time.monotonic()
    pub.put(EStop(stamp=time.time(), source="test", reason="integration").to_bytes())
    first_zero = bus.wait_for(
        lambda: next((i for i, h in enumerate(cmds) if h.rx > t_stop and speed(h.msg) == 0.0), None),
        1.0, "a zero command after the e-stop")
    # The next cycle: the zero command arrives within a couple of 1 kHz cycles
    # of the e-stop, and nothing after it moves.
    assert cmds[first_zero].rx - t_stop < 0.05
    time.sleep(1.0)
    with bus.lock:
        later = [h.msg for h in cmds[first_zero:]]
    assert len(later) > 500 and all(speed(m) == 0.0 and m.wz == 0.0 for m in later)
    bus.wait_for(lambda: abs(odom[-1].msg.vx) < 1e-3, 2.0, "the base to stop")
    st = request(bus.session, bus.keys.safety_get, None, SafetyState)
    assert st.state == "estop" and st.estop_latched
    with pytest.raises(RequestRejected, match="e-stop"):
        request(bus.session, bus.keys.params_set, ParamsRequest(M=50, D=100), AdmittanceParams)
    st = request(bus.session, bus.keys.estop_release, EStopRelease(source="test", reason="done"), SafetyState)
    assert not st.estop_latched and st.waiting_for_rest
    # The base bridge's latch follows the controller's announcement of the release.
    bus.wait_for(lambda: not request(bus.session, bus.keys.base_state_get, None, BaseState).estop_latched, 1.0,
                 "the base bridge's latch to follow the release")
    # A second release changes nothing and is not an error (it resolves a split latch).
    again = request(bus.session, bus.keys.estop_release, EStopRelease(), SafetyState)
    assert not again.estop_latched


def test_parameters_and_tare_over_zenoh(make_stack, make_bus, path_file):
    stand = path_file([{"pause": 600.0}])
    stack = make_stack(sensor_bridge={"person": {"path": stand}})
    bus = make_bus(stack)
    params = bus.record(bus.keys.params, AdmittanceParams)
    got = request(bus.session, bus.keys.params_get, None, AdmittanceParams, timeout_s=5.0)
    assert (got.M, got.D) == (33.0, 72.6)
    with pytest.raises(RequestRejected) as exc:
        request(bus.session, bus.keys.params_set, ParamsRequest(M=150, D=30), AdmittanceParams)
    assert "M = 150 is outside [10, 100]" in exc.value.reason and "D = 30 is outside [40, 200]" in exc.value.reason
    assert request(bus.session, bus.keys.params_get, None, AdmittanceParams).M == 33.0
    with pytest.raises(RequestRejected, match="invalid request"):
        bus.session.get  # noqa: B018 - the raw path below sends a malformed payload
        for r in bus.session.get(bus.keys.params_set, payload=b'{"M": "heavy"}', timeout=2.0):
            if r.err is not None:
                raise RequestRejected(r.err.payload.to_bytes().decode())
    applied = request(bus.session, bus.keys.params_set, ParamsRequest(M=60, D=90), AdmittanceParams)
    assert (applied.M, applied.D, applied.Jz) == (60, 90, pytest.approx(19.8))
    bus.wait_for(lambda: params and params[-1].msg.M == 60, 2.0, "the new parameters to be published")
    tare = request(bus.session, bus.keys.tare, TareRequest(samples=200), TareReply, timeout_s=10.0)
    # the simulated sensor's bias (config defaults) is what a tare at rest finds
    assert tare.force.x == pytest.approx(2.5, abs=0.1) and tare.force.y == pytest.approx(-1.5, abs=0.1)
    assert tare.samples == 200


def test_kill_9_of_the_controller_the_base_stops_on_its_own_watchdog(make_stack, make_bus, path_file):
    stack = _moving_stack(make_stack, path_file)
    bus = make_bus(stack)
    odom = bus.record(bus.keys.odom, Odometry)
    faults = bus.record(bus.keys.fault, FaultEvent)
    bus.wait_for(lambda: odom and odom[-1].msg.vx > 0.3, 30.0, "the base to move at > 0.3 m/s")
    v_kill = odom[-1].msg.vx
    stack.procs["admittance"].send_signal(signal.SIGKILL)
    t_kill = time.monotonic()
    stopped = bus.wait_for(lambda: next((h for h in odom if h.rx > t_kill and abs(h.msg.vx) < 1e-3), None),
                           5.0, "the base to stop")
    ramp_start = bus.wait_for(
        lambda: next((h for h in faults if h.msg.code == "cmd_timeout" and h.msg.active), None), 1.0,
        "the base bridge's cmd_timeout fault")
    print(f"\ncontroller killed at {v_kill:.2f} m/s: base ramp began after {1e3 * (ramp_start.rx - t_kill):.0f} ms, "
          f"stopped after {1e3 * (stopped.rx - t_kill):.0f} ms")
    cfg = stack.cfg.base_bridge
    assert ramp_start.rx - t_kill <= 0.100  # the base is being stopped within 100 ms
    # timeout, the linear ramp, then the base's own lag settling below 1 mm/s
    lag_tail = cfg.model.lag_s * math.log(max(v_kill, 1e-3) / 1e-3)
    assert stopped.rx - t_kill <= cfg.cmd_timeout_ms * 1e-3 + v_kill / cfg.accel_xy_max + lag_tail
