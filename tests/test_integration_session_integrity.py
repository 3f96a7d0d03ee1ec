"""Tuning and protocol sessions with integrity (issue 12), over real
processes: every answer judges the trials that really ran, a restart
resumes on complete windows, the console shows what the controller
confirmed, a session can be left, and the protocol loses no entry. Each test
is written from the issue's reproduction."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

from wander.bus.errors import RequestRejected
from wander.bus.messages import ProfileList, RecordStatus, SessionState
from wander.bus.session import request
from wander.consoles.tuning import TuningConsole
from wander.evaluation.subject.comfort import ComfortModel
from wander.optimizer.session import read_events
from wander.params import LT2

pytestmark = pytest.mark.integration

SUBJECT_STACK = ("base_bridge", "admittance", "sensor_bridge", "optimizer", "simulated_subject")
# Short trials, so that a session of a few comparisons runs in seconds; the
# rules are those of the defaults (a window inside each trial, the minimum
# trial time before an answer).
TRIAL_S, SETTLE_S, MIN_TRIAL_S = 1.5, 0.3, 1.5


def subject_stack(make_stack, tmp_path, name="data"):
    return make_stack(SUBJECT_STACK, sensor_bridge={"person": {"path": "tuning"}},
                      optimizer={"data_dir": str(tmp_path / name), "trial_s": TRIAL_S, "settle_s": SETTLE_S,
                                 "min_trial_s": MIN_TRIAL_S, "answer_timeout_s": 8.0})


def status(bus) -> SessionState:
    return request(bus.session, bus.keys.session_status, None, SessionState)


def assert_judged_on_their_own_trials(st: SessionState) -> None:
    """Every answer: both trials of its own comparison, each run for the
    minimum time, and the answerer's windows inside them."""
    assert [a.iteration for a in st.answers] == list(range(1, len(st.answers) + 1))
    for a in st.answers:
        assert set(a.trials) == {"A", "B"}, f"comparison {a.iteration}: no trial records"
        for w in ("A", "B"):
            t, m = a.trials[w], a.measured[w]
            assert t.iteration == a.iteration - 1, f"comparison {a.iteration}, {w}: a trial of another comparison"
            assert t.discarded is None and t.ended_at is not None and t.ended_at <= a.time
            assert t.ran_s(t.ended_at) >= MIN_TRIAL_S
            assert t.applied_at <= m.t0 < m.t1 <= t.ended_at, f"comparison {a.iteration}, {w}: window outside its trial"
            assert m.t1 - m.t0 >= MIN_TRIAL_S - SETTLE_S - 1e-6 and m.samples > 0, "an empty or cut window"
        assert a.time - a.trials["B"].applied_at >= MIN_TRIAL_S, f"comparison {a.iteration} answered too early"


def test_every_simulated_answer_judges_the_trials_of_its_comparison(make_stack, make_bus, tmp_path):
    """Reproduction 1: answers 0.00-0.07 s after B went on, a comparison answered before its B ran."""
    stack = subject_stack(make_stack, tmp_path)
    bus = make_bus(stack)
    lines: list[str] = []
    console = TuningConsole(bus.session, bus.keys, stack.cfg, out=lines.append)
    st = console.start("sim01", 70.0, 1.75, 5, 0, False)
    st = console.run_scripted(st, None)
    assert st.iteration == 4
    assert_judged_on_their_own_trials(st)
    assert [k for k in range(1, 5) if any(f" {k}/4 " in line for line in lines)] == [1, 2, 3, 4], lines  # every progress line
    first_b = st.answers[0].trials["B"]
    print(f"\n4 answers, each {min(a.time - a.trials['B'].applied_at for a in st.answers):.2f} s or more after its B "
          f"(first B ran {first_b.ran_s(first_b.ended_at):.2f} s)")


def _wait_state(bus, what, predicate, timeout):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            st = status(bus)
        except Exception:  # noqa: BLE001 - the optimizer may be restarting
            st = None
        if st is not None and predicate(st):
            return st
        time.sleep(0.05)
    raise AssertionError(f"timed out after {timeout:g} s waiting for {what}\n{bus.stack_log()}")


def _kill_and_restart(stack, bus, names=("optimizer", "simulated_subject")):
    for n in names:
        stack.procs[n].send_signal(signal.SIGKILL)
    for n in names:
        stack.procs[n].wait()
    for n in names:
        stack.restart(n)
    bus.wait_alive(list(names))


