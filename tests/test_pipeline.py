"""The supervisor's rules, driven through the pure pipeline."""

import math

import numpy as np
import pytest

from wander.config.admittance import AdmittanceConfig
from wander.admittance.pipeline import AdmittancePipeline
from wander.bus.errors import InputRejected, RequestRejected
from wander.bus.messages import ParamsRequest, Vector3, Wrench

T0 = 1_700_000_000.0
DT = 1e-3


class Driver:
    """Feeds the pipeline wrenches on a 1 kHz simulated clock."""

    def __init__(self, **cfg):
        cfg.setdefault("tare_on_start", False)
        self.cfg = AdmittanceConfig(**cfg)
        self.pipe = AdmittancePipeline(self.cfg)
        self.t = T0
        self.seq = 0

    def wrench(self, fx=0.0, fy=0.0, tz=0.0, **kw):
        self.t += DT
        self.seq += 1
        return Wrench(stamp=self.t, seq=self.seq, force=Vector3(x=fx, y=fy), torque=Vector3(z=tz), **kw)

    def push(self, n, fx=0.0, fy=0.0, tz=0.0, **kw):
        cmd = None
        for _ in range(n):
            cmd = self.pipe.on_wrench(self.wrench(fx, fy, tz, **kw), rx=self.t, wall=self.t)
        return cmd

    def speed(self):
        return float(np.hypot(self.pipe.v[0], self.pipe.v[1]))


def test_moves_only_after_seeing_the_person_at_rest():
    d = Driver()
    d.push(100, fx=20)  # pushing from the first sample: never at rest yet
    assert d.speed() == 0.0
    d.push(1, fx=0)
    d.push(500, fx=20)
    assert d.speed() > 0.1


def test_tare_on_start_removes_the_bias():
    d = Driver(tare_on_start=True, tare_samples=50)
    d.push(50, fx=3.0, fy=-2.0)  # bias only, the person at rest
    assert d.pipe.filter.tare.done and np.allclose(d.pipe.filter.tare.bias[:2], [3.0, -2.0])
    d.push(300, fx=3.0, fy=-2.0)
    assert d.speed() == 0.0
    d.push(300, fx=23.0, fy=-2.0)
    assert d.pipe.v[0] > 0.05 and abs(d.pipe.v[1]) < 1e-9


def test_tare_refused_while_the_person_moves():
    d = Driver(tare_on_start=True, tare_samples=100)
    for i in range(100):
        d.pipe.on_wrench(d.wrench(fx=20 * math.sin(i / 5)), rx=d.t, wall=d.t)
    ok, reason = d.pipe.tare_outcome.ok, d.pipe.tare_outcome.reason
    assert not ok and "not at rest" in reason
    assert not d.pipe.filter.tare.done


def test_silence_ramps_to_zero_at_the_deceleration_limit_and_raises_a_fault():
    d = Driver()
    d.push(1)
    d.push(3000, fx=60)
    v0 = d.speed()
    assert v0 > 0.5
    rx = d.t
    # 50 ms of silence: nothing yet
    assert d.pipe.on_tick(rx + 0.049, rx + 0.049) is None
    speeds, t = [], rx + 0.05
    while t < rx + 2.0:
        t += 0.002
        cmd = d.pipe.on_tick(t, t)
        if cmd is not None:
            speeds.append(math.hypot(cmd.vx, cmd.vy))
            assert cmd.stopping and cmd.wrench_seq is None
    assert speeds[-1] == 0.0
    assert np.all(np.diff(speeds) <= 1e-12)
    # the ramp: zero reached within v0 / a_max (+ one tick)
    first_zero = 0.05 + 0.002 * (speeds.index(0.0) + 1)
    assert first_zero <= 0.05 + v0 / d.cfg.limits.a_xy_max + 0.004
    assert "wrench_timeout" in d.pipe.supervisor.faults
    events = d.pipe.supervisor.drain_events()
    assert any(e.code == "wrench_timeout" and e.active for e in events)


