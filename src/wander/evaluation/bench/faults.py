"""``wander bench faults``: the fault table, measured on the simulated stack.

For each fault, a fresh stack (router, sensor bridge, controller, base
bridge as OS processes over Zenoh, the loop under SCHED_FIFO as on the
robot) walks the person forward at a steady 0.5 m/s; the fault is injected
once the robot cruises; the base's odometry and the commands are recorded.
The partition row adds a lab host (a network namespace on a veth pair) whose
link to the robot goes down for 10 s. Each row says how long the base took to stand still, whether the
base's acceleration ever exceeded the limits (a step) or its speed rose after
the fault, what was dropped, and whether and when the loop moved again after
the fault ended.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Callable

import zenoh

from wander.bus.inputs import Fifo, Inputs
from wander.bus.contract import Keys
from wander.bus.messages import Diagnostics, Odometry, Vector3, VelocityCommand, Wrench
from wander.bus.session import open_session, wait_alive
from wander.config import WanderConfig
from wander.processes import ROBOT_RT_PRIORITY, LocalStack, free_port

# A walk forward at a steady 0.5 m/s (11 m in 24 s with 2 s ramps, paths.py):
# the robot cruises about 5 s in; every fault, the 10 s partition too, comes
# and ends while the person walks on at that speed, so a standstill or a rise
# is the loop's doing, not the walk's.
WALK = {"name": "bench_walk", "loop": False,
        "segments": [{"pause": 2.0}, {"move": [11.0, 0, 0], "duration": 24.0, "ramp": 2.0}]}
CRUISE = 0.5  # m/s
STANDSTILL = 1e-3  # m/s
WINDOW_S = 0.05  # acceleration is judged over windows this long
FAULT_S = 2.0  # how long a fault that ends lasts
PARTITION_S = 10.0
OBSERVE_S = 4.0  # after the fault ends
# The lab host of the partition row: a network namespace on a veth pair.
ROBOT_IP, LAB_IP = "10.79.0.1", "10.79.0.2"


@dataclass
class Row:
    fault: str
    speed_at_fault: float = 0.0
    standstill_s: float | None = None  # after the fault began; None: it never stood still
    max_accel: float = 0.0  # m/s^2 over any 50 ms window after the fault
    stepped: bool = False  # max_accel above the limit (1.1 m/s^2, the base's 1.0 and margin)
    rose: bool = False  # faster after the fault than at it
    dropped: dict = field(default_factory=dict)  # inputs the controller and base bridge refused
    recovered_s: float | None = None  # after the fault ended, until the loop commanded motion again
    note: str = ""


class Observer:
    def __init__(self, stack: LocalStack):
        self.keys = Keys(stack.cfg.robot_id)
        self.session = open_session(stack.peer_config().zenoh)
        self.odom: list[tuple[float, Odometry]] = []
        self.cmds: list[tuple[float, VelocityCommand]] = []
        self.diag: dict[str, Diagnostics] = {}
        self.lock = threading.Lock()
        self.lab: LabHost | None = None  # the partition row's lab host
        self.inputs = Inputs(self.session, self.keys, name="bench-faults")
        self._record(self.keys.odom, Odometry, self.odom.append)
        self._record(self.keys.cmd_vel, VelocityCommand, self.cmds.append)
        self._record(self.keys.diagnostics("*"), Diagnostics, lambda d: self.diag.__setitem__(d[1].service, d[1]))
        wait_alive(self.session, self.keys.alive(), stack.services, 30.0)

    def _record(self, key, model, keep) -> None:
        """Samples on ``key``, stamped with their arrival, kept under the lock."""
        def take(msg) -> None:
            with self.lock:
                keep((time.monotonic(), msg))

        self.inputs.subscribe(key, take, model=model, queue=Fifo(100_000))

    def speed(self) -> float:
        with self.lock:
            return math.hypot(self.odom[-1][1].vx, self.odom[-1][1].vy) if self.odom else 0.0

    def wait_walking(self, timeout_s: float = 40.0) -> None:
        """Until the robot has walked at 90 % of the cruise speed or more for a second."""
        deadline = time.monotonic() + timeout_s
        since, peak = None, 0.0
        while time.monotonic() < deadline:
            v = self.speed()
            peak = max(peak, v)
            now = time.monotonic()
            since = (since or now) if v >= 0.9 * CRUISE else None
            if since is not None and now - since >= 1.0:
                return
            time.sleep(0.02)
        raise TimeoutError(f"the simulated person never walked the robot at {0.9 * CRUISE:.2f} m/s for a second "
                           f"(peak {peak:.2f})")

    def dropped(self) -> dict:
        with self.lock:
            out = {}
            for name in ("admittance", "base_bridge"):
                d = self.diag.get(name)
                if d is not None:
                    out[name] = {k: v for k, v in {**d.dropped_invalid, **{f"{k} (stale)": v for k, v in
                                                                          d.dropped_stale.items()}}.items() if v}
            return out

    def close(self) -> None:
        self.inputs.close()
        self.session.close()


def _judge(row: Row, obs: Observer, t_fault: float, t_end: float, accel_limit: float) -> None:
    with obs.lock:
        odom = [(t, m) for t, m in obs.odom if t >= t_fault - 0.05]
        moving = [t for t, c in obs.cmds if t > t_end and not c.stopping and math.hypot(c.vx, c.vy) > 0.02]
    speeds = [(m.stamp, math.hypot(m.vx, m.vy), t) for t, m in odom]
    row.standstill_s = next((t - t_fault for _, v, t in speeds if t >= t_fault and v < STANDSTILL), None)
    for i, (s0, v0, _) in enumerate(speeds):
        j = next((j for j in range(i, len(speeds)) if speeds[j][0] - s0 >= WINDOW_S), None)
        if j is None:
            break
        s1 = speeds[j][0]
        row.max_accel = max(row.max_accel, abs(speeds[j][1] - v0) / (s1 - s0))
    row.stepped = row.max_accel > accel_limit * 1.1
    after = [v for _, v, t in speeds if t_fault + 0.1 < t <= t_end]
    row.rose = bool(after) and max(after) > row.speed_at_fault + 0.05
    # A fault that never ends (a killed process) has nothing to recover from.
    row.recovered_s = (moving[0] - t_end) if moving and t_end > t_fault else None
    row.dropped = obs.dropped()


def _signal(name: str, sig: int) -> Callable:
    def inject(stack: LocalStack, obs: Observer) -> float:
        stack.procs[name].send_signal(sig)
        return 0.0
    return inject


def _freeze(name: str) -> Callable:
    def inject(stack: LocalStack, obs: Observer) -> float:
        p = stack.procs[name]
        p.send_signal(signal.SIGSTOP)
        time.sleep(FAULT_S)
        p.send_signal(signal.SIGCONT)
        return FAULT_S
    return inject


def _router_restart(stack: LocalStack, obs: Observer) -> float:
    stack.procs["router"].kill()
    stack.procs["router"].wait()
    time.sleep(FAULT_S)
    stack.start_router()
    return FAULT_S


def _wrenches(offset_s: float) -> Callable:
    """A second wrench stream (a stand-in sensor) stamped ``offset_s`` from now, pushing 60 N."""
    def inject(stack: LocalStack, obs: Observer) -> float:
        pub = obs.session.declare_publisher(obs.keys.wrench, congestion_control=zenoh.CongestionControl.DROP)
        end, seq = time.monotonic() + FAULT_S, 0
        while time.monotonic() < end:
            seq += 1
            pub.put(Wrench(stamp=time.time() + offset_s, seq=seq, force=Vector3(x=60.0), torque=Vector3()).to_bytes())
            time.sleep(0.002)
        pub.undeclare()
        return FAULT_S
    return inject


def _flood(key_of: Callable[[Keys], str], payload: bytes, rate_hz: float = 50_000) -> Callable:
    def inject(stack: LocalStack, obs: Observer) -> float:
        pub = obs.session.declare_publisher(key_of(obs.keys), congestion_control=zenoh.CongestionControl.DROP)
        end, sent, start = time.monotonic() + FAULT_S, 0, time.monotonic()
        while time.monotonic() < end:
            for _ in range(100):
                pub.put(payload)
            sent += 100
            ahead = sent / rate_hz - (time.monotonic() - start)
            if ahead > 0:
                time.sleep(ahead)
        pub.undeclare()
        return FAULT_S
    return inject


def _big_payloads(stack: LocalStack, obs: Observer) -> float:
    big = b"{" + b" " * (10 << 20) + b"}"
    pubs = [obs.session.declare_publisher(k) for k in (obs.keys.wrench, obs.keys.cmd_vel, obs.keys.estop,
                                                       obs.keys.odom)]
    t0 = time.monotonic()
    for _ in range(3):
        for pub in pubs:
            for _ in range(5):
                pub.put(big)
    for pub in pubs:
        pub.undeclare()
    return time.monotonic() - t0


class LabHost:
    """A lab host in its own network namespace, joined to this machine (the
    robot) by a veth pair; a Zenoh client there hears the robot's odometry
    (lab_watch) through the robot's router. Root only."""

    def __init__(self, tmp: Path):
        tag = str(os.getpid() % 100000)
        self.ns, self.robot_dev, lab_dev = f"wfl{tag}", f"vwfr{tag}", f"vwfl{tag}"
        self.heard_file = tmp / "lab_heard.txt"
        self.watcher: subprocess.Popen | None = None
        _sh("ip", "netns", "add", self.ns)
        try:
            _sh("ip", "link", "add", self.robot_dev, "type", "veth", "peer", "name", lab_dev)
            _sh("ip", "link", "set", lab_dev, "netns", self.ns)
            _sh("ip", "addr", "add", f"{ROBOT_IP}/24", "dev", self.robot_dev)
            _sh("ip", "-n", self.ns, "addr", "add", f"{LAB_IP}/24", "dev", lab_dev)
            _sh("ip", "link", "set", self.robot_dev, "up")
            _sh("ip", "-n", self.ns, "link", "set", lab_dev, "up")
            _sh("ip", "-n", self.ns, "link", "set", "lo", "up")
        except Exception:
            self.close()
            raise

    @staticmethod
    def available() -> str:
        """Why it cannot be made here, or ""."""
        if os.geteuid() != 0:
            return "needs root (network namespaces)"
        return "" if shutil.which("ip") else "needs iproute2 (ip)"

    def watch(self, port: int, robot_id: str) -> None:
        self.watcher = subprocess.Popen(
            ["ip", "netns", "exec", self.ns, sys.executable, "-m", "wander.evaluation.bench.lab_watch",
             f"tcp/{ROBOT_IP}:{port}", robot_id], stdout=open(self.heard_file, "w"), stderr=subprocess.DEVNULL)

    def heard(self) -> list[float]:
        if self.watcher is not None and self.watcher.poll() is None:
            self.watcher.send_signal(signal.SIGINT)
            try:
                self.watcher.wait(5.0)
            except subprocess.TimeoutExpired:
                self.watcher.kill()
                self.watcher.wait()
        try:
            return [float(line) for line in self.heard_file.read_text().split()]
        except (OSError, ValueError):
            return []

    def close(self) -> None:
        if self.watcher is not None and self.watcher.poll() is None:
            self.watcher.kill()
            self.watcher.wait()
        subprocess.run(["ip", "link", "del", self.robot_dev], capture_output=True)
        subprocess.run(["ip", "netns", "del", self.ns], capture_output=True)


