"""Issue 18: Table II replayed (the hidden optimum where the paper's subject
chose), the evaluation path walked at a steady pace, the gait oscillation,
and the relations of Section V the calibrated person reproduces."""

import math

import numpy as np
import pytest

from wander.config.sensor_bridge import PersonConfig
from wander.evaluation.subject.replay import CHECK_TOLERANCE, MeasuredSurface, ReplayPreference, box_distance
from wander.evaluation.table2 import TABLE_II
from wander.sensor_bridge.paths import WalkingPath, ramped
from wander.sensor_bridge.person import SimulatedPerson


def test_a_ramped_move_cruises_at_a_steady_speed_between_smooth_ends():
    t = np.linspace(0.0, 1.0, 20001)
    s = np.array([ramped(x, 0.2) for x in t])
    v = np.gradient(s, t)
    a = np.gradient(v, t)
    assert s[0] == 0.0 and s[-1] == pytest.approx(1.0)
    assert np.all(np.diff(s) >= 0)
    cruise = (t > 0.21) & (t < 0.79)
    assert np.allclose(v[cruise], 1.0 / 0.8, rtol=1e-6)  # v_c (T - r) = 1
    assert abs(v[0]) < 1e-3 and abs(v[-1]) < 1e-3 and abs(a[1]) < 0.05 * np.abs(a).max()
    assert np.abs(np.diff(a)).max() < 0.01 * np.abs(a).max()  # no step in acceleration


def test_the_evaluation_path_has_steady_segments_of_the_protocol():
    from wander.sensor_bridge.paths import load_path_spec

    path = WalkingPath(load_path_spec("evaluation"))
    t = np.arange(0.0, path.duration, 0.01)
    speed = np.array([math.hypot(*path.intent(x)[1][:2]) for x in t])
    # forward 4 m: a steady 0.47 m/s for most of it
    fwd = (t > 3.0) & (t < 14.0)
    assert np.mean(np.abs(speed[fwd] - 4.0 / 8.5) < 0.01) > 0.5
    end = path.pose(path.duration)
    assert np.allclose(end[:2], 0.0, atol=1e-6)  # back where it started, after the figure-8


def test_the_gait_oscillation_is_the_live_stacks_too_and_follows_the_walk():
    # issue 31: the live stack's person walks with the study's gait (1 mm fore-aft, 2 mm sideways)
    assert PersonConfig().gait_fore_aft_m == 0.001 and PersonConfig().gait_lateral_m == 0.002
    spec = {"name": "w", "loop": False, "segments": [{"move": [5.0, 0, 0], "duration": 10.0, "ramp": 1.0}]}
    cfg = PersonConfig(gait_fore_aft_m=0.01, gait_lateral_m=0.02, gait_step_hz=2.0, gait_speed_m_s=0.5,
                       trial_variability=0.0)
    person = SimulatedPerson(cfg, WalkingPath(spec))
    t = np.arange(2.0, 9.0, 0.001)  # cruising at 5 / 9 m/s > gait_speed: full amplitude
    base = [WalkingPath(spec).intent(x) for x in t]
    # the offsets step() adds to the intent: position, velocity, acceleration, each (along x, along y)
    offsets = np.array([person._gait_offsets(x, float(b[1][0]), float(b[1][1])) for x, b in zip(t, base)])
    along, across, vel = offsets[:, 0], offsets[:, 1], offsets[:, 2]
    assert np.abs(along).max() == pytest.approx(0.01, rel=1e-3)
    assert np.abs(across).max() == pytest.approx(0.02, rel=1e-3)
    # the intent's velocity is the position's derivative (the muscles are driven consistently)
    assert np.allclose(np.gradient(along, t), vel, atol=2e-3)
    # standing: no oscillation
    assert person._gait_offsets(1.0, 0.0, 0.0) is None


