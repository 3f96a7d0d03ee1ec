"""Issue 31: the physics the study's person and base gained (the base's
velocity loop and rollers, the sensor's filter, the gait's push, the pace a
pushed walker keeps, the variability between trials) and the calibration
that fits them to Section V (its pure parts and one small run)."""

import json
import math
from pathlib import Path

import numpy as np
import pytest

from wander.base_bridge.base_model import OmniBase
from wander.config import load_config
from wander.config.base_bridge import BaseModelConfig
from wander.config.sensor_bridge import PersonConfig, SensorModelConfig
from wander.evaluation import planning
from wander.evaluation import study_calibration as sc
from wander.evaluation.calibration import CALIBRATED, PLAUSIBLE, apply_physics
from wander.evaluation.report import CONDS, METRICS, PAPER_CHANGE, percent_change
from wander.sensor_bridge.ft_sensor import FTSensorModel
from wander.sensor_bridge.paths import WalkingPath, load_path_spec
from wander.sensor_bridge.person import SimulatedPerson

DT = 0.004


def _step_response(order: int) -> np.ndarray:
    base = OmniBase(BaseModelConfig(lag_s=0.05, loop_order=order, a_xy_max=10.0))
    acc = [0.0]  # at rest before the step
    for _ in range(100):
        base.step(np.array([0.5, 0.0, 0.0]), DT)
        acc.append(base.acc[0])
    return np.array(acc)


def test_a_second_order_velocity_loop_starts_a_step_with_no_jump_in_acceleration():
    first, second = _step_response(1), _step_response(2)
    # first order: the acceleration jumps to its peak on the first step; second: it ramps from almost zero
    assert first[1] == pytest.approx(first.max())
    assert second[1] < 0.25 * second.max() and second.argmax() >= 5  # one sample of g^2, then a ramp
    assert np.max(np.abs(np.diff(second))) < 0.2 * np.max(np.abs(np.diff(first)))
    # both reach the command
    for order in (1, 2):
        base = OmniBase(BaseModelConfig(lag_s=0.05, loop_order=order, a_xy_max=10.0))
        for _ in range(500):
            base.step(np.array([0.5, 0.0, 0.0]), DT)
        assert base.vel[0] == pytest.approx(0.5, rel=1e-6)


def test_the_rollers_dip_the_chassis_speed_once_per_roller_pass():
    cfg = BaseModelConfig(roller_ripple=0.02, roller_passes_per_m=12.0, a_xy_max=10.0)
    base = OmniBase(cfg)
    speeds = []
    for k in range(2000):
        base.step(np.array([0.5, 0.0, 0.0]), 0.001)
        if k >= 1000:  # settled: 0.5 m/s for the last second
            speeds.append(base.vel[0])
    speeds = np.array(speeds)
    assert base.drive[0] == pytest.approx(0.5, rel=1e-6)
    assert speeds.max() == pytest.approx(0.5, rel=1e-3)
    assert speeds.min() == pytest.approx(0.5 * (1 - 0.02), rel=1e-3)
    # 0.5 m/s past 12 roller passes per metre: 6 dips in the second
    dips = np.sum((speeds[1:-1] < speeds[:-2]) & (speeds[1:-1] <= speeds[2:]))
    assert dips == 6


def test_the_sensor_filter_lowers_its_noise_as_a_first_order_low_pass_does():
    noisy = SensorModelConfig(noise_n=(1.0, 1.0, 1.0), bias_n=(0, 0, 0), bias_nm=(0, 0, 0))
    filtered = noisy.model_copy(update={"filter_hz": 35.0})
    raw = FTSensorModel(noisy, 70.0, 0.0, seed=3, rate_hz=1000.0)
    low = FTSensorModel(filtered, 70.0, 0.0, seed=3, rate_hz=1000.0)
    a = np.array([raw.measure(np.zeros(3), 0.0)[0][0] for _ in range(20000)])
    b = np.array([low.measure(np.zeros(3), 0.0)[0][0] for _ in range(20000)])
    g = -math.expm1(-2 * math.pi * 35.0 / 1000.0)
    assert np.std(b[100:]) / np.std(a) == pytest.approx(math.sqrt(g / (2 - g)), rel=0.05)


