"""A tuning session a person can follow (issue 33), over real Zenoh: the
terminal's lines, the session state and the profile tell one story. After
each answer the best printed is the set it preferred, or a line says why
not; A of each comparison is the best printed before it; the result is the
last best printed, the session's and the profile's."""

from __future__ import annotations

import os
import re
import subprocess
import sys

import pytest

from wander.bus.messages import ProfileList, SessionState
from wander.bus.session import request

pytestmark = pytest.mark.integration

SERVICES = ("base_bridge", "admittance", "sensor_bridge", "optimizer")
MIN_TRIAL_S = 0.3
# Answers with which the session's optimizer (seed 0, no prior) doubts two
# answers and re-tests both (found by replaying PreferenceOptimizer offline).
ANSWERS = [1, -1, -1, -1, 1, 1, 1, 1, 0, 1, 1, -1, 1, -1, 1]
WORD = {1: "A", 0: "same", -1: "B"}
SET = r"M=\s*([\d.]+) kg\s+D=\s*([\d.]+) N s/m"
LINE = re.compile(rf"\]\s+(\d+)/15\s+A {SET} \| B {SET}( \(re-test\))? -> (A better|same|B better)\s+best {SET}")


def test_the_terminal_the_session_and_the_profile_agree_at_every_comparison(make_stack, make_bus, tmp_path,
                                                                             path_file):
    stand = path_file([{"pause": 600.0}])
    stack = make_stack(SERVICES, sensor_bridge={"person": {"path": stand}},
                       optimizer={"data_dir": str(tmp_path / "data"), "trial_s": 0.6, "settle_s": 0.0,
                                  "min_trial_s": MIN_TRIAL_S})
    bus = make_bus(stack)
    answers = tmp_path / "answers.txt"
    answers.write_text("\n".join(WORD[a] for a in ANSWERS) + "\n")
    env = dict(os.environ, WANDER_OPTIMIZER__TRIAL_S="0.6", WANDER_OPTIMIZER__SETTLE_S="0",
               WANDER_OPTIMIZER__MIN_TRIAL_S=str(MIN_TRIAL_S))
    r = subprocess.run([sys.executable, "-m", "wander.consoles.cli", "tune", "--subject", "trust", "--mass", "70",
                        "--no-prior", "--answers", str(answers), "--connect", stack.endpoint],
                       capture_output=True, text=True, timeout=300, env=env)
    assert r.returncode == 0, r.stdout + r.stderr
    lines = r.stdout.splitlines()
    rows = []
    for n, line in enumerate(lines):
        m = LINE.search(line)
        if m:
            g = [float(x) if x and x[0].isdigit() else x for x in m.groups()]
            doubt = lines[n + 1].strip() if n + 1 < len(lines) and "the optimizer doubts" in lines[n + 1] else None
            rows.append({"k": int(g[0]), "a": (g[1], g[2]), "b": (g[3], g[4]), "answer": g[6],
                         "best": (g[7], g[8]), "doubt": doubt})
    assert [row["k"] for row in rows] == list(range(1, 16)), r.stdout
    st = request(bus.session, bus.keys.session_status, None, SessionState)
    doubted = 0
    for i, row in enumerate(rows):
        preferred = row["b"] if row["answer"] == "B better" else row["a"]
        if row["best"] != preferred:
            doubted += 1
            assert row["doubt"] and f"doubts answer {row['k']}" in row["doubt"], row  # never without a reason
        if i + 1 < len(rows):
            assert rows[i + 1]["a"] == row["best"], (row, rows[i + 1])  # A is the best shown before it
        e = st.answers[i]
        assert (round(e.best.M, 2), round(e.best.D, 2)) == row["best"]  # the session's own record says the same
        assert (e.doubt is not None) == (row["doubt"] is not None)
    assert doubted >= 1, "these answers were chosen to make the optimizer doubt one"
    result = re.search(r"personalised parameters for trust: M = ([\d.]+) kg, D = ([\d.]+) N s/m", r.stdout)
    assert result and (float(result[1]), float(result[2])) == rows[-1]["best"]
    profiles = request(bus.session, bus.keys.profiles_list, None, ProfileList)
    p = next(p for p in profiles.profiles if p.subject == "trust")
    assert (round(p.params.M, 2), round(p.params.D, 2)) == rows[-1]["best"]
    assert (round(st.a.M, 2), round(st.a.D, 2)) == rows[-1]["best"]
