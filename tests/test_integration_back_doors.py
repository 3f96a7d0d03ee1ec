"""Issue 32's reproductions, each as an attacker or a careless user would
do it, against real processes over Zenoh: a viewer's password on the
robot's loopback, a replay that a robot starts under, secrets in a
recording, a page's e-stop burst, a subject that is a path, a rebound DNS
name. Each failed on the code before the issue."""

from __future__ import annotations

import asyncio
import json
import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import aiohttp
import pytest
import zenoh

from wander.bus.errors import RequestRejected
from wander.bus.contract import REPLAYED, Keys
from wander.bus.messages import (AdmittanceParams, EStopRelease, ParamsRequest, RecordStart, RecordStatus,
                                 SafetyState, VelocityCommand)
from wander.bus.session import Unreachable, open_session, request, wait_alive
from wander.config import ZenohConfig, load_config
from wander.consoles.robot import release_estop
from wander.processes import spawn_service, start_router, stop_processes, with_zenoh
from wander.recorder.mcap_log import McapLog

pytestmark = pytest.mark.integration

CLI = [sys.executable, "-m", "wander.consoles.cli"]
MARKER = 4242.25
USERS = {"robot": "robot-pw-3f9", "lab": "lab-pw-7c1", "viewer": "viewer-pw-2d8", "replayer": "replay-pw-5e0"}


# ---- 1. loopback is not a role ------------------------------------------------------------------------------

@pytest.fixture
def secured_router(tmp_path):
    from wander.consoles.certs import make_certs

    certs = tmp_path / "certs"
    make_certs(certs, [], ["lab", "viewer"])
    users = tmp_path / "users.txt"
    users.write_text("".join(f"{u}:{p}\n" for u, p in USERS.items()))
    users.chmod(0o600)
    base = load_config(env={}, overrides={"admittance": {"tare_on_start": False}})
    router = base.model_copy(deep=True)
    router.zenoh = router.zenoh.model_validate({
        "mode": "router", "listen": ["tcp/127.0.0.1:0", "tls/localhost:0"],
        "tls": {"root_ca": str(certs / "ca.pem"), "cert": str(certs / "robot.pem"), "key": str(certs / "robot.key")},
        "security": {"enabled": True, "control": ["lab"], "telemetry": ["viewer"], "robot": ["robot"],
                     "replay": ["replayer"], "users_file": str(users)}})
    log = open(tmp_path / "robot.log", "w")
    proc, (inner, _outer) = start_router(router, log)
    procs = [proc]
    robot_side = with_zenoh(base, mode="client", connect=[inner], listen=[], user="robot", password=USERS["robot"])
    procs.append(spawn_service("admittance", robot_side, log))
    inside = open_session(robot_side.zenoh)
    keys = Keys(base.robot_id)
    wait_alive(inside, keys.alive(), {"admittance"})

    def on_loopback(user: str) -> zenoh.Session:
        return open_session(ZenohConfig(mode="client", connect=[inner], user=user, password=USERS[user]))

    yield inside, keys, on_loopback
    inside.close()
    stop_processes(procs)
    log.close()


def _marked_on(inside: zenoh.Session, exprs: list[str]) -> tuple[list, list]:
    got: list[str] = []
    subs = [inside.declare_subscriber(e, lambda s: got.append(str(s.key_expr))
                                      if str(MARKER).encode() in s.payload.to_bytes() else None) for e in exprs]
    return got, subs