def _sh(*args: str) -> None:
    subprocess.run(args, check=True, capture_output=True)


def _partition(stack: LocalStack, obs: Observer) -> float:
    """The lab's link to the robot goes down for 10 s, then comes back."""
    _sh("ip", "link", "set", obs.lab.robot_dev, "down")
    time.sleep(PARTITION_S)
    _sh("ip", "link", "set", obs.lab.robot_dev, "up")
    return PARTITION_S


def _judge_lab(row: Row, lab: LabHost, t_fault: float, t_end: float) -> None:
    heard = lab.heard()
    back = next((t for t in heard if t > t_end), None)
    before = [t for t in heard if t <= t_fault]
    if not before:
        row.note = "not measured: the lab never heard the robot before the partition"
        return
    during = sum(1 for t in heard if t_fault + 0.5 < t < t_end)
    row.note = (f"the loop carries on; the lab heard odometry {during} times during it, and again "
                f"{_s(None if back is None else back - t_end)} after the link returned")


@dataclass(frozen=True)
class Fault:
    inject: Callable
    note: str = ""
    lab_host: bool = False  # the row needs a lab host on a veth pair (root)


FAULTS: dict[str, Fault] = {
    "SIGKILL sensor_bridge": Fault(_signal("sensor_bridge", signal.SIGKILL), "ends never: the sensor is gone"),
    "SIGKILL admittance": Fault(_signal("admittance", signal.SIGKILL), "ends never: the controller is gone"),
    "SIGKILL base_bridge": Fault(_signal("base_bridge", signal.SIGKILL),
                            "the simulated base dies with it: no odometry to judge (a real base stops on its own "
                            "command timeout)"),
    "SIGSTOP/SIGCONT sensor_bridge 2 s": Fault(_freeze("sensor_bridge"),
                                          "after 2 s of silence motion waits for the person to be at rest; "
                                          "the simulated person pushes on"),
    "SIGSTOP/SIGCONT admittance 2 s": Fault(_freeze("admittance"), "the controller freeze"),
    "SIGSTOP/SIGCONT base_bridge 2 s": Fault(_freeze("base_bridge"),
                                        "its backlog is stale on resume (dropped); its watchdog ramps the base "
                                        "to a stop, then fresh commands move it again"),
    "router kill, restart after 2 s": Fault(_router_restart, "the loop's peers talk directly"),
    "wrenches stamped 1 s old, 2 s": Fault(_wrenches(-1.0), "dropped as old; interleaving with the real sensor: fault "
                                                        "second_wrench_stream, then motion waits for rest"),
    "wrenches stamped 0.4 s ahead, 2 s": Fault(_wrenches(0.4), ""),
    "flood on sensor/wrench, 50k/s junk, 2 s": Fault(_flood(lambda k: k.wrench, b'{"stamp": 1}'), ""),
    "flood on estop, 50k/s junk, 2 s": Fault(_flood(lambda k: k.estop, b'{"engaged": "yes"}'),
                                        "every sample refused; under SCHED_FIFO the loop rides it (normally "
                                        "scheduled on 2 cores, parsing them starved it: wrench timeout, then rest)"),
    "10 MB payloads x 60 on 4 keys": Fault(_big_payloads, ""),
    "partition robot-lab, 10 s": Fault(_partition, lab_host=True),
}


