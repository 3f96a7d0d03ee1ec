"""``wander bench recorder``: how fast the recorder writes, and what it costs
while recording the 1 kHz stack.

1. Throughput: a recorder process listens on loopback; this process
   publishes wrench-size messages at rising rates for a few seconds each;
   a rate counts as sustained when the recorder wrote every message (no
   seq gap, none missing).
2. CPU share: the recorder with the 1 kHz stack (router, bridges,
   controller), its user + system time over a window from /proc, as a
   fraction of one core; with the stack under the robot profile's real-time
   tuning (as on the robot: idle cores polling, so each of the ~2,200
   samples a second does not pay a halted core's wake-up) and without it.
"""

from __future__ import annotations

import os
import sys
import tempfile
import time
from pathlib import Path

import zenoh

from wander.config import WanderConfig
from wander.bus.contract import Keys
from wander.processes import (LocalStack, free_port, robot_tuned, spawn_service, stop_processes, wait_for_port,
                             with_zenoh)
from wander.bus.messages import RecordStart, RecordStatus, Vector3, Wrench
from wander.bus.session import open_session, request, wait_alive

RATES = (5_000, 10_000, 20_000, 40_000, 80_000)


def _cpu_seconds(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _throughput(cfg: WanderConfig, seconds_per_rate: float, progress: bool) -> dict:
    port = free_port()
    folder = Path(tempfile.mkdtemp(prefix="wander-bench-rec-"))
    rec_cfg = with_zenoh(cfg, mode="peer", listen=[f"tcp/127.0.0.1:{port}"], connect=[], multicast_scouting=False)
    rec_cfg.recorder.folder = str(folder)
    rec_cfg.recorder.autostart = False
    out = open(folder / "recorder.log", "w")
    proc = spawn_service("recorder", rec_cfg, out)
    results = []
    try:
        wait_for_port(port)
        leaf = with_zenoh(cfg, mode="peer", connect=[f"tcp/127.0.0.1:{port}"], listen=[], multicast_scouting=False)
        session = open_session(leaf.zenoh)
        keys = Keys(cfg.robot_id)
        wait_alive(session, keys.alive(), {"recorder"})
        pub = session.declare_publisher(keys.wrench, congestion_control=zenoh.CongestionControl.BLOCK)
        time.sleep(0.5)
        seq = 0
        for rate in RATES:
            request(session, keys.record_start, RecordStart(name=f"rate-{rate}"), RecordStatus)
            n = int(rate * seconds_per_rate)
            payloads = []
            t0 = time.perf_counter()
            for i in range(n):
                seq += 1
                payloads.append(Wrench(stamp=time.time(), seq=seq, force=Vector3(x=i * 1e-3, y=1.0, z=-137.0),
                                       torque=Vector3(x=0.1, y=0.2, z=0.3)).to_bytes())
            t0 = time.perf_counter()
            for i, data in enumerate(payloads):
                pub.put(data)
                target = t0 + (i + 1) / rate
                while time.perf_counter() < target - 0.0005:
                    time.sleep(0.0002)
            sent_s = time.perf_counter() - t0
            time.sleep(1.0)
            st = request(session, keys.record_stop, None, RecordStatus, timeout_s=10.0)
            dropped = st.dropped  # this recording's (one recording per rate)
            results.append({"rate": rate, "sent": n, "achieved_rate": round(n / sent_s), "written": st.messages,
                            "dropped": dropped})
            if progress:
                print(f"  {rate:>6} msg/s offered ({n / sent_s:,.0f} achieved): {st.messages} written, "
                      f"{dropped} dropped", file=sys.stderr)
            if st.messages < n:
                break
        pub.undeclare()
        session.close()
    finally:
        stop_processes([proc], grace_s=5.0)
        out.close()
    ok = [r for r in results if r["written"] >= r["sent"] and r["dropped"] == 0]
    return {"sustained_msgs_per_s": max((r["achieved_rate"] for r in ok), default=0), "steps": results}


def _cpu_share(cfg: WanderConfig, seconds: float) -> float:
    folder = Path(tempfile.mkdtemp(prefix="wander-bench-rec-"))
    c = cfg.model_copy(deep=True)
    c.recorder.folder = str(folder)
    out = open(folder / "stack.log", "w")
    stack = LocalStack(c, 0, ("base_bridge", "admittance", "sensor_bridge", "recorder"), output=out)
    stack.start()
    try:
        probe = open_session(stack.peer_config().zenoh)
        wait_alive(probe, Keys(cfg.robot_id).alive(), set(stack.procs))
        probe.close()
        time.sleep(3.0)  # the stack streaming at 1 kHz
        pid = stack.procs["recorder"].pid
        c0, t0 = _cpu_seconds(pid), time.monotonic()
        time.sleep(seconds)
        return (_cpu_seconds(pid) - c0) / (time.monotonic() - t0)
    finally:
        stack.stop()
        out.close()


def bench_recorder(cfg: WanderConfig, seconds: float = 10.0, progress: bool = True) -> dict:
    result = _throughput(cfg, 3.0, progress)
    tuned = robot_tuned(cfg)
    result["cpu_share_of_one_core_at_1khz"] = round(_cpu_share(tuned, seconds), 4)
    result["cpu_share_untuned"] = round(_cpu_share(cfg, seconds), 4)
    result["tuning"] = {"realtime_priority": tuned.realtime_priority,
                        "cpu_wakeup_latency_us": tuned.cpu_wakeup_latency_us}
    if progress:
        print(f"  CPU share at 1 kHz: {result['cpu_share_of_one_core_at_1khz']:.3f} of a core with the robot's "
              f"tuning, {result['cpu_share_untuned']:.3f} without", file=sys.stderr)
    return result
