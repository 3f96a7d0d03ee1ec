"""A flood from the lab: the robot's secured router (mutual TLS, passwords,
access control, rate and size limits, as docs/deployment.md's security section sets it
up) with the control loop walking the simulated person, and one operator
identity sending as fast as it can on each key it may write. For each key:
the loop's rate and wrench-to-command latency during the flood, and how long
an e-stop from another console (another operator) took to be confirmed by
both latches while the flood went on.

The flood comes from a process of its own (as it would from a workstation):
in the measuring process its Python would delay the measurements."""

from __future__ import annotations

import json
import multiprocessing
import secrets
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
import zenoh

from wander.bus.contract import Keys
from wander.bus.inputs import Fifo, Inputs
from wander.bus.messages import ParamsRequest, VelocityCommand
from wander.bus.session import open_session, wait_alive
from wander.config import SecurityConfig, TlsConfig, WanderConfig, ZenohConfig
from wander.consoles.certs import make_certs
from wander.consoles.robot import engage_estop, release_estop
from wander.evaluation.bench.faults import WALK
from wander.processes import CONTROL_LOOP, LocalStack, robot_tuned, with_zenoh

LAB_FLOOD = "lab flood"  # its name for wander bench faults --only
FLOOD_S = 5.0
FLOOD_HZ = 50_000
LOOP_HZ = 1000.0  # the sensor's rate: one command per wrench
# What an operator may write (wander.bus.security.POLICY): its puts, and the
# parameter change, the one query that acts on the control loop.
TARGETS = (("put", "estop", b'{"engaged": "yes"}'),
           ("put", "session_state", b'{"junk": 1}'),
           ("put", "diag/optimizer", b'{"junk": 1}'),
           ("query", "params_set", ParamsRequest(M=60, D=90).to_bytes()))


def _flood(zconf: str, key: str, kind: str, payload: bytes, seconds: float, rate_hz: float, report) -> None:
    """In its own process: send on ``key`` at up to ``rate_hz`` for ``seconds``."""
    session = zenoh.open(zenoh.Config.from_json5(zconf))
    sent, start = 0, time.monotonic()
    end = start + seconds
    try:
        pub = session.declare_publisher(key, congestion_control=zenoh.CongestionControl.DROP) if kind == "put" else None
        while time.monotonic() < end:
            for _ in range(100):
                if pub is not None:
                    pub.put(payload)
                else:
                    session.get(key, lambda _reply: None, payload=payload, timeout=0.2)
            sent += 100
            ahead = sent / rate_hz - (time.monotonic() - start)
            if ahead > 0:
                time.sleep(ahead)
    finally:
        report.put(sent / (time.monotonic() - start))
        session.close()


def _lab_zenoh(certs: Path, name: str, password: str, endpoint: str) -> ZenohConfig:
    return ZenohConfig(mode="client", connect=[endpoint], user=name, password=password,
                       tls=TlsConfig(root_ca=str(certs / "ca.pem"), cert=str(certs / f"{name}.pem"),
                                     key=str(certs / f"{name}.key")))


