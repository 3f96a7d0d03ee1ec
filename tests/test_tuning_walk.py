"""The tuning walk discriminates (issue 33): inside the robot's limits for the
box's riskiest sets, the push per walking speed following D (eq. 4), and one
lap the length of a trial, so sets A and B are judged on the same walk."""

from __future__ import annotations

import pytest

from wander.config import load_config
from wander.config.optimizer import TUNING_LAP_S, OptimizerConfig
from wander.evaluation.bench.trials import RATIO_AT_M, push_per_speed, trial
from wander.params import MD_BOX
from wander.sensor_bridge.paths import WalkingPath, load_path_spec


def test_a_trial_walks_one_lap_of_the_tuning_walk():
    lap = WalkingPath(load_path_spec("tuning")).period
    assert lap == pytest.approx(TUNING_LAP_S)
    assert OptimizerConfig().trial_s == TUNING_LAP_S


@pytest.fixture(scope="module")
def cfg():
    return load_config(env={})


@pytest.mark.parametrize("m, d", [(MD_BOX[0].lo, MD_BOX[1].lo), (MD_BOX[0].hi, MD_BOX[1].lo),
                                  (MD_BOX[0].lo, MD_BOX[1].hi), (MD_BOX[0].hi, MD_BOX[1].hi)])
def test_no_corner_of_the_box_drives_the_command_into_a_limit(cfg, m, d):
    r = trial(cfg, "tuning", m, d, seconds=TUNING_LAP_S)
    assert r["at_limit"] < 0.01, r
    assert 0.2 <= r["speed_max"] <= 0.8, r


def test_the_push_follows_the_damping(cfg):
    low = trial(cfg, "tuning", RATIO_AT_M, MD_BOX[1].lo, seconds=TUNING_LAP_S)
    high = trial(cfg, "tuning", RATIO_AT_M, MD_BOX[1].hi, seconds=TUNING_LAP_S)
    # felt as push per walking speed (eq. 4's eta D): more push, and past the comfortable push a slower walk
    assert push_per_speed(high) >= 2.0 * push_per_speed(low), (low, high)
    assert high["push_n"] > 1.2 * low["push_n"] and high["speed_mean"] < low["speed_mean"], (low, high)
    assert low["push_n"] < 40.0  # tens of newtons, as a person with a walker pushes
