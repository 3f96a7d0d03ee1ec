"""wander replay on the sim stack: 10 s recorded, replayed onto the bus
under the replay robot id, recorded again there; `wander metrics` of the
replay's recording equals the original's within 1 %. And a replay is
refused where a robot runs under the target id."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import pytest

from wander.bus.messages import RecordStart, RecordStatus
from wander.bus.session import open_session, request, wait_alive
from wander.bus.contract import Keys
from wander.consoles.cli import main
from wander.processes import spawn_service, stop_processes, with_zenoh

pytestmark = pytest.mark.integration

SERVICES = ("base_bridge", "admittance", "sensor_bridge", "recorder")
RECORD_S = 10.0
LIVE_WINDOW_S = 25.0  # its start-up, the replay's 10 s and slack on a busy machine
CLI = [sys.executable, "-m", "wander.consoles.cli"]


def _metrics(path: Path, capsys) -> dict:
    capsys.readouterr()
    assert main(["metrics", str(path), "--json"]) == 0
    (row,) = json.loads(capsys.readouterr().out)
    return row


def test_a_replayed_session_has_the_metrics_of_the_original(make_stack, make_bus, tmp_path, capsys):
    # a figure-8 with the heading along it: distance and turning, so E_L, E_A and J_mean all have values
    stack = make_stack(SERVICES, recorder={"folder": str(tmp_path / "original"), "autostart": False},
                       sensor_bridge={"person": {"path": "figure8"}})
    bus = make_bus(stack)
    request(bus.session, bus.keys.record_start, RecordStart(name="session"), RecordStatus)
    time.sleep(RECORD_S)
    st = request(bus.session, bus.keys.record_stop, None, RecordStatus)
    # Telemetry may lose a sample on a busy machine (the recorder counts the
    # gaps); this test is about the replay, which must give what was recorded.
    assert st.dropped <= 0.01 * st.messages, st
    original = Path(st.files[0])
    # the robot's services stop: the replay alone is on the bus (the router stays)
    stop_processes([p for n, p in stack.procs.items() if n != "router"])

    replay_cfg = with_zenoh(stack.peer_config(), mode="client", listen=[]).model_copy(
        update={"robot_id": "replay", "recorder": stack.cfg.recorder.model_copy(
            update={"folder": str(tmp_path / "replayed"), "autostart": False})})
    log = open(tmp_path / "replay-recorder.log", "w")
    recorder = spawn_service("recorder", replay_cfg, log)
    try:
        wait_alive(bus.session, Keys("replay").alive(), ["recorder"], timeout_s=30.0)
        request(bus.session, Keys("replay").record_start, RecordStart(name="replayed"), RecordStatus)
        # wander metrics --live on the replay id, one window spanning the whole replay
        live = subprocess.Popen(CLI + ["metrics", "--live", "--robot-id", "replay", "--seconds", str(LIVE_WINDOW_S),
                                       "--windows", "1", "--json", "--connect", stack.endpoint],
                                stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        time.sleep(3.0)  # its session and subscriptions up before the replay's first sample
        t0 = time.monotonic()
        r = subprocess.run(CLI + ["replay", str(original), "--connect", stack.endpoint], capture_output=True,
                           text=True, timeout=60)
        took = time.monotonic() - t0
        live_out, _ = live.communicate(timeout=LIVE_WINDOW_S + 30)
        assert r.returncode == 0, r.stdout + r.stderr
        assert "onto wander/replay/" in r.stdout
        time.sleep(0.5)
        st2 = request(bus.session, Keys("replay").record_stop, None, RecordStatus)
    finally:
        stop_processes([recorder])
        log.close()
    print(f"\nreplay of {RECORD_S:g} s took {took:.1f} s; {r.stdout.strip().splitlines()[-1]}")
    assert RECORD_S * 0.9 <= took <= RECORD_S + 8.0  # as it ran, not as fast as possible

    a, b = _metrics(original, capsys), _metrics(Path(st2.files[0]), capsys)
    print("original:", {k: a[k] for k in ("E_L", "E_A", "J_mean", "distance_m")})
    print("replayed:", {k: b[k] for k in ("E_L", "E_A", "J_mean", "distance_m")})
    assert a["distance_m"] > 0.5, "the simulated person walked"
    assert a["E_A"] is not None and a["angle_rad"] > 0.5, "and turned"
    assert live.returncode == 0, live_out
    c = json.loads(live_out.strip().splitlines()[-1])
    print("live:    ", {k: c[k] for k in ("E_L", "E_A", "J_mean", "distance_m")})
    for k in ("E_L", "E_A", "J_mean", "distance_m", "angle_rad"):
        if a[k] is None:
            assert b[k] is None and c[k] is None, k
            continue
        assert b[k] == pytest.approx(a[k], rel=0.01), k
        assert c[k] == pytest.approx(a[k], rel=0.01), f"wander metrics --live: {k}"


def test_a_replay_is_refused_under_a_robots_id_and_where_a_controller_is_alive(make_stack, tmp_path):
    stack = make_stack(("admittance",))
    session = open_session(stack.peer_config().zenoh)
    try:
        wait_alive(session, Keys(stack.cfg.robot_id).alive(), ["admittance"])
        from wander.recorder.mcap_log import McapLog

        log = McapLog(tmp_path, "x", "wander/wander1", {})
        log.close()
        # under a live robot's id: refused before anything is sent (no robot may use a replay id)
        r = subprocess.run(CLI + ["replay", str(log.files[0]), "--robot-id", stack.cfg.robot_id, "--connect",
                                  stack.endpoint], capture_output=True, text=True, timeout=30)
        assert r.returncode == 2 and "only under a replay id" in r.stderr, r.stdout + r.stderr
        # under a replay id where a controller's token is alive (a robot misconfigured): refused too
        token = session.liveliness().declare_token(Keys("replay").alive("admittance"))
        try:
            r = subprocess.run(CLI + ["replay", str(log.files[0]), "--connect", stack.endpoint], capture_output=True,
                               text=True, timeout=30)
        finally:
            token.undeclare()
        assert r.returncode == 1 and "refused: admittance alive under robot id 'replay'" in r.stderr, \
            r.stdout + r.stderr
    finally:
        session.close()