def _walk(comfortable_push_n: float, m: float, d: float, seconds: float = 12.0) -> SimulatedPerson:
    """The person walking the 'evaluation' path with the robot at (M, D),
    in the closed loop the study runs; returns the person."""
    from wander.evaluation.closed_loop import ClosedLoop

    cfg = load_config(env={}, overrides={"sensor_bridge": {"rate_hz": 250.0, "person": {
        "path": "evaluation", "comfortable_push_n": comfortable_push_n}}})
    loop = ClosedLoop(cfg)
    loop.set_params(m, d)
    loop.run(seconds, trace_every=1000)
    return loop.person


def test_a_walker_pushed_past_the_comfortable_push_slows_and_keeps_near_it():
    free = _walk(0.0, 10.0, 120.0)
    assert free.pace == 1.0 and free.behind_s == 0.0
    slow = _walk(15.0, 10.0, 120.0)  # LT1's damping: about 30 N at the path's pace
    assert slow.behind_s > 1.0 and slow.pace < 0.9
    assert slow.push_n < 15.0 * 1.5
    light = _walk(15.0, 10.0, 40.0)  # the box's lightest damping: no reason to slow
    assert light.behind_s < 0.05 and light.pace > 0.99


def test_the_gait_push_reaches_the_robot_sideways_at_the_stride_frequency_and_not_standing():
    cfg = PersonConfig(sway_force_n=20.0, gait_speed_m_s=0.4, trial_variability=0.0)
    path = WalkingPath(load_path_spec("evaluation"))
    person = SimulatedPerson(cfg, path)
    # 3 s standing (the path's opening pause): no push; then walking forward (x)
    assert person._gait_force(1.0, 0.0, 0.0) == (0.0, 0.0)
    ts = np.arange(0.0, 2.0, 0.001)
    lateral = np.array([person._gait_force(t, 0.47, 0.0)[1] for t in ts])
    assert np.max(np.abs(lateral)) == pytest.approx(20.0, rel=1e-3)
    # its period is the stride's: two steps
    crossings = np.sum(np.diff(np.sign(lateral)) != 0)
    assert crossings == pytest.approx(2 * 2.0 * cfg.gait_step_hz / 2, abs=1)


def test_trials_vary_from_walk_to_walk_by_their_seed():
    scales = {SimulatedPerson(PersonConfig(trial_variability=0.1, seed=s), WalkingPath(load_path_spec("demo"))).gait_scale
              for s in range(20)}
    assert len(scales) == 20 and 0.8 < np.mean(list(scales)) < 1.2
    same = SimulatedPerson(PersonConfig(seed=4, trial_variability=0.0), WalkingPath(load_path_spec("demo")))
    assert same.gait_scale == 1.0 and same.step_hz == PersonConfig().gait_step_hz


def test_the_calibrated_values_lie_in_their_plausible_ranges_and_others_are_refused():
    cfg = load_config(env={})
    apply_physics(cfg, CALIBRATED)
    for name, value in CALIBRATED.items():
        lo, hi, why = PLAUSIBLE[name]
        assert lo <= value <= hi and why
    with pytest.raises(ValueError, match="outside its plausible range"):
        apply_physics(cfg, {"sway_force_n": 1000.0})
    with pytest.raises(ValueError, match="not a calibrated parameter"):
        apply_physics(cfg, {"coupling": 2.0})


