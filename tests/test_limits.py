"""Limits are never exceeded, and the command stays continuous."""

import numpy as np
from hypothesis import given, settings, strategies as st

from wander.config.admittance import AdmittanceConfig, MotionLimits
from wander.motion import decelerate, limit_command
from wander.admittance.pipeline import AdmittancePipeline
from wander.bus.messages import Vector3, Wrench

LIM = MotionLimits()
finite = st.floats(min_value=-1e4, max_value=1e4, allow_nan=False)


@settings(max_examples=300, deadline=None)
@given(
    v_prev=st.tuples(st.floats(-0.7, 0.7), st.floats(-0.7, 0.7), st.floats(-1, 1)),
    v_des=st.tuples(finite, finite, finite),
    dt=st.floats(1e-4, 0.02),
)
def test_limit_command_respects_every_limit(v_prev, v_des, dt):
    v_prev, v_des = np.array(v_prev), np.array(v_des)
    out = limit_command(LIM, v_prev, v_des, dt)
    assert np.hypot(out[0], out[1]) <= LIM.v_xy_max + 1e-9
    assert abs(out[2]) <= LIM.w_max + 1e-9
    assert np.hypot(*(out[:2] - v_prev[:2])) <= LIM.a_xy_max * dt + 1e-9
    assert abs(out[2] - v_prev[2]) <= LIM.alpha_max * dt + 1e-9


def test_decelerate_reaches_zero_at_the_limit():
    v = np.array([0.6, 0.8, 1.0])
    dt = 1e-3
    steps = 0
    while v.any():
        nv = decelerate(LIM, v, dt)
        assert np.hypot(*(nv[:2] - v[:2])) <= LIM.a_xy_max * dt + 1e-12
        v = nv
        steps += 1
    assert steps == 1000  # 1 m/s at 1 m/s^2 with 1 ms steps (yaw: 1 rad/s at 2 rad/s^2 is sooner)


@settings(max_examples=60, deadline=None)
@given(
    forces=st.lists(st.tuples(st.floats(-1500, 1500), st.floats(-1500, 1500), st.floats(-140, 140)),
                    min_size=5, max_size=60),
    dt=st.floats(1e-4, 0.02),
)
def test_pipeline_commands_stay_within_limits_for_any_input(forces, dt):
    cfg = AdmittanceConfig(tare_on_start=False, initial={"M": 10, "D": 40})
    pipe = AdmittancePipeline(cfg)
    t = 1000.0
    prev = np.zeros(3)
    # start at rest so motion is allowed
    pipe.on_wrench(Wrench(stamp=t, seq=0, force=Vector3(), torque=Vector3()), rx=t, wall=t)
    for i, (fx, fy, tz) in enumerate(forces):
        for _ in range(5):
            t += dt
            cmd = pipe.on_wrench(
                Wrench(stamp=t, seq=i + 1, force=Vector3(x=fx, y=fy), torque=Vector3(z=tz)), rx=t, wall=t
            )
            v = np.array([cmd.vx, cmd.vy, cmd.wz])
            step_dt = min(dt, cfg.dt_max_s)
            assert np.hypot(v[0], v[1]) <= cfg.limits.v_xy_max + 1e-9
            assert abs(v[2]) <= cfg.limits.w_max + 1e-9
            assert np.hypot(*(v[:2] - prev[:2])) <= cfg.limits.a_xy_max * step_dt + 1e-9
            assert abs(v[2] - prev[2]) <= cfg.limits.alpha_max * step_dt + 1e-9
            prev = v