def test_after_a_fault_motion_resumes_only_when_the_force_is_back_inside_the_deadband():
    d = Driver()
    d.push(1)
    d.push(1000, fx=40)
    d.pipe.on_tick(d.t + 0.1, d.t + 0.1)  # timeout fault
    d.t += 0.1 + d.cfg.transient_timeout_ms * 1e-3 + 0.05  # longer than a transient dropout
    d.push(2000, fx=40)  # fresh data, but the person still pushes
    assert d.speed() == 0.0 and "wrench_timeout" not in d.pipe.supervisor.faults
    assert d.pipe.safety_state(d.t, 1).waiting_for_rest
    d.push(1, fx=0)
    d.push(500, fx=40)
    assert d.speed() > 0.1


def test_a_transient_dropout_resumes_from_the_measured_velocity_without_waiting_for_rest():
    d = Driver()
    d.push(1)
    d.push(1000, fx=40)
    v_before = d.speed()
    assert v_before > 0.1
    # the base's odometry says what it really does now (slower than commanded)
    d.pipe.observe_odometry(d.t, 0.5 * v_before, 0.0, 0.0)
    d.pipe.on_tick(d.t + 0.06, d.t + 0.06)  # a 60 ms dropout: timeout fault
    assert "wrench_timeout" in d.pipe.supervisor.faults
    d.t += 0.08
    cmds = [d.pipe.on_wrench(d.wrench(fx=40), rx=d.t, wall=d.t) for _ in range(3)]
    assert "wrench_timeout" not in d.pipe.supervisor.faults
    assert not d.pipe.safety_state(d.t, 1).waiting_for_rest  # the person pushes on; so does the robot
    # resumed from the measured velocity (within one step of the acceleration limit, a step's dt being
    # at most dt_max_s), not from the old command
    assert abs(cmds[0].vx - 0.5 * v_before) <= d.cfg.limits.a_xy_max * d.cfg.dt_max_s + 1e-9
    assert v_before - cmds[0].vx > 0.2
    assert all(not c.stopping for c in cmds)


def test_estop_zeroes_at_once_and_latches_until_released():
    d = Driver()
    d.push(1)
    d.push(2000, fx=50)
    cmd = d.pipe.engage_estop(d.t, "test", "because")
    assert (cmd.vx, cmd.vy, cmd.wz) == (0.0, 0.0, 0.0)
    nxt = d.push(1, fx=50)
    assert (nxt.vx, nxt.vy, nxt.wz) == (0.0, 0.0, 0.0)
    d.push(500, fx=0)
    d.push(500, fx=50)
    assert d.speed() == 0.0 and d.pipe.safety_state(d.t, 1).state == "estop"
    d.pipe.release_estop(d.t, "test", "clear")
    d.push(500, fx=50)  # still pushing after the release: waits for rest
    assert d.speed() == 0.0
    d.push(1, fx=0)
    d.push(500, fx=50)
    assert d.speed() > 0.1


def test_a_saturated_sample_stops_motion():
    d = Driver()
    d.push(1)
    d.push(1000, fx=50)
    v_before = d.speed()
    cmd = d.push(1, fx=50, saturated=True)
    assert cmd.stopping
    assert "saturated" in d.pipe.supervisor.faults
    d.push(99, fx=50, saturated=True)
    # decelerating at the limit, in spite of the push
    assert d.speed() == pytest.approx(v_before - 0.1 * d.cfg.limits.a_xy_max, abs=1e-5)  # stamps: float64 at 1.7e9 s


def test_sensor_status_fault_stops_motion():
    d = Driver()
    d.push(1)
    d.push(1000, fx=50)
    d.push(1, fx=50, status=0x40000000)
    assert "sensor_status" in d.pipe.supervisor.faults and not d.pipe.allowed


