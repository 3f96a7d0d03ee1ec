"""The evaluation protocol on the live stack over Zenoh, then the report from its files."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

pytestmark = pytest.mark.integration

SERVICES = ("base_bridge", "admittance", "sensor_bridge", "recorder")


def test_protocol_for_two_subjects_then_the_report(make_stack, make_bus, tmp_path):
    data = tmp_path / "data"
    stack = make_stack(SERVICES, recorder={"folder": str(tmp_path / "rec"), "autostart": False},
                       sensor_bridge={"person": {"path": "forward_back"}})
    make_bus(stack)
    script = tmp_path / "script.json"
    tlx = {c: {k: v for k, v in zip(["mental", "physical", "temporal", "performance", "effort", "frustration"],
                                     [10 + i, 20 + i, 30, 40, 50 - i, 60])} for i, c in enumerate(["LT1", "LT2", "PBO"])}
    script.write_text(json.dumps({"trial_s": 1.5, "tlx": tlx}))
    env = dict(os.environ, WANDER_OPTIMIZER__DATA_DIR=str(data))
    for subject, mass in (("p01", 70), ("p02", 55)):
        r = subprocess.run([sys.executable, "-m", "wander.consoles.cli", "protocol", "--subject", subject, "--mass", str(mass),
                            "--height", "1.7", "--pbo", "60", "80", "--script", str(script), "--connect", stack.endpoint],
                           capture_output=True, text=True, timeout=120, env=env)
        assert r.returncode == 0, r.stdout + r.stderr
    files = sorted((data / "protocol").glob("*.json"))
    assert len(files) == 2
    orders = [json.loads(f.read_text())["order"] for f in files]
    assert orders[0] != orders[1]  # counterbalanced: the second subject takes the next order
    rec = json.loads(files[0].read_text())
    assert rec["conditions"]["PBO"]["params"]["M"] == 60.0 and rec["conditions"]["LT1"]["tlx"] == tlx["LT1"]
    assert all(os.path.exists(f) for c in rec["conditions"].values() for f in c["recordings"])
    out = tmp_path / "report"
    r = subprocess.run([sys.executable, "-m", "wander.consoles.cli", "report", str(data / "protocol"), "--out", str(out)],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stdout + r.stderr
    report = (out / "report.md").read_text()
    assert "# Study report" in report and "| p01 | LT1 |" in report and "Wilcoxon" in report
    # a lab report says what it is: participants, dates, files; no simulation wording
    assert "2 participants, run " in report and all(str(f) in report for f in files), report[:800]
    assert "simulated" not in report.lower() and "wall time" not in report
    assert "RuntimeWarning" not in r.stderr, r.stderr
    assert (out / "fig_tlx.png").exists()
