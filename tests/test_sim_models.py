"""The simulated person, paths, sensor and base, and their closed loop in-process."""

import math

import numpy as np
import pytest

from wander.base_bridge.base_model import OmniBase
from wander.config.base_bridge import BaseModelConfig
from wander.evaluation.closed_loop import ClosedLoop
from wander.config import load_config
from wander.config.sensor_bridge import SensorModelConfig
from wander.sensor_bridge.ft_sensor import FTSensorModel
from wander.sensor_bridge.paths import WalkingPath, builtin_paths, load_path_spec, min_jerk


def test_min_jerk_profile():
    assert min_jerk(0) == 0 and min_jerk(1) == 1 and min_jerk(0.5) == 0.5


@pytest.mark.parametrize("name", builtin_paths())
def test_builtin_paths_are_smooth(name):
    path = WalkingPath(load_path_spec(name))
    ts = np.arange(0, path.period, 0.01)
    poses = np.array([path.pose(t) for t in ts])
    # continuous pose: no jumps between 10 ms samples
    assert np.max(np.abs(np.diff(poses, axis=0))) < 0.05
    _, v0, a0 = path.intent(0.0)
    assert np.allclose(v0, 0, atol=1e-6)


def test_figure8_returns_to_its_start_facing_the_same_way():
    spec = {"segments": [{"figure8": {"length": 3.0, "width": 1.2}, "duration": 20.0}]}
    path = WalkingPath(spec, start_pose=(1.0, 2.0, 0.5))
    assert np.allclose(path.pose(20.0), [1.0, 2.0, 0.5], atol=1e-6)
    mid = path.pose(10.0)
    assert np.hypot(mid[0] - 1, mid[1] - 2) < 1e-6  # the crossing point
    quarter = path.pose(5.0)
    assert np.hypot(quarter[0] - 1, quarter[1] - 2) > 1.0


def test_user_path_file(tmp_path):
    f = tmp_path / "mine.json"
    f.write_text('{"name": "mine", "segments": [{"move": [0, 0, 180], "duration": 2}]}')
    path = WalkingPath(load_path_spec(str(f)))
    assert math.isclose(path.pose(2.0)[2], math.pi)
    with pytest.raises(ValueError, match="unknown path"):
        load_path_spec("no_such_path")


def test_sensor_model_saturates_and_adds_bias():
    cfg = SensorModelConfig(noise_n=(0, 0, 0), noise_nm=(0, 0, 0))
    s = FTSensorModel(cfg, body_mass_kg=70, weight_support=0.0)
    reading, sat = s.measure(np.array([10.0, 0.0, 0.0]), robot_yaw=math.pi / 2)
    assert not sat
    assert np.allclose(reading[:2], np.array([0.0, -10.0]) + np.array(cfg.bias_n[:2]))
    reading, sat = s.measure(np.array([5000.0, 0.0, 0.0]), robot_yaw=0.0)
    assert sat and reading[0] == 4000.0


def test_base_lag_and_acceleration_limit():
    base = OmniBase(BaseModelConfig(lag_s=0.05, a_xy_max=2.0))
    dt = 0.001
    for _ in range(1000):
        base.step(np.array([0.05, 0.0, 0.0]), dt)
    assert math.isclose(base.vel[0], 0.05, rel_tol=1e-6)
    base = OmniBase(BaseModelConfig(lag_s=0.05, a_xy_max=2.0))
    base.step(np.array([1.0, 0.0, 0.0]), 0.01)
    assert math.isclose(base.vel[0], 0.02, rel_tol=1e-9)  # acceleration-limited
    base = OmniBase(BaseModelConfig(alpha_max=20.0))  # the lag alone
    for _ in range(2000):
        base.step(np.array([0.0, 0.0, 0.5]), dt)
    assert math.isclose(base.pose[2], 1.0 - 0.5 * 0.05, abs_tol=2e-3)


def test_person_pushes_forward_the_robot_follows_and_comes_to_rest():
    cfg = load_config(env={}, overrides={"sensor_bridge": {"person": {"path": "push_forward"}}})
    loop = ClosedLoop(cfg)
    tr = loop.run(9.0)
    speed = np.hypot(tr["cmd"][:, 0], tr["cmd"][:, 1])
    assert speed.max() <= cfg.admittance.limits.v_xy_max + 1e-9
    moving = tr["t"] < 2.5
    assert np.abs(tr["pose"][moving]).max() < 1e-3  # still while the person stands
    assert tr["pose"][-1, 0] == pytest.approx(1.0, abs=0.02)  # followed the 1 m push
    assert abs(tr["pose"][-1, 1]) < 0.01 and abs(tr["pose"][-1, 2]) < 0.01
    assert speed[-500:].max() < 1e-3  # at rest at the end
    assert set(tr["state"][-1000:]) == {"ok"}


@pytest.mark.parametrize("path", ["lateral", "rotation", "figure8"])
def test_robot_follows_every_built_in_path(path):
    cfg = load_config(env={}, overrides={"sensor_bridge": {"person": {"path": path, "loop": False}}})
    loop = ClosedLoop(cfg)
    lag = []
    # the whole path, however much the person slows against the robot's damping (comfortable_push_n)
    while loop.person.path_time < loop.path.duration and loop.t < 3 * loop.path.duration:
        loop.step()
        lag.append(np.hypot(*(loop.person.pose[:2] - loop.base.pose[:2])))
    loop.run(2.0)
    pos_err = np.abs(loop.base.pose - loop.path.pose(loop.path.duration))
    assert pos_err.max() < 0.05
    assert max(lag) < 0.5  # the robot stays with the person


def test_a_person_held_still_by_the_robot_gives_way_stands_and_walks_on():
    # make run stalled: after a safety stop the simulated person pushed 335 N on
    # for ever, and the supervisor waited for the force to return to rest.
    from wander.config.sensor_bridge import PersonConfig
    from wander.sensor_bridge.person import SimulatedPerson

    cfg = PersonConfig()
    path = WalkingPath(load_path_spec("push_forward"))
    person = SimulatedPerson(cfg, path)
    still, dt = np.zeros(3), 1e-3
    forces = []
    for i in range(int(12.0 / dt)):  # the robot never moves
        forces.append(np.hypot(*person.step(i * dt, dt, still, np.zeros(3))[:2]))
    forces = np.array(forces)
    t = np.arange(forces.size) * dt
    pushed = t[forces > 30.0]
    assert pushed.size, "the person pushed"
    gave_way = pushed[0] + cfg.gives_way_after_s
    standing = (t > gave_way + 2.0) & (t < gave_way + cfg.stands_s)
    assert forces[standing].max() < 1.0, "inside the controller's 1 N dead band while standing"
    assert forces[t > gave_way + cfg.stands_s + 0.5].max() > 30.0, "and then walks on (pushes again)"