def bench_lab_flood(cfg: WanderConfig, seconds: float = FLOOD_S, rate_hz: float = FLOOD_HZ,
                    progress: bool = True) -> dict:
    from wander.bus.session import zenoh_config

    tmp = Path(tempfile.mkdtemp(prefix="wander-flood-"))
    certs = tmp / "certs"
    make_certs(certs, [], ["lab1", "lab2"])
    pw = {n: secrets.token_hex(8) for n in ("robot", "lab1", "lab2")}
    (tmp / "users.txt").write_text("".join(f"{n}:{p}\n" for n, p in pw.items()))
    (tmp / "walk.json").write_text(json.dumps(WALK))
    c = cfg.model_copy(deep=True)
    c.sensor_bridge.person.path = str(tmp / "walk.json")
    # On one computer the lab's TLS link arrives on loopback too: the robot's
    # services are told apart by their username, not the interface.
    c.zenoh = ZenohConfig(user="robot", password=pw["robot"],
                          tls=TlsConfig(root_ca=str(certs / "ca.pem"), cert=str(certs / "robot.pem"),
                                        key=str(certs / "robot.key")),
                          security=SecurityConfig(enabled=True, robot=["robot"], control=["lab1", "lab2"],
                                                  users_file=str(tmp / "users.txt")))
    # The robot profile's real-time settings, as on the robot: the flooder
    # shares this computer's two cores, where a workstation would have its own.
    c = robot_tuned(c)
    # Port 0: the router binds ports the system chooses and says which.
    stack = LocalStack(c, 0, CONTROL_LOOP,
                       router_listen=["tcp/127.0.0.1:0", "tls/localhost:0"],
                       output=open(tmp / "stack.log", "w"))
    keys = Keys(c.robot_id)
    rows = []
    ctx = multiprocessing.get_context("spawn")
    robot = console = None
    try:
        stack.start()
        # Alive as the router knows it: a Zenoh client asks only the router,
        # which holds every token. (A peer's liveliness query here has missed
        # a service's token for the whole 30 s, on this code and before it,
        # 1 to 2 runs in 3.)
        watcher = open_session(with_zenoh(stack.cfg, mode="client", connect=[stack.endpoint], listen=[],
                                          multicast_scouting=False).zenoh)
        try:
            wait_alive(watcher, keys.alive(), stack.services, 30.0)
        finally:
            watcher.close()
        robot = open_session(stack.peer_config().zenoh)
        console = open_session(_lab_zenoh(certs, "lab2", pw["lab2"], stack.router_listen[1]))
        received: list[tuple[float, float | None]] = []
        lock = threading.Lock()

        def on_cmd(cmd: VelocityCommand, received_at: float) -> None:  # the receive time and the wrench's stamp
            with lock:
                received.append((received_at, cmd.wrench_stamp))

        inputs = Inputs(robot, keys, name="lab-flood")
        inputs.subscribe(keys.cmd_vel, on_cmd, queue=Fifo(100_000), with_receipt=True)
        diag: dict = {}
        inputs.subscribe(keys.diagnostics("admittance"), lambda d: diag.__setitem__("d", d))

        def reached(label: str) -> int:  # what the controller received on a key, by its diagnostics
            d = diag.get("d")
            return 0 if d is None else (d.received.get(label, 0) + d.dropped_invalid.get(label, 0)
                                        + d.dropped_stale.get(label, 0))
        time.sleep(3.0)  # the person starts walking
        lab1 = str(zenoh_config(_lab_zenoh(certs, "lab1", pw["lab1"], stack.router_listen[1])))
        for kind, name, payload in TARGETS:
            key = getattr(keys, name) if "/" not in name else f"{keys.prefix}/{name}"
            report = ctx.Queue()
            flooder = ctx.Process(target=_flood, args=(lab1, key, kind, payload, seconds, rate_hz, report))
            with lock:
                received.clear()
            label = name if name in ("estop", "params_set") else None
            before = reached(label) if label else 0
            t0 = time.time()
            flooder.start()
            time.sleep(min(2.0, seconds / 2))
            t_estop = time.monotonic()
            latches = engage_estop(console, keys, "bench", "lab flood")
            confirm_s = time.monotonic() - t_estop if latches.ok else None
            flooder.join(seconds + 30)
            t1 = time.time()
            sent_hz = report.get(timeout=5) if not report.empty() else 0.0
            time.sleep(1.2)  # the controller's next diagnostics
            got = (reached(label) - before) if label else None
            with lock:
                window = [(t, s) for t, s in received if t0 + 0.5 <= t <= t1]
            lat = np.array([(t - s) * 1e3 for t, s in window if s])
            row = {"key": name, "kind": kind, "sent_per_s": round(sent_hz),
                   "loop_rate_share": round(len(window) / ((t1 - t0 - 0.5) * LOOP_HZ), 3),
                   "latency_p50_ms": round(float(np.percentile(lat, 50)), 3) if lat.size else None,
                   "latency_p99_ms": round(float(np.percentile(lat, 99)), 3) if lat.size else None,
                   "reached_controller": got,
                   "estop_confirmed_s": None if confirm_s is None else round(confirm_s, 3),
                   "estop": latches.describe()}
            rows.append(row)
            if progress:
                print(f"  lab flood on {name} ({kind}, {row['sent_per_s']}/s sent, {got} reached the controller): loop at "
                      f"{row['loop_rate_share']:.1%}, p99 {row['latency_p99_ms']} ms, e-stop confirmed in "
                      f"{row['estop_confirmed_s']} s", file=sys.stderr, flush=True)
            release_estop(console, keys, "bench", "lab flood over")
            time.sleep(1.0)
        inputs.close()
    finally:
        for session in (console, robot):
            if session is not None:
                session.close()
        stack.stop()
    return {"seconds": seconds, "rate_hz": rate_hz, "rows": rows}


def table(result: dict) -> str:
    out = ["| flood from the lab (operator) | sent | loop rate | wrench-to-command p50 / p99 | e-stop confirmed |",
           "|---|---|---|---|---|"]
    for r in result["rows"]:
        confirmed = "NOT confirmed" if r["estop_confirmed_s"] is None else f"{r['estop_confirmed_s']:.3f} s"
        out.append(f"| {r['kind']} `{r['key']}` | {r['sent_per_s']:,}/s | {r['loop_rate_share']:.1%} | "
                   f"{r['latency_p50_ms']} / {r['latency_p99_ms']} ms | {confirmed} |")
    return "\n".join(out)
