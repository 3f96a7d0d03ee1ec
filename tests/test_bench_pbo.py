"""The pbo benchmark's own machinery (the glis comparison itself is a command)."""

import numpy as np

from wander.evaluation.bench.pbo_problems import PROBLEMS, branin, reference_levels, six_hump_camel
from wander.evaluation.bench.pbo import Oracle, bench_pbo, load_problems


def test_reference_levels_find_the_known_minima():
    assert abs(reference_levels(branin, [[-5, 10], [0, 15]], n=101)[0] - 0.397887) < 1e-5
    assert abs(reference_levels(six_hump_camel, [[-3, 3], [-2, 2]], n=101)[0] + 1.0316285) < 1e-5


def test_noisy_oracle_flips_close_calls_only():
    f = lambda x: float(x[0])  # noqa: E731
    o = Oracle(f, "noisy", (0.0, 1.0), seed=0)
    far = [o(np.array([0.0]), np.array([1.0])) for _ in range(200)]
    assert far.count(-1) >= 199  # a clear difference is (almost) never flipped
    close = [o(np.array([0.0]), np.array([0.02])) for _ in range(400)]
    assert 40 < close.count(1) < 200  # a close call often is
    assert o(np.array([0.0]), np.array([0.001])) == 0  # below the threshold: comparable


def test_user_problems_file_runs_through_the_benchmark(tmp_path):
    f = tmp_path / "mine.py"
    f.write_text("PROBLEMS = [{'name': 'lab_bowl', 'bounds': [[10, 100], [40, 200]],"
                 " 'f': lambda x: ((x[0] - 50) / 90) ** 2 + ((x[1] - 90) / 160) ** 2}]\n")
    problems = load_problems(str(f))
    out = bench_pbo(problems, [6], ["exact"], 2, ["wander"], workers=1, progress=False, problems_file=str(f))
    (row,) = out["summary"]
    assert row["problem"] == "lab_bowl" and row["runs"] == 2 and 0 <= row["gap_median"] < 1
    assert {r["seed"] for r in out["runs"]} == {0, 1}
    assert len(PROBLEMS) >= 4