def test_every_lab_identity_on_loopback_is_held_to_its_role(secured_router):
    inside, keys, on_loopback = secured_router
    robot_only = [keys.cmd_vel, keys.params, keys.safety, keys.estop_released, keys.wrench, keys.odom]
    got, subs = _marked_on(inside, robot_only + ["wander/replay/**"])
    try:
        request(inside, keys.params_set, ParamsRequest(M=60, D=90), AdmittanceParams)
        outcomes = {}
        for who in ("viewer", "replayer", "lab"):
            s = on_loopback(who)
            try:
                time.sleep(0.3)  # its routes
                for k in robot_only:
                    for _ in range(20):
                        s.put(k, json.dumps({"stamp": MARKER, "who": who}).encode())
                if who == "replayer":  # its own namespace it may write
                    for _ in range(20):
                        s.put("wander/replay/sensor/wrench", json.dumps({"stamp": MARKER}).encode())
                row = {}
                for name, key, payload, model in [
                        ("params_set", keys.params_set, ParamsRequest(M=10, D=40), AdmittanceParams),
                        ("estop_release", keys.estop_release, EStopRelease(source=who), SafetyState),
                        ("safety_get", keys.safety_get, None, SafetyState)]:
                    time.sleep(0.25)
                    try:
                        request(s, key, payload, model, timeout_s=1.5)
                        row[name] = "ok"
                    except (Unreachable, RequestRejected) as exc:
                        row[name] = type(exc).__name__
                outcomes[who] = row
            finally:
                s.close()
        time.sleep(0.5)
    finally:
        for sub in subs:
            sub.undeclare()
    print("\nloopback:", json.dumps(outcomes))
    # the viewer: reads, never acts (before issue 32: the robot, everything OK)
    assert outcomes["viewer"]["safety_get"] == "ok"
    assert outcomes["viewer"]["params_set"] != "ok" and outcomes["viewer"]["estop_release"] != "ok"
    # the replay identity: nothing of a live robot's
    assert set(outcomes["replayer"].values()) == {"Unreachable"}
    # the operator: as from the lab
    assert outcomes["lab"]["params_set"] == outcomes["lab"]["estop_release"] == "ok"
    # of all the marked writes only the replayer's on its own namespace reached anyone
    assert set(got) == {"wander/replay/sensor/wrench"}, sorted(set(got))
    p = request(inside, keys.params_get, None, AdmittanceParams)
    assert (p.M, p.D) == (10, 40)  # the operator's, not the viewer's or the replayer's (they sent the same)


# ---- 2. replays never reach a live robot ---------------------------------------------------------------------

def _recording(folder: Path, seconds: float = 3.0) -> Path:
    """A recording of a robot driving forward: commands, its release
    announcement and parameters, the keys a replay must never republish."""
    log = McapLog(folder, "drive", "wander/wander1", {})
    t0 = time.time_ns()
    for i in range(int(seconds * 100)):
        t = t0 + i * 10_000_000
        log.write("wander/wander1/admittance/cmd_vel",
                  VelocityCommand(stamp=t * 1e-9, seq=i + 1, vx=0.4, vy=0.0, wz=0.0).to_bytes(), t)
        log.write("wander/wander1/sensor/wrench", json.dumps(
            {"stamp": t * 1e-9, "seq": i + 1, "force": {"x": 20.0, "y": 0.0, "z": 0.0},
             "torque": {"x": 0.0, "y": 0.0, "z": 0.0}}).encode(), t)
        if i % 50 == 0:
            log.write("wander/wander1/estop/released", json.dumps({"stamp": t * 1e-9, "source": "rec"}).encode(), t)
            log.write("wander/wander1/admittance/params", json.dumps({"stamp": t * 1e-9, "M": 10, "D": 40}).encode(), t)
    log.close()
    return log.files[0]


def _odom_x(session, keys, seconds: float) -> float:
    xs = [0.0]
    sub = session.declare_subscriber(keys.odom, lambda s: xs.append(abs(json.loads(s.payload.to_bytes())["x"])))
    time.sleep(seconds)
    sub.undeclare()
    return max(xs)