def _surface():
    """Measured terms like the trials': effort grows with D (damping) and a little with M."""
    m, d = np.linspace(10, 100, 4), np.linspace(40, 200, 4)
    effort = 4.0 + 0.22 * d[None, :] + 0.04 * m[:, None] + 0.0004 * (m[:, None] - 50) ** 2
    jerk = 0.6 - 0.003 * m[:, None] + 0.0 * d[None, :]
    return MeasuredSurface(m, d, effort, jerk)


@pytest.mark.parametrize("subject", sorted(TABLE_II))
def test_the_replayed_optimum_is_table_II_and_the_check_finds_it(subject):
    *_, m, d = TABLE_II[subject]
    pref = ReplayPreference((m, d), _surface(), error_rate=0.0)
    check = pref.check()
    assert check["ok"] and check["error_box"] <= CHECK_TOLERANCE
    # without the tilt the measured terms (effort grows with D) pull the optimum away from
    # an interior set (at D = 40, the box's edge, they push it where it already is)
    untilted = ReplayPreference((m, d), _surface(), error_rate=0.0)
    untilted.tilt = np.zeros(2)
    off = box_distance(untilted.check()["argmin"], (m, d))
    assert off > CHECK_TOLERANCE if d > 40.0 else off >= check["error_box"]


def test_wrong_answers_only_on_close_calls_at_the_stated_rate():
    pref = ReplayPreference((80.0, 50.0), _surface(), error_rate=0.3, seed=1)
    # clear calls (costs 50 % apart) are always answered rightly
    assert all(pref.compare(1.0, 1.5) == -1 for _ in range(200))
    assert pref.wrong_answers == 0
    answers = [pref.compare(1.0, 1.05) for _ in range(2000)]  # a close call: B is 5 % cheaper
    assert pref.close_calls == 2000
    assert np.mean(np.array(answers) == 1) == pytest.approx(0.3, abs=0.04)
    exact = ReplayPreference((80.0, 50.0), _surface(), error_rate=0.0, seed=1)
    assert all(exact.compare(1.0, 1.05) == -1 for _ in range(200))
    assert exact.compare(1.0, 1.01) == 0  # below SAME_BELOW: "the same"


# The calibrated person on the evaluation path: the relations of Section V.
TABLE_II_MEAN = (float(np.mean([v[2] for v in TABLE_II.values()])), float(np.mean([v[3] for v in TABLE_II.values()])))


@pytest.fixture(scope="module")
def evaluation_metrics():
    from concurrent.futures import ProcessPoolExecutor

    from wander.evaluation.sensitivity import _job

    sets = {"LT1": (10.0, 120.0), "LT2": (33.0, 72.6), "S6": (100.0, 40.0), "M100_D51": (100.0, 51.0),
            "mean": TABLE_II_MEAN}
    jobs = [(k, m, d, 70.0, {}, 1) for k, (m, d) in sets.items()]
    with ProcessPoolExecutor(max_workers=2) as pool:
        return dict(pool.map(_job, jobs))


def test_linear_energy_orders_table_II_below_lt2_below_lt1(evaluation_metrics):
    e = {k: v["E_L"] for k, v in evaluation_metrics.items()}
    assert e["mean"] < e["LT2"] < e["LT1"]
    # Table II's heavy, light-damped sets (subject 6: M = 100, D = 40) spend less than LT1, as the
    # paper's subjects did; the old path had M = 100, D = 51 spending more than LT1.
    assert e["S6"] < e["LT1"] and e["M100_D51"] < e["LT1"]
    # At the same D, M's share stays small: raising M from 100 at D = 40 to D = 51 costs
    # less than the damping saves against LT2's D = 72.6.
    assert e["S6"] < e["LT2"]


def test_jerk_of_table_II_sets_is_not_above_lt1_and_below_lt2(evaluation_metrics):
    j = {k: v["J_mean"] for k, v in evaluation_metrics.items()}
    assert j["mean"] <= 1.05 * j["LT1"] and j["mean"] < j["LT2"]
