"""The simulated study end to end (small), its determinism, and the statistics against scipy."""

import json
import os

import numpy as np
import pytest
from scipy import stats

from wander.config import load_config
from wander.evaluation.recordings import file_metrics
from wander.evaluation.study import StudyConfig, add_robustness, run_study
from wander.evaluation.report import PAPER_CHANGE, model_limits_lines, percent_change, wilcoxon_pairs


def test_statistics_agree_with_scipy_on_fixed_data():
    rng = np.random.default_rng(3)
    vals = {c: list(rng.normal(loc, 1.0, 12)) for c, loc in (("LT1", 10), ("LT2", 9), ("PBO", 8))}
    for row in wilcoxon_pairs(vals):
        a, b = row["pair"].split("-")
        ref = stats.wilcoxon(vals[a], vals[b])
        assert row["statistic"] == ref.statistic and row["p"] == pytest.approx(ref.pvalue)
    pbo, lt1, lt2 = (np.mean(vals[c]) for c in ("PBO", "LT1", "LT2"))
    assert percent_change(vals) == pytest.approx((100 * (pbo - lt1) / lt1, 100 * (pbo - lt2) / lt2))


# A short evaluation path (the protocol's three kinds of movement, briefly) keeps the test quick.
SHORT_PATH = {"name": "short-evaluation", "loop": False, "intro": [{"pause": 3.0}], "segments": [
    {"move": [1.0, 0, 0], "duration": 4.0, "ramp": 1.0}, {"pause": 0.5},
    {"move": [0, 0.5, 0], "duration": 3.0, "ramp": 1.0}, {"pause": 0.5},
    {"figure8": {"length": 1.5, "width": 0.6}, "duration": 8.0, "heading": "tangent", "ramp": 2.0}, {"pause": 0.5}]}


def _messages(path):
    """Every message of a recording, in file order: (topic, log time, publish time, sequence, bytes)."""
    from mcap.reader import make_reader

    with open(path, "rb") as fh:
        return [(ch.topic, m.log_time, m.publish_time, m.sequence, m.data)
                for _schema, ch, m in make_reader(fh).iter_messages(log_time_order=False)]


def _result(changes: dict, p: dict | None = None) -> dict:
    p = p or {}
    return {"metrics": {m: {"change_vs_LT1_LT2": list(changes[m]),
                            "wilcoxon": [{"pair": f"{b}-PBO", "p": p.get((m, b), 0.5)} for b in ("LT1", "LT2")]}
                        for m in changes}}


def test_the_report_names_where_the_simulation_departs_from_the_paper():
    # the paper's changes themselves: nothing departs
    assert "- nothing:" in "\n".join(model_limits_lines(_result(PAPER_CHANGE)))
    # issue 31's bar: significant ones in direction and within twice the size; J_mean against LT1
    # within +-10 %; E_A against LT2 not significant (its direction is no finding)
    changed = {m: list(v) for m, v in PAPER_CHANGE.items()}
    changed["E_L"][0] = -50.0
    changed["E_A"][1] = -5.9
    changed["J_mean"][0] = -11.2
    text = "\n".join(model_limits_lines(_result(changed)))
    assert "E_L PBO vs LT1: 2.84 times the paper's size" in text
    assert "J_mean PBO vs LT1: -11.20 %, outside +-10 %" in text
    assert "E_A PBO vs LT2" not in text and "E_L PBO vs LT2" not in text
    significant = "\n".join(model_limits_lines(_result(PAPER_CHANGE, {("E_A", "LT2"): 0.01})))
    assert "E_A PBO vs LT2: significant here (p = 0.0100), not in the paper" in significant
    changed["E_L"][1] = +3.0
    text = "\n".join(model_limits_lines(_result(changed) | {"pbo_mean": [75.0, 60.0]}))
    assert "E_L PBO vs LT2: opposite direction" in text
    # why: the paper's E_L means fall with the set's mass (report.energy_plane), this model's need not
    assert "the paper's E_L change by -0.7 % of LT1's per 10 N s/m of damping and -3.4 % per 10 kg" in text
    assert "this simulation's by" in text