def _session(stack, bus, interrupt: bool) -> SessionState:
    lines: list[str] = []
    console = TuningConsole(bus.session, bus.keys, stack.cfg, out=lines.append)
    st = console.start("sim02", 70.0, 1.75, 6, 3, False)
    result: dict = {}

    def run():
        try:
            result["st"] = console.run_scripted(st, None)
        except Exception as exc:  # noqa: BLE001 - reported by the assertion below
            result["error"] = exc

    worker = threading.Thread(target=run, daemon=True)
    worker.start()
    if interrupt:
        # in the middle of a trial: comparison 2's B has run 0.5 s
        _wait_state(bus, "comparison 2's B trial running", lambda s: s.iteration == 1 and s.trials and
                    s.trials[-1].which == "B" and s.trials[-1].ended_at is None
                    and time.time() - s.trials[-1].applied_at > 0.5, 60.0)
        _kill_and_restart(stack, bus)
        # in the middle of an answer: comparison 4's B window is complete, the answer due
        _wait_state(bus, "comparison 4's B window complete", lambda s: s.iteration == 3 and s.trials and
                    s.trials[-1].which == "B" and s.trials[-1].ended_at is None
                    and time.time() - s.trials[-1].applied_at >= SETTLE_S + TRIAL_S, 90.0)
        _kill_and_restart(stack, bus)
    worker.join(240.0)
    assert not worker.is_alive() and "error" not in result, f"{result.get('error')}\n{bus.stack_log()}"
    st = console.finish()
    return st, lines


def test_a_session_killed_mid_trial_and_mid_answer_finishes_on_complete_windows(make_stack, make_bus, tmp_path):
    """Reproduction 2: after a restart the first comparison was scored on an empty window."""
    stack = subject_stack(make_stack, tmp_path, "clean")
    bus = make_bus(stack)
    clean, _ = _session(stack, bus, interrupt=False)
    stack.stop()
    stack2 = subject_stack(make_stack, tmp_path, "interrupted")
    bus2 = make_bus(stack2)
    st, lines = _session(stack2, bus2, interrupt=True)
    assert st.finished and st.iteration == 5
    assert_judged_on_their_own_trials(st)
    events = read_events(next((tmp_path / "interrupted" / "sessions").glob("*.jsonl")))
    discards = [e for e in events if e["type"] == "trial_discard"]
    assert discards and all(e["reason"] == "the optimizer restarted" for e in discards)
    assert any("discarded" in line or "resumed" in line for line in lines), lines
    # The same seed and subject: the same result within the subject's noise.
    # Both sessions compare the same sets (6 evaluations are the seeded design),
    # and the subject's cost of a set varies from trial to trial with the
    # stretch of path walked: the two results' mean costs (over every window
    # measured of them in both sessions) differ by no more than three times
    # that trial-to-trial spread.
    person = stack.cfg.sensor_bridge.person
    model = ComfortModel(person.mass_kg, person.seed)
    costs: dict[tuple, list[float]] = {}
    for a in clean.answers + st.answers:
        for w, p in (("A", a.a), ("B", a.b)):
            m = a.measured[w]
            costs.setdefault((round(p.M, 6), round(p.D, 6)), []).append(model.cost(m.effort_n, m.jerk, p.M, p.D))
    spread = float(np.sqrt(np.mean([(c - np.mean(cs)) ** 2 for cs in costs.values() if len(cs) > 1 for c in cs])))
    mean_clean = np.mean(costs[(round(clean.a.M, 6), round(clean.a.D, 6))])
    mean_int = np.mean(costs[(round(st.a.M, 6), round(st.a.D, 6))])
    print(f"\nclean M = {clean.a.M:.2f} kg, D = {clean.a.D:.2f} N s/m (cost {mean_clean:.3f}); interrupted twice: "
          f"M = {st.a.M:.2f} kg, D = {st.a.D:.2f} N s/m (cost {mean_int:.3f}); trial-to-trial spread {spread:.3f}; "
          f"{len(discards)} trials discarded")
    assert abs(mean_int - mean_clean) <= 3 * spread