def bench_faults(cfg: WanderConfig, faults: list[str] | None = None, progress: bool = True) -> list[dict]:
    tmp = Path(tempfile.mkdtemp(prefix="wander-faults-"))
    rows = []
    for name in faults or list(FAULTS):
        fault = FAULTS[name]
        row = Row(name, note=fault.note)
        why_not = LabHost.available() if fault.lab_host else ""
        if why_not:
            row.note = f"not measured: {why_not}"
        else:
            _measure(row, fault, cfg, tmp / f"{len(rows):02d}")
        rows.append(asdict(row))
        if progress:
            print(f"  {name}: standstill {_s(row.standstill_s)}, max accel {row.max_accel:.2f} m/s^2, "
                  f"recovered {_s(row.recovered_s)}", file=sys.stderr, flush=True)
    return rows


def walking_config(cfg: WanderConfig, tmp: Path) -> WanderConfig:
    """A copy of ``cfg`` whose person walks the bench's WALK (written into
    the new folder ``tmp``), the loop under the robot's real-time priority."""
    tmp.mkdir(parents=True)
    path = tmp / "walk.json"
    path.write_text(json.dumps(WALK))
    c = cfg.model_copy(deep=True)
    c.sensor_bridge.person.path = str(path)
    if c.realtime_priority is None:
        # The loop as the robot runs it: a busy machine then measures the
        # protections, not the scheduler's delays (normal scheduling without root).
        c.realtime_priority = ROBOT_RT_PRIORITY
    return c


