"""The simulated subject never trusts an absurd sensor bias: a kept bias
beyond the sensor's range (a file poisoned by a foreign publisher's huge
wrench, as one was in a lab checkout: fy = -3.3e305) is estimated again,
and such a wrench never enters the estimate. Before this, the subject's
effort overflowed to inf, its thread died, and no comparison was answered."""

import json
import logging
from types import SimpleNamespace

from wander.config import load_config
from wander.config.admittance import SensorRange
from wander.evaluation.subject.node import SimulatedSubjectNode, plausible_force


def _subject(tmp_path, bias: dict):
    cfg = load_config(env={})
    path = tmp_path / "simulated_subject-wander1.json"
    path.write_text(json.dumps(bias))
    return SimpleNamespace(bias_file=path, sensor_range=cfg.admittance.sensor_range,
                           log=logging.getLogger("test"))


def test_a_kept_bias_beyond_the_sensors_range_is_estimated_again(tmp_path):
    poisoned = _subject(tmp_path, {"fx": -13.2, "fy": -3.3333333333333334e305})
    assert SimulatedSubjectNode._load_bias(poisoned) is None
    kept = _subject(tmp_path, {"fx": 2.48, "fy": -1.48})
    assert SimulatedSubjectNode._load_bias(kept).tolist() == [2.48, -1.48]


def test_only_a_force_the_sensor_can_measure_is_the_persons():
    rng = SensorRange(force_n=(4000.0, 1800.0, 1800.0))
    assert plausible_force(30.0, -12.0, rng) and plausible_force(-4000.0, 1800.0, rng)
    assert not plausible_force(1e305, 0.0, rng) and not plausible_force(0.0, -1800.5, rng)
    assert not plausible_force(float("nan"), 0.0, rng) and not plausible_force(0.0, float("inf"), rng)