def test_a_replay_under_a_live_robots_id_is_refused_before_it_sends(make_stack, tmp_path):
    """The reproduction: replay --loop --robot-id rt9, then a base bridge
    under rt9 4 s later (before issue 32 it took 1,280 replayed commands)."""
    stack = make_stack(())
    rec = _recording(tmp_path / "rec")
    replay = subprocess.Popen(CLI + ["replay", str(rec), "--loop", "--robot-id", "rt9", "--connect", stack.endpoint],
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    time.sleep(4.0)
    cfg = with_zenoh(stack.peer_config(), mode="client", listen=[]).model_copy(update={"robot_id": "rt9"})
    log = open(tmp_path / "rt9.log", "w")
    base = spawn_service("base_bridge", cfg, log)
    session = open_session(stack.peer_config().zenoh)
    try:
        wait_alive(session, Keys("rt9").alive(), ["base_bridge"], timeout_s=30.0)
        moved = _odom_x(session, Keys("rt9"), 3.0)
    finally:
        session.close()
        if replay.poll() is None:
            replay.terminate()
        out, err = replay.communicate(timeout=20)
        stop_processes([base])
        log.close()
    print(f"\nreplay onto rt9: exit {replay.returncode}: {err.strip()[:300]}; base moved {moved:.3f} m")
    assert replay.returncode == 2 and "replay id" in err, (out, err)
    assert moved < 0.01


def test_no_control_loop_service_starts_under_a_replay_id(tmp_path):
    env = dict(os.environ, WANDER_ROBOT_ID="replay-2")
    for name in ("base_bridge", "admittance", "sensor_bridge"):
        r = subprocess.run(CLI + ["run", name, "--robot-id", "replay-2"], capture_output=True, text=True, timeout=60,
                           env=env, cwd=tmp_path)
        assert r.returncode == 2 and "refuses to start under robot id 'replay-2'" in r.stderr, (name, r.stderr[-500:])


def test_a_replay_publishes_telemetry_only_and_stops_when_a_robot_appears(make_stack, tmp_path):
    stack = make_stack(())
    rec = _recording(tmp_path / "rec")
    session = open_session(stack.peer_config().zenoh)
    heard: set[str] = set()
    lock = threading.Lock()

    def on(s):
        with lock:
            heard.add(str(s.key_expr).removeprefix("wander/replay/"))

    sub = session.declare_subscriber("wander/replay/**", on)
    replay = subprocess.Popen(CLI + ["replay", str(rec), "--loop", "--connect", stack.endpoint],
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline and "sensor/wrench" not in heard:
            time.sleep(0.1)
        time.sleep(1.0)
        # a robot's controller appears under the replay's id mid-replay (its token is all it takes)
        token = session.liveliness().declare_token(Keys("replay").alive("admittance"))
        t0 = time.monotonic()
        out, err = replay.communicate(timeout=20)
        took = time.monotonic() - t0
        token.undeclare()
    finally:
        if replay.poll() is None:
            replay.kill()
        sub.undeclare()
        session.close()
    print(f"\nreplay heard: {sorted(heard)}; stopped {took:.2f} s after a controller appeared: {err.strip()}")
    allowed = {getattr(Keys, n).suffix for n in REPLAYED}
    assert "sensor/wrench" in heard and heard <= allowed, heard
    assert replay.returncode == 1 and "stopped after" in err and "admittance alive" in err, (out, err)
    assert took < 5.0


# ---- 3. no secrets in data -----------------------------------------------------------------------------------

def test_no_secret_of_the_configuration_reaches_a_recording_an_export_or_a_log(tmp_path):
    users = tmp_path / "users.txt"
    users.write_text(f"lab1:{USERS['lab']}\n")
    users.chmod(0o600)
    token = "console-secret-token-9a7"
    cfg = load_config(env={}, overrides={
        "recorder": {"folder": str(tmp_path / "rec"), "autostart": False},
        "console": {"port": 0, "token": token},
        "admittance": {"tare_on_start": False}})
    router_cfg = with_zenoh(cfg, mode="router", listen=["tcp/127.0.0.1:0"]).model_copy(deep=True)
    router_cfg.zenoh.security.users_file = str(users)
    log_path = tmp_path / "session.log"
    log = open(log_path, "w")
    proc, (inner,) = start_router(router_cfg, log)
    procs = [proc]
    lab = with_zenoh(cfg, mode="client", connect=[inner], listen=[], user="lab1", password=USERS["lab"])
    for name in ("base_bridge", "admittance", "sensor_bridge", "recorder", "console"):
        procs.append(spawn_service(name, lab, log))
    session = open_session(lab.zenoh)
    keys = Keys(cfg.robot_id)
    try:
        wait_alive(session, keys.alive(), {"recorder", "console", "admittance"}, timeout_s=45.0)
        request(session, keys.record_start, RecordStart(name="secret-check"), RecordStatus)
        time.sleep(2.0)
        st = request(session, keys.record_stop, None, RecordStatus)
        status = subprocess.run(CLI + ["status", "--connect", inner, "--set", "zenoh.user=lab1",
                                       "--set", f"zenoh.password={USERS['lab']}"], capture_output=True, text=True,
                                timeout=60)
    finally:
        session.close()
        stop_processes(procs)
        log.close()
    export = tmp_path / "export"
    r = subprocess.run(CLI + ["export", st.files[0], "--csv", str(export)], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    places = {"recording": Path(st.files[0]).read_bytes(), "log": log_path.read_bytes(),
              "status": (status.stdout + status.stderr).encode()}
    places.update({f"export/{f.name}": f.read_bytes() for f in export.iterdir()})
    assert b"<redacted>" in places["recording"]
    for secret in (USERS["lab"], token):
        leaked = [where for where, data in places.items() if secret.encode() in data]
        assert not leaked, f"{secret!r} in {leaked}"


def test_a_readable_file_with_a_password_is_named_with_the_fix(tmp_path):
    cfg = tmp_path / "lab1.toml"
    cfg.write_text('[zenoh]\nuser = "lab1"\npassword = "pw"\n')
    cfg.chmod(0o644)
    r = subprocess.run(CLI + ["status", "--config", str(cfg), "--connect", "tcp/127.0.0.1:9"],
                       capture_output=True, text=True, timeout=60)
    assert f"chmod 600 {cfg}" in r.stderr, r.stderr
    cfg.chmod(0o600)
    r = subprocess.run(CLI + ["status", "--config", str(cfg), "--connect", "tcp/127.0.0.1:9"],
                       capture_output=True, text=True, timeout=60)
    assert "chmod 600" not in r.stderr, r.stderr


# ---- 4, 5, 6. the browser console --------------------------------------------------------------------------

@pytest.fixture
def console_stack(make_stack, tmp_path):
    stack = make_stack(("base_bridge", "admittance", "sensor_bridge", "console"),
                       console={"port": 0, "token": "operator-token-1"},
                       optimizer={"data_dir": str(tmp_path / "data")}, admittance={"tare_on_start": False})
    session = open_session(stack.peer_config().zenoh)
    wait_alive(session, Keys(stack.cfg.robot_id).alive(), stack.services, timeout_s=45.0)
    port = stack.ready("console")["port"]
    yield stack, session, port
    session.close()


def _rss_kb(pid: int) -> int:
    for line in open(f"/proc/{pid}/status"):
        if line.startswith("VmRSS:"):
            return int(line.split()[1])
    raise AssertionError("no VmRSS")


async def _burst(port: int, n: int, host: str | None = None) -> tuple[float, float]:
    """When the last message was sent, and when the socket was closed: the
    close waits until the console has read the whole burst."""
    async with aiohttp.ClientSession() as http:
        async with http.ws_connect(f"http://127.0.0.1:{port}/ws") as ws:
            await ws.receive(timeout=10)  # hello
            for i in range(n):
                await ws.send_str(json.dumps({"op": "estop", "id": i}))
            sent = time.monotonic()
    return sent, time.monotonic()


def test_a_viewer_pages_estop_burst_latches_once_and_an_operator_release_is_confirmed_within_1_s(console_stack):
    stack, session, port = console_stack
    keys = Keys(stack.cfg.robot_id)
    console_pid = stack.procs["console"].pid
    latched_events: list[float] = []
    last = {"latched": None}

    def on_safety(s):
        st = SafetyState.from_bytes(s.payload.to_bytes())
        if st.estop_latched and last["latched"] is False:
            latched_events.append(time.monotonic())
        last["latched"] = st.estop_latched

    release_estop(session, keys, "test", "before")
    sub = session.declare_subscriber(keys.safety, on_safety)
    time.sleep(1.5)
    rss_before = _rss_kb(console_pid)
    status_failures, stop = [], threading.Event()

    def status_throughout():
        while not stop.is_set():
            try:
                request(session, keys.safety_get, None, SafetyState, timeout_s=1.0)
            except (Unreachable, RequestRejected) as exc:
                status_failures.append(repr(exc))
            time.sleep(0.2)

    poller = threading.Thread(target=status_throughout)
    poller.start()
    result: dict = {}
    burst = threading.Thread(target=lambda: result.update(r=asyncio.run(_burst(port, 20_000))))
    burst.start()
    burst.join(120)
    assert not burst.is_alive() and "r" in result, "the burst was not sent and closed in 120 s"
    sent, ended = result["r"]  # ended: the console has read the whole burst (the close waited for it)
    # The operator releases once the burst is read, and the release is timed from the press. Timed
    # from the last send, it once included 1.1 s of the socket's close and of this thread waking on a
    # loaded machine, while the release itself took 0.01 s.
    released = release_estop(session, keys, "operator", "after the burst", deadline_s=1.0)
    took, after = released.waited_s, time.monotonic() - ended
    time.sleep(3.0)
    stop.set()
    poller.join()
    sub.undeclare()
    still_released = request(session, keys.safety_get, None, SafetyState)
    time.sleep(2.0)
    rss_after = _rss_kb(console_pid)
    print(f"\nburst: latched {len(latched_events)} time(s); the console read it {ended - sent:.2f} s after the "
          f"last send; release {released.describe()} ({after:.2f} s after it was read); status failures {len(status_failures)}; console RSS "
          f"{rss_before} -> {rss_after} kB")
    assert released.ok and took <= 1.0, released.describe()  # the target: confirmed within 1 s
    assert len(latched_events) == 1, latched_events
    assert not still_released.estop_latched, "an e-stop of the burst engaged again after the release"
    assert status_failures == []
    assert rss_after <= 1.2 * rss_before


async def _ws_replies(port: int, messages: list[str], path: str = "/ws?token=operator-token-1") -> list[dict]:
    out = []
    async with aiohttp.ClientSession() as http:
        async with http.ws_connect(f"http://127.0.0.1:{port}{path}") as ws:
            await ws.receive(timeout=10)
            for raw in messages:
                await ws.send_str(raw)
                while True:
                    m = await ws.receive(timeout=15)
                    doc = json.loads(m.data)
                    if doc.get("t") == "reply":
                        out.append(doc)
                        break
    return out


def test_a_subject_that_is_a_path_is_refused_with_the_rule_everywhere(console_stack, tmp_path):
    stack, _, port = console_stack
    bad = ["../../../../../../x/PWNED", "a/b", "..", ".hidden", "nul\x00byte", "x" * 65]
    replies = asyncio.run(_ws_replies(port, [json.dumps({"op": "protocol_start", "subject": s, "mass": 70,
                                                          "height": 1.75, "pbo": [30, 80]}) for s in bad]
                                      + [json.dumps({"op": "params_set", "params": {"M": 30, "D": 80}})]))
    for subject, reply in zip(bad, replies):
        assert not reply["ok"] and "letters, digits" in reply["text"], (subject, reply)
    assert replies[-1]["ok"], "the console still works after them"
    assert not list(Path("/").glob("x/PWNED*")) and not list(tmp_path.rglob("PWNED*"))
    for args in (["protocol", "--subject", "../x", "--mass", "70", "--height", "1.7"],
                 ["tune", "--subject", "a/../b", "--mass", "70", "--height", "1.7"],
                 ["profiles", "--apply", "..\x01"]):
        r = subprocess.run(CLI + args + ["--connect", stack.endpoint], capture_output=True, text=True, timeout=60)
        assert r.returncode == 2 and "starting with a letter or a digit" in r.stderr, (args, r.stderr)


def test_a_rebound_host_a_frame_and_malformed_messages_are_refused(console_stack):
    stack, _, port = console_stack

    async def go():
        async with aiohttp.ClientSession() as http:
            # DNS rebinding: the page's own origin and Host, both the attacker's name
            evil = {"Host": f"evil.example:{port}", "Origin": f"http://evil.example:{port}"}
            r = await http.get(f"http://127.0.0.1:{port}/", headers=evil)
            page = await http.get(f"http://127.0.0.1:{port}/")
            try:
                await http.ws_connect(f"http://127.0.0.1:{port}/ws", headers=evil)
                ws_refused = False
            except aiohttp.WSServerHandshakeError:
                ws_refused = True
            first = await http.get(f"http://127.0.0.1:{port}/?token=operator-token-1", allow_redirects=False)
            return r.status, ws_refused, dict(page.headers), first.status, first.headers.get("Location"), \
                first.headers.get("Set-Cookie", "")

    status, ws_refused, headers, first, location, cookie = asyncio.run(go())
    assert status == 421 and ws_refused
    assert headers["X-Frame-Options"] == "DENY" and "frame-ancestors 'none'" in headers["Content-Security-Policy"]
    assert first == 303 and location == "/" and "HttpOnly" in cookie and "SameSite=Strict" in cookie
    malformed = ['{"op": ["estop"]}', "[1, 2]", "not json", '{"op": "answer", "answer": ["A"], "k": 1}',
                 '{"op": "params_set", "params": {"M": true, "D": 80}}', '{"op": "params_set", "params": {"M": 30, '
                 '"D": 80, "eta": true}}', '{"op": "estop", "id": {"x": 1}}', "[" * 30_000 + "]" * 30_000]
    replies = asyncio.run(_ws_replies(port, malformed))
    assert all(not r["ok"] and "\n" not in r["text"] and "internal error" not in r["text"] for r in replies), replies
    log = open(stack.output.name).read()
    assert "Traceback" not in log


# ---- what held before issue 32, kept as tests ---------------------------------------------------------------

def _raw_get(port: int, target: str) -> tuple[int, bytes]:
    """An HTTP request with the target exactly as written (a client library
    would normalise the dots away)."""
    import socket

    with socket.create_connection(("127.0.0.1", port), timeout=10) as s:
        s.sendall(f"GET {target} HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nConnection: close\r\n\r\n".encode())
        data = b""
        while chunk := s.recv(65536):
            data += chunk
    status = int(data.split(b" ", 2)[1]) if data.startswith(b"HTTP/") else 0
    return status, data


TRAVERSALS = ["/static/../../../../etc/passwd", "/static/%2e%2e/%2e%2e/%2e%2e/etc/passwd",
              "/static/%252e%252e/%252e%252e/etc/passwd", "/static/..%2f..%2f..%2fetc%2fpasswd",
              "/static/....//....//etc/passwd", "/static/..\\..\\..\\etc\\passwd", "/static//etc/passwd",
              "/static/%2fetc%2fpasswd", "/static/..%00/etc/passwd", "/static/vendor/../../../../etc/passwd",
              "/../../etc/passwd", "/static/.%2e/.%2e/.%2e/etc/passwd", "/static/%c0%ae%c0%ae/%c0%ae%c0%ae/etc/passwd"]


def test_what_held_still_holds_on_the_console(console_stack):
    stack, session, port = console_stack
    for target in TRAVERSALS:
        status, data = _raw_get(port, target)
        assert status in (400, 403, 404) and b"root:" not in data, (target, status, data[:200])

    async def go():
        async with aiohttp.ClientSession(connector=aiohttp.TCPConnector(limit=0)) as http:  # 200 pages at once
            # a wrong token is a viewer: read-only
            async with http.ws_connect(f"http://127.0.0.1:{port}/ws?token=wrong-token-123") as ws:
                hello = json.loads((await ws.receive(timeout=10)).data)
                await ws.send_str(json.dumps({"op": "params_set", "id": 1, "params": {"M": 10, "D": 40}}))
                while (reply := json.loads((await ws.receive(timeout=10)).data)).get("t") != "reply":
                    pass
            # a 50 MB message: the link is closed, the console lives on
            async with http.ws_connect(f"http://127.0.0.1:{port}/ws") as ws:
                await ws.receive(timeout=10)
                try:
                    await ws.send_str("x" * (50 << 20))
                    closed = (await ws.receive(timeout=30)).type in (
                        aiohttp.WSMsgType.CLOSE, aiohttp.WSMsgType.CLOSED, aiohttp.WSMsgType.ERROR)
                except ConnectionError:  # closed by the console while it was being sent
                    closed = True
            # 200 pages open; one more engages the e-stop, confirmed
            pages = [await http.ws_connect(f"http://127.0.0.1:{port}/ws") for _ in range(200)]
            t0 = time.monotonic()
            async with http.ws_connect(f"http://127.0.0.1:{port}/ws") as ws:
                await ws.receive(timeout=10)
                await ws.send_str(json.dumps({"op": "estop", "id": 7}))
                while (estop := json.loads((await ws.receive(timeout=10)).data)).get("t") != "reply":
                    pass
            took = time.monotonic() - t0
            for p in pages:
                await p.close()
            alive = (await http.get(f"http://127.0.0.1:{port}/")).status
            return hello["role"], reply, closed, estop, took, alive

    role, reply, closed, estop, took, alive = asyncio.run(go())
    print(f"\nheld: wrong token -> {role}, refused: {reply['text']}; 50 MB closed: {closed}; e-stop with 200 pages "
          f"open: {estop['text']} ({took:.2f} s)")
    assert role == "viewer" and not reply["ok"] and "read-only" in reply["text"]
    assert closed and alive == 200
    assert estop["ok"] and "confirmed by admittance and base_bridge" in estop["text"]
    latched = request(session, Keys(stack.cfg.robot_id).safety_get, None, SafetyState)
    assert latched.estop_latched


def test_a_robot_services_own_listener_admits_the_robot_identity_alone(tmp_path):
    """The services are peers of the router with listeners of their own (they
    talk directly), which no access control guards: another identity's
    password must not open a link to one on the robot PC."""
    import re

    from wander.consoles.certs import make_certs
    from wander.processes import LocalStack

    certs = tmp_path / "certs"
    make_certs(certs, [], ["lab"])
    users = tmp_path / "users.txt"
    users.write_text("".join(f"{u}:{p}\n" for u, p in USERS.items()))
    users.chmod(0o600)
    cfg = load_config(env={}, overrides={"admittance": {"tare_on_start": False}, "zenoh": {
        "user": "robot", "password": USERS["robot"],
        "tls": {"root_ca": str(certs / "ca.pem"), "cert": str(certs / "robot.pem"), "key": str(certs / "robot.key")},
        "security": {"enabled": True, "control": ["lab"], "telemetry": ["viewer"], "robot": ["robot"],
                     "users_file": str(users)}}})
    log = open(tmp_path / "stack.log", "w")
    stack = LocalStack(cfg, 0, ("admittance",), output=log, router_listen=["tcp/127.0.0.1:0", "tls/localhost:0"])
    try:
        stack.start()
        stack.ready("admittance", 45.0)
        pid = stack.procs["admittance"].pid
        ss = subprocess.run(["ss", "-ltnpH"], capture_output=True, text=True).stdout
        ports = [int(m.group(1)) for line in ss.splitlines() if f"pid={pid}," in line
                 for m in [re.search(r"127\.0\.0\.1:(\d+)", line)] if m]
        assert ports, ss
        own = f"tcp/127.0.0.1:{ports[0]}"
        for who in ("viewer", "lab"):
            with pytest.raises(zenoh.ZError):
                open_session(ZenohConfig(mode="client", connect=[own], user=who, password=USERS[who])).close()
        open_session(ZenohConfig(mode="client", connect=[own], user="robot", password=USERS["robot"])).close()
    finally:
        stack.stop()
        log.close()