def test_the_console_shows_what_the_controller_confirmed(make_stack, make_bus, tmp_path, path_file):
    """Reproduction 3: a wrong set shown on the robot after an answer and after a controller
    restart; an answer accepted after A alone and after 1.2 s trials."""
    stand = path_file([{"pause": 600.0}])
    # 4 s trials against sleeps of 1.2 s: the requests' own latency on a busy
    # machine (each apply waits for the controller) stays inside the margins.
    stack = make_stack(("base_bridge", "admittance", "sensor_bridge", "optimizer"), sensor_bridge={"person": {"path": stand}},
                       optimizer={"data_dir": str(tmp_path / "data"), "min_trial_s": 4.0})
    bus = make_bus(stack)
    console = TuningConsole(bus.session, bus.keys, stack.cfg, out=lambda s: None)
    st = console.start("s03", 70.0, 1.75, 6, 0, False)
    st = console.apply("A")
    with pytest.raises(RequestRejected, match="set B has not run"):
        console.answer(st, 1)
    time.sleep(1.2)
    st = console.apply("B")
    time.sleep(1.2)
    with pytest.raises(RequestRejected, match=r"set A still needs [0-9.]+ s.*set B still needs [0-9.]+ s"):
        console.answer(st, 1)
    time.sleep(3.0)
    st = console.apply("A")  # A again, for long enough this time
    time.sleep(4.5)
    st = console.answer(console.status(), -1)  # B ran 1.2 s + 3.0 s, A 4.5 s
    assert st.iteration == 1 and st.active is None and st.trials == []
    shown = console._status_line(st)
    assert "on robot: no trial" in shown and f"M={st.answers[0].a.M:6.2f}" in shown, shown  # A of comparison 1 stays on
    # a restarted controller comes up on its own defaults: the trial ends, the console says so
    st = console.apply("B")
    assert st.active == "B"
    ctl = stack.procs["admittance"]
    ctl.send_signal(signal.SIGTERM)
    ctl.wait(10)
    stack.restart("admittance")
    bus.wait_alive(["admittance"])
    st = _wait_state(bus, "the trial ended by the controller's restart", lambda s: s.active is None, 5.0)
    # Ended by the restarted controller's other parameters, or, where its restart took more than
    # the two missed 1 Hz checks (a busy machine), by its silence before that: either way, said.
    reason = st.trials[-1].end_reason
    assert st.trials[-1].ended_at is not None and ("parameters" in reason or "did not answer" in reason), reason
    # after a silence the optimizer learns what runs from its 1 Hz check
    st = _wait_state(bus, "the restarted controller's parameters shown", lambda s: s.on_robot is not None, 5.0)
    assert (st.on_robot.M, st.on_robot.D) == (LT2.M, LT2.D)
    assert "on robot: no trial" in console._status_line(st) and "M= 33.00" in console._status_line(st)


def _tune(stack, env, *args, timeout=120):
    return subprocess.run([sys.executable, "-m", "wander.consoles.cli", "tune", *args, "--connect", stack.endpoint],
                          capture_output=True, text=True, timeout=timeout, env=env)


def test_a_session_can_be_left_and_profiles_keep_their_history(make_stack, make_bus, tmp_path, path_file):
    """Reproduction 4: another subject refused while a session is open; no way out but deleting the log."""
    stand = path_file([{"pause": 600.0}])
    stack = make_stack(("base_bridge", "admittance", "sensor_bridge", "optimizer"), sensor_bridge={"person": {"path": stand}},
                       optimizer={"data_dir": str(tmp_path / "data"), "min_trial_s": 0.5})
    bus = make_bus(stack)
    env = dict(os.environ, WANDER_OPTIMIZER__TRIAL_S="0.6", WANDER_OPTIMIZER__SETTLE_S="0",
               WANDER_OPTIMIZER__MIN_TRIAL_S="0.5")
    one = tmp_path / "one.txt"
    one.write_text("B\n")
    two = tmp_path / "two.txt"
    two.write_text("B\nA\n")
    r = _tune(stack, env, "--subject", "s01", "--max-evals", "3", "--answers", str(one))
    assert r.returncode == 0 and "kept open at comparison 2" in r.stdout and "wander tune --abandon" in r.stdout, r.stdout
    r = _tune(stack, env, "--subject", "s02", "--max-evals", "3", "--answers", str(two))
    assert r.returncode == 1 and "wander tune --abandon" in r.stderr, r.stderr
    r = _tune(stack, env, "--abandon", "--yes")
    assert r.returncode == 0 and "abandoned" in r.stdout and "s01" in r.stdout, r.stdout + r.stderr
    assert status(bus).abandoned
    for n in (1, 2):
        r = _tune(stack, env, "--subject", "s02", "--max-evals", "3", "--answers", str(two), "--png",
                  str(tmp_path / f"s{n}.png"))
        assert r.returncode == 0, r.stdout + r.stderr
        assert "on the robot" in r.stdout and "N s/m" in r.stdout and "kg m^2" in r.stdout, r.stdout
    assert "kept in its history" in r.stdout and "wander profiles --apply s02" in r.stdout, r.stdout
    profiles = request(bus.session, bus.keys.profiles_list, None, ProfileList).profiles
    assert [p.subject for p in profiles] == ["s02"]  # nothing for the abandoned s01
    assert len(profiles[0].history) == 2 and profiles[0].history[-1].session_id == profiles[0].session_id


