"""Tuning sessions over real Zenoh: resume after kill -9, the scripted
console end to end, refusals from the robot."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import pytest

from wander.bus.errors import RequestRejected
from wander.bus.messages import Answer, EStop, ProfileList, SessionState
from wander.consoles.tuning import TuningConsole
from wander.bus.session import request

pytestmark = pytest.mark.integration

SERVICES = ("base_bridge", "admittance", "sensor_bridge", "optimizer")


def tuning_stack(make_stack, tmp_path, path_file):
    stand = path_file([{"pause": 600.0}])
    return make_stack(SERVICES, sensor_bridge={"person": {"path": stand}},
                      optimizer={"data_dir": str(tmp_path / "data"), "trial_s": 0.6, "settle_s": 0.0,
                                 "min_trial_s": MIN_TRIAL_S})


MIN_TRIAL_S = 0.3


def walk(console, which):
    """A set on the robot for the minimum trial time."""
    st = console.apply(which)
    time.sleep(MIN_TRIAL_S + 0.05)
    return st


def cost(p):
    return ((p.M - 70) / 90) ** 2 + ((p.D - 60) / 160) ** 2


def test_optimizer_killed_mid_session_resumes_with_every_answer(make_stack, make_bus, tmp_path, path_file):
    stack = tuning_stack(make_stack, tmp_path, path_file)
    bus = make_bus(stack)
    console = TuningConsole(bus.session, bus.keys, stack.cfg, out=lambda s: None)
    st = console.start("s07", 64.0, 1.72, 10, 0, False)
    sent = []
    for _ in range(5):
        walk(console, "A")
        st = walk(console, "B")
        pi = -1 if cost(st.b) < cost(st.a) else 1
        ans = Answer(answer_id=f"ans-{st.iteration + 1}", iteration=st.iteration + 1, pi=pi)
        st = request(bus.session, bus.keys.session_answer, ans, SessionState)
        sent.append(ans)
    before = st
    stack.procs["optimizer"].send_signal(signal.SIGKILL)
    stack.procs["optimizer"].wait()
    stack.restart("optimizer")
    bus.wait_alive(["optimizer"])
    after = console.status()
    assert after.session_id == before.session_id and after.iteration == 5
    assert [a.answer_id for a in after.answers] == [a.answer_id for a in sent]
    assert after.a == before.a and after.b == before.b  # the same candidate is proposed again
    # the last answer retried (its reply was "lost"): not applied twice
    again = request(bus.session, bus.keys.session_answer, sent[-1], SessionState)
    assert again.iteration == 5
    print(f"\noptimizer killed and restarted: {after.iteration} of {len(sent)} answers kept, none applied twice")
    while st.iteration < st.max_comparisons:
        walk(console, "A")
        st = console.answer(walk(console, "B"), 1)
    st = console.finish()
    assert st.finished
    profiles = request(bus.session, bus.keys.profiles_list, None, ProfileList)
    assert [p.subject for p in profiles.profiles] == ["s07"]
    assert profiles.profiles[0].params.M == pytest.approx(st.a.M)


def test_the_robot_refusing_is_shown_plainly(make_stack, make_bus, tmp_path, path_file):
    stack = tuning_stack(make_stack, tmp_path, path_file)
    bus = make_bus(stack)
    console = TuningConsole(bus.session, bus.keys, stack.cfg, out=lambda s: None)
    console.start("s08", 70.0, 1.8, 6, 0, False)
    pub = bus.publisher(bus.keys.estop)
    pub.put(EStop(stamp=time.time(), source="test", reason="refusal").to_bytes())
    time.sleep(0.3)
    with pytest.raises(RequestRejected, match="the robot refused: the e-stop is engaged"):
        console.apply("B")
    st = console.status()
    assert st.active is None  # nothing recorded as applied


def test_scripted_console_runs_a_whole_session(make_stack, make_bus, tmp_path, path_file):
    stack = tuning_stack(make_stack, tmp_path, path_file)
    bus = make_bus(stack)
    answers = tmp_path / "answers.txt"
    answers.write_text("# one per comparison\nB\nA\nsame\nB\nA\n")
    png = tmp_path / "surrogate.png"
    env = dict(os.environ, WANDER_OPTIMIZER__TRIAL_S="0.6", WANDER_OPTIMIZER__SETTLE_S="0",
               WANDER_OPTIMIZER__MIN_TRIAL_S=str(MIN_TRIAL_S))
    r = subprocess.run([sys.executable, "-m", "wander.consoles.cli", "tune", "--subject", "s09", "--mass", "58",
                        "--max-evals", "6", "--answers", str(answers), "--png", str(png), "--connect", stack.endpoint],
                       capture_output=True, text=True, timeout=120, env=env)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "personalised parameters for s09" in r.stdout and str(png) in r.stdout
    assert png.exists() and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    st = console_status(bus)
    assert st.finished and [a.pi for a in st.answers] == [-1, 1, 0, -1, 1]


def console_status(bus) -> SessionState:
    return request(bus.session, bus.keys.session_status, None, SessionState)