def _values(changes: dict[str, tuple[float, float]], n: int = 6, spread: float = 0.0, seed: int = 0) -> dict:
    """Per-subject values whose PBO changes against LT1 and LT2 are ``changes`` (percent)."""
    rng = np.random.default_rng(seed)
    out = {}
    for m, (c1, c2) in changes.items():
        lt1 = 10.0 + spread * rng.standard_normal(n)
        pbo = np.full(n, 10.0 * (1 + c1 / 100.0)) + spread * rng.standard_normal(n)
        lt2 = np.full(n, np.mean(pbo) / (1 + c2 / 100.0)) + spread * rng.standard_normal(n)
        out[m] = {"LT1": list(lt1), "LT2": list(lt2), "PBO": list(pbo)}
    return out


def _scattered_against_lt2(values: dict, metric: str) -> dict:
    """The same mean change against LT2, but the subjects' differences of both
    signs (so not significant, as the paper found E_A's)."""
    lt2 = np.array(values[metric]["LT2"])
    offsets = np.array([1.0, -1.0] * (len(lt2) // 2)) * 2.0 * np.abs(np.mean(values[metric]["PBO"]) - lt2.mean())
    return dict(values, **{metric: dict(values[metric], LT2=list(lt2 + offsets))})


def test_the_objective_is_zero_at_the_papers_changes_and_one_per_relation_at_twice_them():
    at_paper = _scattered_against_lt2(_values(PAPER_CHANGE), "E_A")
    assert sc.objective(at_paper) == pytest.approx(0.0, abs=1e-9)
    # the same change with every subject's difference of one sign: significant, where the paper found it not
    assert sc.objective(_values(PAPER_CHANGE)) == pytest.approx(sc.MISSED_NOT_SIGNIFICANT, abs=1e-9)
    twice = {m: (2 * c1 if m != "J_mean" else c1, 2 * c2 if m != "E_A" else c2) for m, (c1, c2) in PAPER_CHANGE.items()}
    twice_values = _scattered_against_lt2(_values(twice), "E_A")
    assert sc.objective(twice_values) == pytest.approx(4.0, rel=1e-6)  # the four significant relations
    opposite = dict(PAPER_CHANGE, E_L=(17.61, -13.93))
    assert sc.objective(_values(opposite)) > 4.0
    rel = {r.name: r for r in sc.relations(twice_values)}
    assert rel["E_L PBO vs LT1"].holds() == (True, "")
    assert rel["J_mean PBO vs LT1"].holds() == (True, "")
    far = {r.name: r for r in sc.relations(_values(dict(PAPER_CHANGE, E_L=(-50.0, -13.93))))}
    assert far["E_L PBO vs LT1"].holds() == (False, "2.84 times the paper's size (paper -17.61 %, here -50.00 %)")


def test_bootstrap_and_power_follow_the_spread_of_the_subjects():
    tight = _values({"E_L": (-20.0, -10.0)}, n=12, spread=0.2, seed=1)
    loose = _values({"E_L": (-20.0, -10.0)}, n=12, spread=3.0, seed=1)
    lo_t, hi_t = planning.bootstrap_interval(tight, "E_L", "LT1")
    lo_l, hi_l = planning.bootstrap_interval(loose, "E_L", "LT1")
    assert lo_t < percent_change(tight["E_L"])[0] < hi_t
    assert hi_l - lo_l > 3 * (hi_t - lo_t)
    assert planning.power(tight, "E_L", "LT1", 8) > 0.95
    assert planning.power(loose, "E_L", "LT1", 8) < planning.power(loose, "E_L", "LT1", 32)
    assert planning.subjects_needed(tight, "E_L", "LT1") == 6


def test_a_small_calibration_runs_end_to_end_and_writes_its_report(tmp_path):
    # one subject per half, two values per parameter, one round: the machinery, not the fit
    result = sc.calibrate_study(str(tmp_path), workers=2, levels=2, rounds=1, fitting=(7,), held_out=(11,),
                                progress=False)
    assert set(result["fitted"]) == set(PLAUSIBLE)
    assert len(result["candidates"]) >= 1 + len(PLAUSIBLE)
    assert result["objective"] == min(c["objective"] for c in result["candidates"])
    # each half fitted and judged on the other; the held-out values are both, each from the other's fit
    one, two = result["folds"]
    assert (one["fitting_subjects"], one["held_out_subjects"]) == ([7], [11]) == (two["held_out_subjects"],
                                                                                    two["fitting_subjects"])
    assert result["held_out_subjects"] == [11, 7] and result["subjects"] == [7, 11]
    # every fit starts from SEARCH_START, not from the defaults the last calibration wrote
    assert [f["candidates"][0]["values"] for f in (one, two, result)] == [sc.SEARCH_START] * 3
    held = result["values"]["held_out"]
    assert held["E_L"]["PBO"] == one["held_out"]["E_L"]["PBO"] + two["held_out"]["E_L"]["PBO"]
    text = (tmp_path / "calibration.md").read_text()
    for name in ("E_L PBO vs LT1", "J_mean PBO vs LT2", "held out by fit 2", "fitted on all", *PLAUSIBLE):
        assert name in text
    assert json.loads((tmp_path / "calibration.json").read_text())["fitted"] == result["fitted"]


def test_the_search_starts_from_values_on_its_own_grid():
    assert set(sc.SEARCH_START) == set(PLAUSIBLE)
    for name, value in sc.SEARCH_START.items():
        assert value in sc._levels(name, sc.LEVELS), name


def test_each_subject_is_held_out_by_the_fit_on_the_other_half(tmp_path, monkeypatch):
    """The bookkeeping, with the search and the trials replaced: each fit's
    values say which subjects it saw, each measured value which fit and
    subject it came from."""
    from contextlib import contextmanager

    def fake_measure(values, subjects, pool, rate_hz=None):
        return {m: {c: [1000.0 * values["roll_out"] + s for s in subjects] for c in CONDS} for m in METRICS}

    def fake_search(pool, start, subjects, *args):
        fitted = dict(start, roll_out=sum(subjects) / 100.0)
        return fitted, 0.0, [{"values": dict(start), "objective": 0.0}], fake_measure(fitted, subjects, pool)

    @contextmanager
    def no_pool(workers):
        yield None

    monkeypatch.setattr(sc, "search", fake_search)
    monkeypatch.setattr(sc, "measure", fake_measure)
    monkeypatch.setattr(sc, "worker_pool", no_pool)
    result = sc.calibrate_study(str(tmp_path), fitting=(7, 5), held_out=(11, 3), progress=False)
    one, two = result["folds"]
    assert one["fitted"]["roll_out"] == 0.12 and two["fitted"]["roll_out"] == 0.14
    assert result["fitted"]["roll_out"] == 0.26  # the study's values: the fit on all four
    # subjects 11 and 3 by the fit on 7 and 5 (120 + s), then 7 and 5 by the fit on 11 and 3 (140 + s)
    assert result["held_out_subjects"] == [11, 3, 7, 5]
    assert result["values"]["held_out"]["E_L"]["LT2"] == [131.0, 123.0, 147.0, 145.0]
    assert result["values"]["all"]["J_mean"]["PBO"] == [267.0, 265.0, 271.0, 263.0]


def test_the_committed_calibration_is_what_the_configuration_uses():
    committed = json.loads((Path(__file__).parents[1] / "docs" / "study" / "calibration.json").read_text())
    assert committed["fitted"] == CALIBRATED


def test_the_study_walks_the_live_stacks_person_and_base():
    from wander.evaluation.study import _loop_config

    live = load_config(env={})
    study = _loop_config(live, 61.0, "evaluation", 125.0, seed=7)
    per_subject = {"mass_kg", "path", "seed"}
    assert study.sensor_bridge.person.model_dump(exclude=per_subject) == \
        live.sensor_bridge.person.model_dump(exclude=per_subject)
    assert study.base_bridge.model.model_dump(exclude={"seed"}) == live.base_bridge.model.model_dump(exclude={"seed"})
    assert study.base_bridge.model.seed == 7  # the odometry noise, seeded per trial as the person
    assert study.sensor_bridge.person.lateral_push_ratio == CALIBRATED["lateral_push_ratio"] < 1.0
    assert study.base_bridge.model.odom_speed_noise_m_s == CALIBRATED["odom_speed_noise_m_s"] > 0.0
    # the sensor: the same noise, averaged to the study's rate
    ratio = study.sensor_bridge.sensor.noise_n[0] / live.sensor_bridge.sensor.noise_n[0]
    assert ratio == pytest.approx(math.sqrt(125.0 / 1000.0))


def test_the_energy_plane_recovers_a_known_plane_and_reads_the_papers_means():
    from wander.evaluation.report import PAPER_CHANGE, energy_plane
    from wander.evaluation.table2 import TABLE_II
    from wander.params import LT1, LT2

    def e(m, d):  # a known plane: +2 % of LT1's per 10 N s/m, -1 % per 10 kg
        return 10.0 + 0.02 * d - 0.01 * m

    pbo = (70.0, 50.0)
    base = e(LT1.M, LT1.D)
    change = (100.0 * (e(*pbo) - base) / base, 100.0 * (e(*pbo) - e(LT2.M, LT2.D)) / e(LT2.M, LT2.D))
    b, c = energy_plane(change, pbo)
    assert b == pytest.approx(100.0 * 10 * 0.02 / base) and c == pytest.approx(-100.0 * 10 * 0.01 / base)
    # Section V's E_L means, through Table II's mean set: falling with mass, barely with damping
    mean = tuple(sum(v[k] for v in TABLE_II.values()) / len(TABLE_II) for k in (2, 3))
    b, c = energy_plane(PAPER_CHANGE["E_L"], mean)
    assert -1.5 < b < 0.0 and c < -2.0


def test_the_odometry_reports_a_measured_speed_and_its_differences_as_accelerations():
    noisy = OmniBase(BaseModelConfig(odom_speed_noise_m_s=1e-3, seed=5))
    exact = OmniBase(BaseModelConfig(odom_speed_noise_m_s=0.0))
    readings, errors = [], []
    for k in range(400):
        for base in (noisy, exact):
            base.step(np.array([0.3, 0.0, 0.0]), 0.01)
        od, true = noisy.odometry(1.0 + 0.01 * k, k), exact.odometry(1.0 + 0.01 * k, k)
        assert (od.x, od.y, od.yaw) == (true.x, true.y, true.yaw)  # the chassis moves as commanded
        readings.append(od)
        errors.append(od.vx - true.vx)
    assert np.std(errors) == pytest.approx(1e-3, rel=0.15)
    for prev, od in zip(readings, readings[1:]):  # what the ROS 2 driver reports: consecutive differences
        assert od.ax == pytest.approx((od.vx - prev.vx) / 0.01)
    again = OmniBase(BaseModelConfig(odom_speed_noise_m_s=1e-3, seed=5))
    other = OmniBase(BaseModelConfig(odom_speed_noise_m_s=1e-3, seed=6))
    for base in (again, other):
        base.step(np.array([0.3, 0.0, 0.0]), 0.01)
    assert again.odometry(1.0, 0).vx == readings[0].vx != other.odometry(1.0, 0).vx


def test_the_odometry_read_twice_is_the_same_reading_and_a_stamp_going_back_takes_no_difference():
    base = OmniBase(BaseModelConfig(odom_speed_noise_m_s=1e-3, seed=2))
    base.step(np.array([0.3, 0.0, 0.0]), 0.01)
    first = base.odometry(1.0, 1)
    assert base.odometry(1.0, 1) == first  # the same stamp: the same reading, as the monitor expects of a copy
    base.step(np.array([0.3, 0.0, 0.0]), 0.01)
    back = base.odometry(0.99, 2)
    assert (back.ax, back.ay) == (0.0, 0.0)  # nothing to difference against, as the ROS 2 driver does
    on = base.odometry(1.01, 3)
    assert on.ax == pytest.approx((on.vx - first.vx) / 0.01)  # from the last reading kept, not the one that went back