def _measure(row: Row, fault: Fault, cfg: WanderConfig, tmp: Path) -> None:
    """One row on a fresh stack: walk, inject at the robot's peak speed, watch."""
    c = walking_config(cfg, tmp)
    port = free_port()
    lab = stack = obs = None
    try:
        listen = None
        if fault.lab_host:
            lab = LabHost(tmp)
            listen = [f"tcp/127.0.0.1:{port}", f"tcp/{ROBOT_IP}:{port}"]
        stack = LocalStack(c, port, ("base_bridge", "admittance", "sensor_bridge"), output=open(tmp / "stack.log", "w"),
                           router_listen=listen)
        stack.start()
        obs = Observer(stack)
        obs.lab = lab
        if lab is not None:
            lab.watch(port, c.robot_id)
        obs.wait_walking()
        row.speed_at_fault = obs.speed()
        t_fault = time.monotonic()
        t_end = t_fault + fault.inject(stack, obs)
        time.sleep(OBSERVE_S)
        _judge(row, obs, t_fault, t_end, c.base_bridge.accel_xy_max)
        if lab is not None:
            _judge_lab(row, lab, t_fault, t_end)
    except Exception as exc:  # noqa: BLE001 - a row that could not be measured says why
        row.note = f"not measured: {exc}"
    finally:
        if obs is not None:
            obs.close()
        if stack is not None:
            stack.stop()
            stack.output.close()
        if lab is not None:
            lab.close()


def _s(x: float | None) -> str:
    return "never" if x is None else f"{x:.2f} s"


def table(rows: list[dict]) -> str:
    out = ["| fault | speed at fault | to standstill | max accel (50 ms) | stepped or rose | dropped | moving again after | note |",
           "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        dropped = "; ".join(f"{svc}: " + ", ".join(f"{k} {v}" for k, v in d.items()) for svc, d in r["dropped"].items()
                            if d) or "-"
        out.append(f"| {r['fault']} | {r['speed_at_fault']:.2f} m/s | {_s(r['standstill_s'])} | "
                   f"{r['max_accel']:.2f} m/s^2 | {'STEPPED' if r['stepped'] else 'no'}"
                   f"{', ROSE' if r['rose'] else ''} | {dropped} | {_s(r['recovered_s'])} | {r['note']} |")
    return "\n".join(out)
