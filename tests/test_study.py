"""The simulated study end to end (small), its determinism, and the statistics against scipy."""

import json

import numpy as np
import pytest
from scipy import stats

from wander.config import load_config
from wander.evaluation.recordings import file_metrics
from wander.evaluation.study import StudyConfig, run_study
from wander.evaluation.report import percent_change, wilcoxon_pairs


def test_statistics_agree_with_scipy_on_fixed_data():
    rng = np.random.default_rng(3)
    vals = {c: list(rng.normal(loc, 1.0, 12)) for c, loc in (("LT1", 10), ("LT2", 9), ("PBO", 8))}
    for row in wilcoxon_pairs(vals):
        a, b = row["pair"].split("-")
        ref = stats.wilcoxon(vals[a], vals[b])
        assert row["statistic"] == ref.statistic and row["p"] == pytest.approx(ref.pvalue)
    pbo, lt1, lt2 = (np.mean(vals[c]) for c in ("PBO", "LT1", "LT2"))
    assert percent_change(vals) == pytest.approx((100 * (pbo - lt1) / lt1, 100 * (pbo - lt2) / lt2))


def test_small_study_end_to_end_and_deterministic(tmp_path):
    base = load_config(env={})
    cfg = StudyConfig(out_dir=str(tmp_path / "a"), subjects=(3, 6), comparisons=3, trial_s=1.0, workers=2)
    study = run_study(cfg, base, progress=False)
    report = (tmp_path / "a" / "report.md").read_text()
    assert "not the paper's findings about people" in report and "Pearson" in report
    for fig in ("fig_metrics.png", "fig_tlx.png", "fig_trajectory.png", "fig_weight_mass.png"):
        assert (tmp_path / "a" / fig).read_bytes()[:4] == b"\x89PNG"
    for s in study["subjects"]:
        ev = s["evaluation"]
        assert sorted(ev["order"]) == ["LT1", "LT2", "PBO"]
        assert set(ev["tlx"]["PBO"]) == {"mental", "physical", "temporal", "performance", "effort", "frustration"}
        # the report's numbers trace to the recording
        again = {r["condition"]: r for r in file_metrics(ev["recording"], by_condition=True)}
        for c in ("LT1", "LT2", "PBO"):
            assert again[c]["E_L"] == ev["metrics"][c]["E_L"] and again[c]["E_L"] > 0
    cfg2 = StudyConfig(out_dir=str(tmp_path / "b"), subjects=(3, 6), comparisons=3, trial_s=1.0, workers=1)
    study2 = run_study(cfg2, base, progress=False)
    strip = lambda st: json.dumps([{k: v for k, v in s.items() if k != "seconds"} | {"evaluation": {  # noqa: E731
        k: v for k, v in s["evaluation"].items() if k not in ("recording", "metrics")}} for s in st["subjects"]])
    assert strip(study) == strip(study2)
    assert [s["evaluation"]["metrics"]["PBO"]["E_L"] for s in study["subjects"]] == \
        [s["evaluation"]["metrics"]["PBO"]["E_L"] for s in study2["subjects"]]