@pytest.mark.parametrize(
    "mutate,kind",
    [
        (lambda w: w.model_copy(update={"force": Vector3(x=5000.0)}), "invalid"),
        (lambda w: w.model_copy(update={"torque": Vector3(z=-1000.0)}), "invalid"),
        (lambda w: w.model_copy(update={"stamp": w.stamp + 100.0}), "invalid"),
        (lambda w: w.model_copy(update={"stamp": w.stamp - 1.0}), "stale"),
        (lambda w: w.model_copy(update={"stamp": w.stamp - DT}), "stale"),
    ],
)
def test_bad_wrenches_are_rejected_without_changing_the_command(mutate, kind):
    d = Driver()
    d.push(1)
    d.push(500, fx=30)
    before = d.pipe.v.copy()
    bad = mutate(d.wrench(fx=30))
    d.t -= DT  # the bad one did not advance the accepted clock
    with pytest.raises(InputRejected) as exc:
        d.pipe.on_wrench(bad, rx=d.t, wall=d.t)
    assert exc.value.kind == kind
    assert np.array_equal(d.pipe.v, before)


def test_parameter_change_is_whole_or_nothing_and_bumpless():
    d = Driver()
    d.push(1)
    d.push(1500, fx=30)
    v = d.pipe.v.copy()
    with pytest.raises(RequestRejected) as exc:
        d.pipe.set_params(ParamsRequest(M=50.0, D=500.0))
    assert "D = 500" in exc.value.reason and exc.value.field == "D"
    assert d.pipe.params.M == 33.0  # nothing applied
    with pytest.raises(RequestRejected):
        d.pipe.set_params(ParamsRequest(M=50.0, D=100.0, eta=1.5))
    applied = d.pipe.set_params(ParamsRequest(M=80.0, D=150.0))
    assert (applied.M, applied.D, applied.Jz, applied.Dz, applied.eta) == pytest.approx((80, 150, 26.4, 49.5, 0.7))
    assert np.array_equal(d.pipe.v, v)  # the switch keeps the velocity
    nxt = d.push(1, fx=30)
    assert abs(nxt.vx - v[0]) < d.cfg.limits.a_xy_max * DT + 1e-9


def test_parameters_refused_while_estop_is_engaged():
    d = Driver()
    d.pipe.engage_estop(d.t, "t", "r")
    with pytest.raises(RequestRejected, match="e-stop"):
        d.pipe.set_params(ParamsRequest(M=50.0, D=100.0))


def test_a_sample_handed_over_as_fields_moves_the_robot_as_the_wrench_does():
    # the in-process loop's path (take_sample) against the node's (on_wrench)
    a, b = Driver(), Driver()
    fastest = 0.0
    for i in range(400):
        fx, tz = (25.0 * math.sin(i / 40), 2.0 * math.sin(i / 30)) if i >= 20 else (0.0, 0.0)  # at rest first
        w = a.wrench(fx=fx, tz=tz)
        cmd = a.pipe.on_wrench(w, rx=a.t, wall=a.t)
        b.t += DT
        got = b.pipe.take_sample(b.t, (fx, 0.0, 0.0, 0.0, 0.0, tz), False, 0, rx=b.t, wall=b.t)
        assert got == (cmd.vx, cmd.vy, cmd.wz, cmd.stopping)
        fastest = max(fastest, a.speed())
    assert fastest > 0.03  # it did move (25 N against the default damping)
    b.t += DT
    with pytest.raises(InputRejected):  # not a number: beyond the sensor's range, as a parsed one would be refused
        b.pipe.take_sample(b.t, (float("nan"), 0.0, 0.0, 0.0, 0.0, 0.0), False, 0, rx=b.t, wall=b.t)
    assert "saturated" not in b.pipe.supervisor.faults
    b.pipe.take_sample(b.t, (10.0, 0.0, 0.0, 0.0, 0.0, 0.0), True, 0, rx=b.t, wall=b.t)
    assert "saturated" in b.pipe.supervisor.faults


def test_a_sample_stamped_with_no_clocks_time_is_refused():
    # take_sample's stamp is a number, not a parsed message: NaN and zero are
    # refused as a message's would be, and the stream's last stamp is kept
    d = Driver()
    d.push(5)
    last = d.pipe.last_stamp
    for stamp in (float("nan"), 0.0, float("inf")):
        with pytest.raises(InputRejected):
            d.pipe.take_sample(stamp, (0.0,) * 6, False, 0, rx=d.t, wall=d.t)
    assert d.pipe.last_stamp == last