def _as_from_a_terminal() -> None:
    """Ctrl-C reaches a console started from a terminal. A suite started in
    the background of a script (``make test-loaded &``) ignores SIGINT, its
    children inherit that and Python then installs no KeyboardInterrupt: the
    protocol ran on to its end through the test's Ctrl-C."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def test_protocol_with_the_start_up_recording_and_ctrl_c_keeps_every_entry(make_stack, make_bus, tmp_path):
    """Reproduction 5: 'already recording' right after wander up; Ctrl-C lost the NASA-TLX entered,
    and the recorder kept writing."""
    data = tmp_path / "data"
    stack = make_stack(("base_bridge", "admittance", "sensor_bridge", "recorder"),
                       recorder={"folder": str(tmp_path / "rec")}, sensor_bridge={"person": {"path": "forward_back"}})
    bus = make_bus(stack)
    assert request(bus.session, bus.keys.record_status, None, RecordStatus).recording  # the start-up recording
    tlx = {c: dict(zip(["mental", "physical", "temporal", "performance", "effort", "frustration"], [10, 20, 30, 40, 50, 60]))
           for c in ["LT1", "LT2", "PBO"]}
    script = tmp_path / "script.json"
    # Trials long enough that the Ctrl-C below lands inside the second one
    # even when this process is seconds late to see it start (in a full run
    # of the suite, a 3 s trial once ran out before the Ctrl-C came).
    script.write_text(json.dumps({"trial_s": 8.0, "tlx": tlx}))
    env = dict(os.environ, WANDER_OPTIMIZER__DATA_DIR=str(data))
    proc = subprocess.Popen([sys.executable, "-m", "wander.consoles.cli", "protocol", "--subject", "p01", "--mass", "70",
                             "--height", "1.7", "--pbo", "60", "80", "--script", str(script), "--connect", stack.endpoint],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
                            preexec_fn=_as_from_a_terminal)
    try:
        deadline = time.monotonic() + 60.0
        started = []
        while time.monotonic() < deadline and len(started) < 2:
            logs = list((data / "protocol").glob("*.jsonl")) if (data / "protocol").exists() else []
            started = [e for e in read_events(logs[0]) if e["type"] == "condition_start"] if logs else []
            time.sleep(0.1)
        assert len(started) == 2, "the protocol did not reach its second condition"
        late_s = time.time() - started[1].get("time", time.time())
        proc.send_signal(signal.SIGINT)  # Ctrl-C during the second trial
        out, err = proc.communicate(timeout=20)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, f"Ctrl-C {late_s:.1f} s after the second trial began\n" + out + err
    assert "start-up" in out or "running recording" in out, out
    first = started[0]["condition"]
    assert f"interrupted during {started[1]['condition']}: kept {first}" in out, out
    events = read_events(logs[0])
    assert [e["tlx"] for e in events if e["type"] == "nasa_tlx"] == [tlx[first]]
    assert not request(bus.session, bus.keys.record_status, None, RecordStatus).recording  # stopped with it


def test_a_start_whose_reply_was_lost_is_asked_again_and_gets_its_session(make_stack, make_bus, tmp_path):
    """From the partition test under load: the link dropped after the
    optimizer had started the session but before its reply arrived; the
    console's retry was refused ("still open, 0 of 9 answered") and the
    console gave up. A retry carries the first start's request id."""
    from wander.bus.messages import SessionStart

    stack = make_stack(("optimizer",), optimizer={"data_dir": str(tmp_path / "data")})
    bus = make_bus(stack)
    start = SessionStart(subject="p1", body_mass_kg=70.0, height_m=1.72, max_evals=4, request_id="a1")
    first = request(bus.session, bus.keys.session_start, start, SessionState)
    again = request(bus.session, bus.keys.session_start, start, SessionState)
    assert again.session_id == first.session_id and again.iteration == 0
    with pytest.raises(RequestRejected, match="still open"):  # another console's start is refused
        request(bus.session, bus.keys.session_start, start.model_copy(update={"request_id": "b2"}), SessionState)
    with pytest.raises(RequestRejected, match="still open"):  # and so is one without an id
        request(bus.session, bus.keys.session_start, start.model_copy(update={"request_id": ""}), SessionState)
