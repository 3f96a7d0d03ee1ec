"""``wander bench loop``: the three-process loop over Zenoh on loopback.

The admittance process listens; the sensor and base bridges connect to it
directly (the robot-side layout: no router hop inside the control loop). The
sensor bridge streams a fixed number of samples once the controller
subscribes; the base bridge logs, for every command, the time from the
wrench's stamp (its publication) to the command's receipt. Both stamps come
from this machine's clock.
"""

from __future__ import annotations

import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from wander.config import WanderConfig
from wander.bus.inputs import Inputs
from wander.bus.contract import Keys
from wander.processes import free_port, robot_tuned, spawn_service, stop_processes, wait_for_port, with_zenoh
from wander.bus.messages import Diagnostics
from wander.bus.session import open_session, wait_alive


def _progress(done: int, total: int, width: int = 40) -> None:
    frac = min(done / total, 1.0) if total else 1.0
    bar = "#" * int(frac * width)
    print(f"\r[{bar:<{width}}] {100 * frac:5.1f}% {done}/{total} samples", end="", file=sys.stderr, flush=True)


def bench_loop(cfg: WanderConfig, seconds: float, rate_hz: float, progress: bool = True,
               robot_tuning: bool = True) -> dict:
    """``robot_tuning``: the robot profile's real-time settings (launcher.robot_tuned)."""
    if robot_tuning:
        cfg = robot_tuned(cfg)
    port = free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    total = int(round(seconds * rate_hz))
    tmp = Path(tempfile.mkdtemp(prefix="wander-bench-"))
    log_file = tmp / "latency.json"
    cfg = cfg.model_copy(deep=True)
    cfg.sensor_bridge.rate_hz = rate_hz
    cfg.sensor_bridge.max_samples = total
    cfg.sensor_bridge.wait_for_subscriber = True
    cfg.base_bridge.latency_log = str(log_file)
    hub = with_zenoh(cfg, mode="peer", listen=[endpoint], connect=[], multicast_scouting=False)
    leaf = with_zenoh(cfg, mode="peer", connect=[endpoint], listen=["tcp/127.0.0.1:0"], multicast_scouting=False)
    out = open(tmp / "services.log", "w")
    procs = {"admittance": spawn_service("admittance", hub, out)}
    wait_for_port(port)
    procs["base_bridge"] = spawn_service("base_bridge", leaf, out)
    keys = Keys(cfg.robot_id)
    session = open_session(leaf.zenoh)
    diags: dict[str, Diagnostics] = {}
    inputs = Inputs(session, keys, name="bench-loop")
    box = inputs.mailbox(keys.diagnostics("*"))

    def poll_diags() -> None:
        for d in box.take():
            diags[d.service] = d

    try:
        wait_alive(session, keys.alive(), {"admittance", "base_bridge"})
        time.sleep(1.0)  # let the admittance -> base route settle before the clock starts
        procs["sensor_bridge"] = spawn_service("sensor_bridge", leaf, out)
        deadline = time.monotonic() + seconds + 30.0
        sent = 0
        while time.monotonic() < deadline:
            time.sleep(0.25)
            poll_diags()
            if "sensor_bridge" in diags:
                sent = int(diags["sensor_bridge"].values.get("sent", 0))
            if progress:
                _progress(sent, total)
            if sent >= total:
                break
        time.sleep(1.5)  # the last commands arrive; a fresh admittance diagnostics is published
        poll_diags()
        if progress:
            print(file=sys.stderr)
    finally:
        inputs.close()
        session.close()
        stop_processes([procs[n] for n in ("sensor_bridge", "admittance", "base_bridge") if n in procs], grace_s=5.0)
        out.close()
    if not log_file.exists():
        raise RuntimeError(f"the base bridge wrote no latency log; see {tmp / 'services.log'}")
    records = json.loads(log_file.read_text())["latencies"]
    by_seq: dict[int, float] = {}
    for seq, lat in records:
        by_seq.setdefault(seq, lat)
    lat_ms = 1e3 * np.array(list(by_seq.values())) if by_seq else np.array([np.nan])
    adm = diags.get("admittance")
    return {
        "seconds": seconds,
        "rate_hz": rate_hz,
        "p50_ms": round(float(np.percentile(lat_ms, 50)), 4),
        "p99_ms": round(float(np.percentile(lat_ms, 99)), 4),
        "p999_ms": round(float(np.percentile(lat_ms, 99.9)), 4),
        "max_ms": round(float(np.max(lat_ms)), 4),
        "sent": sent,
        "received": len(by_seq),
        "lost": max(sent - len(by_seq), 0),
        "step_us_median": round(float(adm.values.get("step_us_median", float("nan"))), 2) if adm else None,
        "realtime_priority": cfg.realtime_priority,
        "cpu_wakeup_latency_us": cfg.cpu_wakeup_latency_us,
    }