def test_two_subject_study_reproduces_byte_for_byte(tmp_path):
    """The same seed gives the same report, the same figures and the same
    recordings (the same messages in the same order; the files themselves
    are identical too: events are logged on the simulated clock)."""
    base = load_config(env={})
    path = tmp_path / "short.json"
    path.write_text(json.dumps(SHORT_PATH))
    runs = []
    # b: one worker, and the robustness sweep added afterwards from its study.json
    for name, workers, repeats in (("a", 2, 1), ("b", 1, 0)):
        cfg = StudyConfig(out_dir=str(tmp_path / name), subjects=(3, 6), comparisons=3, trial_s=1.0, workers=workers,
                          grid=3, robustness_repeats=repeats, evaluation_path=str(path))
        runs.append(run_study(cfg, base, progress=False))
    a, b = tmp_path / "a", tmp_path / "b"
    assert "robustness" not in runs[1]["subjects"][0]
    runs[1] = add_robustness(str(b), 1, workers=1)
    report = (a / "report.md").read_text()
    assert "not the paper's findings about people" in report and "Pearson" in report
    assert "Side by side with the paper" in report and "Replay check: 2 of 2 within 2 % of the box" in report
    assert (a / "report.md").read_bytes() == (b / "report.md").read_bytes()
    for fig in ("fig_metrics.png", "fig_tlx.png", "fig_trajectory.png", "fig_weight_mass.png", "fig_robustness.png"):
        assert (a / fig).read_bytes()[:4] == b"\x89PNG"
        assert (a / fig).read_bytes() == (b / fig).read_bytes(), fig
    for folder in (a, b):  # study.json is shared: no path of the folder it was made in (issue 33)
        assert str(folder) not in (folder / "study.json").read_text()
    for sa, sb in zip(*(r["subjects"] for r in runs)):
        # its paths are relative to its folder
        fa, fb = (str(p if os.path.isabs(p) else folder / p) for p, folder in
                  ((sa["evaluation"]["recording"], a), (sb["evaluation"]["recording"], b)))
        ma, mb = _messages(fa), _messages(fb)
        assert len(ma) > 1000 and ma == mb
        assert open(fa, "rb").read() == open(fb, "rb").read()
        ev = sa["evaluation"]
        assert sorted(ev["order"]) == ["LT1", "LT2", "PBO"]
        assert set(ev["tlx"]["PBO"]) == {"mental", "physical", "temporal", "performance", "effort", "frustration"}
        # the report's numbers trace to the recording
        again = {r["condition"]: r for r in file_metrics(fa, by_condition=True)}
        for c in ("LT1", "LT2", "PBO"):
            assert again[c]["E_L"] == ev["metrics"][c]["E_L"] and again[c]["E_L"] > 0
        # the replay: the hidden optimum is Table II's set, and the check says so
        assert sa["replay_check"]["ok"] and sa["replay_check"]["target"] == list(sa["paper_pbo"])
        assert [r["error_rate"] for r in sa["robustness"]] == [0.0, 0.1, 0.2, 0.3]
    # all but the run times and the output folder's name
    strip = lambda st, out: json.dumps([{k: v for k, v in s.items() if k not in ("seconds", "cpu_s")}  # noqa: E731
                                        for s in st["subjects"]], sort_keys=True).replace(str(out) + "/", "")
    assert strip(runs[0], a) == strip(runs[1], b)


def test_the_invented_model_still_runs(tmp_path):
    path = tmp_path / "short.json"
    path.write_text(json.dumps(SHORT_PATH))
    cfg = StudyConfig(out_dir=str(tmp_path / "m"), subjects=(3, 6), comparisons=2, trial_s=1.0, workers=2,
                      preferences="model", evaluation_path=str(path))
    study = run_study(cfg, load_config(env={}), progress=False)
    assert all("replay_check" not in s for s in study["subjects"])
    assert "the invented comfort model" in (tmp_path / "m" / "report.md").read_text()
