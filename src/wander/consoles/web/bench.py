"""``wander bench console``: bus-to-page latency of the browser console and
what it costs, at the 1 kHz wrench.

The sim stack (router, sensor bridge at ``sensor_bridge.rate_hz``, the
controller, the base bridge) and the console run as processes; this
process opens ``pages`` WebSockets as a page does, plus ``slow_pages`` that
read a frame only every half second (a tablet that cannot keep up). For
each frame a normal page gets, the latency is the time it arrived less the
stamp of the newest wrench in it (the sensor bridge's time.time(), the same
clock on one host): the bus hop, the decimation and the WebSocket together.
The console's CPU share is its user + system time over the window, from
/proc, as a fraction of one core. The slow pages must not slow the others:
their frames are dropped at the console (counted), never queued.
"""

from __future__ import annotations

import asyncio
import json
import os
import statistics
import tempfile
import time
from pathlib import Path

from wander.bus.inputs import Inputs
from wander.bus.contract import Keys
from wander.bus.messages import Diagnostics
from wander.bus.session import open_session, wait_alive
from wander.config import WanderConfig
from wander.processes import CONTROL_LOOP, LocalStack

TOKEN = "bench-console-token"
SLOW_READ_S = 0.5


def _cpu_seconds(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _pct(xs: list[float], q: float) -> float:
    xs = sorted(xs)
    return xs[min(len(xs) - 1, int(q * len(xs)))]


async def _pages(port: int, seconds: float, pages: int, slow_pages: int) -> tuple[list[float], list[int]]:
    import aiohttp

    lat: list[float] = []
    counts = [0] * pages
    url = f"http://127.0.0.1:{port}/ws?token={TOKEN}"

    async def page(k: int, session) -> None:
        async with session.ws_connect(url) as ws:
            end = time.monotonic() + seconds
            while time.monotonic() < end:
                try:
                    msg = await ws.receive(timeout=max(0.01, end - time.monotonic()))
                except asyncio.TimeoutError:
                    break
                arrived = time.time()
                d = json.loads(msg.data)
                if d["t"] == "frame" and d["p"] and d["p"][1] is not None:
                    lat.append(arrived - d["p"][0])
                    counts[k] += 1

    async def slow(session) -> None:
        async with session.ws_connect(url) as ws:
            end = time.monotonic() + seconds
            while time.monotonic() < end:
                await asyncio.sleep(SLOW_READ_S)  # the socket's buffers fill; the console drops for this page
                try:
                    await ws.receive(timeout=1.0)
                except asyncio.TimeoutError:
                    pass

    async with aiohttp.ClientSession() as session:
        await asyncio.gather(*(page(k, session) for k in range(pages)), *(slow(session) for _ in range(slow_pages)))
    return lat, counts


def bench_console(cfg: WanderConfig, seconds: float = 20.0, pages: int = 1, slow_pages: int = 1,
                  progress: bool = True) -> dict:
    cfg = cfg.model_copy(deep=True)
    cfg.console.port = 0  # bound by the console, read back once it is up
    cfg.console.token = TOKEN
    cfg.sensor_bridge.person.path = "demo"
    cfg.optimizer.data_dir = tempfile.mkdtemp(prefix="wander-bench-console-")
    log = open(Path(cfg.optimizer.data_dir) / "stack.log", "w")
    stack = LocalStack(cfg, 0, CONTROL_LOOP + ("console",), output=log)
    keys = Keys(cfg.robot_id)
    try:
        stack.start()
        probe = open_session(stack.peer_config().zenoh)
        try:
            wait_alive(probe, keys.alive(), stack.services, timeout_s=45.0)
            time.sleep(2.0)  # past the controller's tare and the first frames
            pid = stack.procs["console"].pid
            before = _diag(probe, keys)
            cpu0, t0 = _cpu_seconds(pid), time.monotonic()
            if progress:
                print(f"console bench: {pages} page(s) and {slow_pages} slow page(s) for {seconds:g} s at "
                      f"{cfg.sensor_bridge.rate_hz:g} Hz wrench...", flush=True)
            lat, counts = asyncio.run(_pages(stack.ready("console")["port"], seconds, pages, slow_pages))
            cpu1, t1 = _cpu_seconds(pid), time.monotonic()
            after = _diag(probe, keys)
        finally:
            probe.close()
    finally:
        stack.stop()
        log.close()
    if not lat:
        raise RuntimeError(f"no frame reached the pages; see {log.name}")
    wall = t1 - t0
    wrench_hz = None
    if before and after:
        wrench_hz = (after.accepted.get("wrench", 0) - before.accepted.get("wrench", 0)) / (after.stamp - before.stamp)
    return {
        "seconds": round(wall, 2), "pages": pages, "slow_pages": slow_pages,
        "frame_hz_configured": cfg.console.frame_hz,
        "frames_per_page_hz": round(statistics.fmean(counts) / wall, 2),
        "latency_ms_p50": round(1e3 * _pct(lat, 0.50), 2), "latency_ms_p99": round(1e3 * _pct(lat, 0.99), 2),
        "latency_ms_max": round(1e3 * max(lat), 2),
        "console_cpu_share": round((cpu1 - cpu0) / wall, 4),
        "wrench_hz_at_console": None if wrench_hz is None else round(wrench_hz, 1),
        "frames_dropped_for_slow_pages": None if after is None else after.values.get("frames_dropped"),
    }


def _diag(session, keys: Keys) -> Diagnostics | None:
    """The console's own counters, from its next 1 Hz diagnostics."""
    with Inputs(session, keys, name="bench-console") as inputs:
        box = inputs.mailbox(keys.diagnostics("console"))
        deadline = time.monotonic() + 3.0
        while time.monotonic() < deadline:
            if got := box.take():
                return got[0]
            time.sleep(0.02)
        return None


def table(r: dict) -> str:
    return (f"bus-to-page latency p50 {r['latency_ms_p50']:.1f} ms, p99 {r['latency_ms_p99']:.1f} ms "
            f"(max {r['latency_ms_max']:.1f} ms) over {r['seconds']:.0f} s; {r['frames_per_page_hz']:.1f} frames/s "
            f"a page; console CPU {100 * r['console_cpu_share']:.1f} % of one core at "
            f"{r['wrench_hz_at_console']} Hz wrench; {r['frames_dropped_for_slow_pages']} frames dropped for "
            f"{r['slow_pages']} slow page(s)")

