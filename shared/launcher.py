"""Starting services as OS processes: ``wander up`` and the benchmarks and
integration tests all use this, so what they run is what a lab runs."""

from __future__ import annotations

import ctypes
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from typing import IO

from wander.config import WanderConfig

STOP_GRACE_S = 1.5
_PR_SET_PDEATHSIG = 1


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_for_port(port: int, timeout_s: float = 10.0, host: str = "127.0.0.1") -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        try:
            with socket.create_connection((host, port), timeout=0.2):
                return
        except OSError:
            time.sleep(0.05)
    raise TimeoutError(f"nothing listens on {host}:{port} after {timeout_s:g} s")


def _die_with_parent() -> None:
    # A stack whose launcher dies must not keep moving the robot on its own.
    try:
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(_PR_SET_PDEATHSIG, signal.SIGTERM)
    except OSError:
        pass


def spawn_service(name: str, cfg: WanderConfig, output: IO | None = None,
                  prefix: tuple[str, ...] = ()) -> subprocess.Popen:
    """``prefix`` runs it under another command, e.g. ("ip", "netns", "exec", NS)."""
    env = dict(os.environ, WANDER_CONFIG_JSON=cfg.model_dump_json(), PYTHONUNBUFFERED="1")
    return subprocess.Popen(
        [*prefix, sys.executable, "-m", "wander.cli", "run", name],
        env=env,
        stdout=output,
        stderr=subprocess.STDOUT if output is not None else None,
        stdin=subprocess.DEVNULL,
        start_new_session=True,
        preexec_fn=_die_with_parent,
    )


def stop_processes(procs: list[subprocess.Popen], grace_s: float = STOP_GRACE_S) -> None:
    """SIGINT to all, then SIGKILL whatever is still running after the grace."""
    for p in procs:
        if p.poll() is None:
            try:
                p.send_signal(signal.SIGINT)
            except ProcessLookupError:
                pass
    deadline = time.monotonic() + grace_s
    for p in procs:
        try:
            p.wait(max(0.0, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()


def with_zenoh(cfg: WanderConfig, **zenoh) -> WanderConfig:
    return cfg.model_copy(update={"zenoh": cfg.zenoh.model_copy(update=zenoh)}, deep=True)


# Services that ``wander up`` restarts after a crash: they are off the control
# loop and resume from disk (session logs, recordings). The control loop's
# services are not restarted behind the operator's back: their crash stops
# the robot and is reported.
RESTARTED = ("optimizer", "recorder", "simulated_subject")
MAX_RESTARTS = 5

# The control loop's SCHED_FIFO priority on the robot: above every ordinary
# process, well below the kernel's own real-time threads (priority 50 and up).
ROBOT_RT_PRIORITY = 10


def robot_tuned(cfg: WanderConfig) -> WanderConfig:
    """The robot computer's real-time settings, where the configuration names
    none: the control loop's processes under SCHED_FIFO, and idle cores kept
    polling (a halted core takes tens of microseconds to wake, on each hop).
    ``wander up --profile robot`` and ``wander bench loop`` use it."""
    update = {}
    if cfg.realtime_priority is None:
        update["realtime_priority"] = ROBOT_RT_PRIORITY
    if cfg.cpu_wakeup_latency_us is None:
        update["cpu_wakeup_latency_us"] = 0
    return cfg.model_copy(update=update, deep=True)


# What ``wander up --profile`` starts, mirroring docker-compose.yml's profiles.
PROFILES: dict[str, tuple[str, ...]] = {
    "sim": ("base_bridge", "admittance", "sensor_bridge", "optimizer", "recorder"),
    "robot": ("base_bridge", "admittance", "sensor_bridge"),
    "lab": ("optimizer", "recorder"),
}


@dataclass
class LocalStack:
    """A router on 127.0.0.1:port and the services as peers connected to it.
    Peers also listen on loopback, so after discovery through the router
    they exchange data directly (one hop). With ``remote`` (the lab profile)
    no router is started and the services connect to the robot's router."""

    cfg: WanderConfig
    port: int
    services: tuple[str, ...] = ("base_bridge", "admittance", "sensor_bridge")
    output: IO | None = None
    procs: dict[str, subprocess.Popen] = field(default_factory=dict)
    router_listen: str | None = None  # default: loopback only
    remote: str | None = None

    @property
    def endpoint(self) -> str:
        return self.remote or f"tcp/127.0.0.1:{self.port}"

    def peer_config(self) -> WanderConfig:
        if self.remote:
            # Zenoh clients talk only to the router: the lab never reaches a
            # robot service directly, so the router's access control holds.
            return with_zenoh(self.cfg, mode="client", connect=[self.endpoint], listen=[], multicast_scouting=False)
        return with_zenoh(self.cfg, mode="peer", connect=[self.endpoint], listen=["tcp/127.0.0.1:0"],
                          multicast_scouting=False)

    def start(self) -> None:
        if self.remote is None:
            router = with_zenoh(self.cfg, mode="router", listen=[self.router_listen or self.endpoint], connect=[],
                                multicast_scouting=False)
            self.procs["router"] = spawn_service("router", router, self.output)
            wait_for_port(self.port)
        peer = self.peer_config()
        for name in self.services:
            self.procs[name] = spawn_service(name, peer, self.output)

    def restart(self, name: str) -> None:
        """Start a service again (after it died), as it was started."""
        self.procs[name] = spawn_service(name, self.peer_config(), self.output)

    def stop(self) -> None:
        # Services first, the router last, so nobody loses its link mid-shutdown.
        stop_processes([p for n, p in self.procs.items() if n != "router"])
        stop_processes([p for n, p in self.procs.items() if n == "router"])


def up(cfg: WanderConfig, args) -> int:
    from wander.runtime import setup_logging

    setup_logging(cfg.log_level)
    cfg = cfg.model_copy(deep=True)
    services = PROFILES[args.profile]
    remote = None
    if args.profile == "lab":
        if not cfg.zenoh.connect:
            print("wander up --profile lab: name the robot's router, e.g. --connect tcp/ROBOT:7447", file=sys.stderr)
            return 2
        remote = cfg.zenoh.connect[0]
    if args.tune:
        services = tuple(dict.fromkeys(PROFILES["sim"] + ("simulated_subject",)))
        cfg.sensor_bridge.person.path = "tuning"
        if not args.log_level:
            cfg.log_level = "warning"  # the console's progress, not every service's chatter
    if args.path:
        cfg.sensor_bridge.person.path = args.path
    router_listen = None
    if args.profile == "robot":
        router_listen = f"tcp/0.0.0.0:{args.port}"
        cfg = robot_tuned(cfg)
    stack = LocalStack(cfg, args.port, services, router_listen=router_listen, remote=remote)
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    try:
        stack.start()
    except TimeoutError as exc:
        print(f"wander up: the router did not start: {exc} (is port {args.port} taken? use --port)", file=sys.stderr)
        stack.stop()
        return 1
    where = f"Zenoh router at {stack.router_listen or stack.endpoint}" if remote is None else f"robot router {remote}"
    print(f"\nWANDER {args.profile} profile for robot {cfg.robot_id!r}, {where}:")
    for name, p in stack.procs.items():
        role = "router, listen " + (stack.router_listen or stack.endpoint) if name == "router" else "peer -> " + stack.endpoint
        print(f"  {name:<17} pid {p.pid:<8} {role}")
    print("Consoles on this machine reach it with no flags (wander status, wander estop); Ctrl-C stops everything.\n")
    monitor = None if (args.quiet or args.tune or args.profile == "lab") else _Monitor(stack)
    tuning = _start_tuning(stack, args, stop) if args.tune else None
    started = time.monotonic()
    reported: set[str] = set()
    restarts: dict[str, int] = {}
    try:
        while not stop.wait(0.2):
            if tuning is not None and not tuning.is_alive():
                break
            for name, p in list(stack.procs.items()):
                if p.poll() is None:
                    continue
                if name in RESTARTED and restarts.get(name, 0) < MAX_RESTARTS:
                    # Off the control loop and resumable from disk: bring it back.
                    restarts[name] = restarts.get(name, 0) + 1
                    print(f"\n!!! {name} exited with code {p.returncode}; restarting it "
                          f"({restarts[name]} of {MAX_RESTARTS}) !!!\n", file=sys.stderr, flush=True)
                    stack.restart(name)
                elif name not in reported:
                    reported.add(name)
                    print(f"\n!!! {name} exited with code {p.returncode}. The others hold safety: "
                          f"the controller and the base stop motion on silence. !!!\n", file=sys.stderr, flush=True)
            if monitor:
                monitor.show(time.monotonic() - started)
            if args.duration is not None and time.monotonic() - started >= args.duration:
                break
    finally:
        if monitor:
            monitor.close()
        t0 = time.monotonic()
        stack.stop()
        print(f"\nstopped all services in {time.monotonic() - t0:.2f} s")
    failed = bool(reported) or (tuning is not None and getattr(tuning, "failed", False))
    return 1 if failed else 0


def _start_tuning(stack: LocalStack, args, stop: threading.Event) -> threading.Thread:
    """A scripted session with the simulated subject, on a thread of its own."""
    from wander.cli import build_parser, cmd_tune

    def run() -> None:
        from wander.session import open_session

        from wander.keys import Keys
        from wander.session import wait_alive

        probe = open_session(stack.peer_config().zenoh)
        try:
            wait_alive(probe, Keys(stack.cfg.robot_id).alive(), stack.procs, timeout_s=30.0)
        finally:
            probe.close()
        print(f"tuning {args.tune} with the simulated subject: {stack.cfg.optimizer.trial_s:g} s on each set, "
              "15 comparisons\n", flush=True)
        tune_args = build_parser().parse_args(
            ["tune", "--subject", args.tune, "--simulated", "--connect", stack.endpoint,
             "--robot-id", stack.cfg.robot_id] + (["--config", args.config] if args.config else []))
        tune_args.set = args.set
        try:
            code = cmd_tune(tune_args)
        except Exception as exc:  # reported, and the stack is stopped
            print(f"tuning failed: {exc}", file=sys.stderr)
            code = 1
        thread.failed = code != 0

    thread = threading.Thread(target=run, name="tuning", daemon=True)
    thread.failed = False
    thread.start()
    return thread


class _Monitor:
    """A one-line live status from the services' 1 Hz diagnostics."""

    def __init__(self, stack: LocalStack):
        from wander.keys import Keys
        from wander.messages import Diagnostics
        from wander.session import open_session

        self.session = open_session(stack.peer_config().zenoh)
        self.latest: dict[str, Diagnostics] = {}
        self._model = Diagnostics
        self._sub = self.session.declare_subscriber(Keys(stack.cfg.robot_id).diagnostics("*"))
        self._channel = self._sub.handler
        self._last_print = 0.0

    def show(self, elapsed: float) -> None:
        while True:
            try:
                sample = self._channel.try_recv()
            except Exception:
                return
            if sample is None:
                break
            try:
                d = self._model.from_bytes(sample.payload.to_bytes())
                self.latest[d.service] = d
            except ValueError:
                pass
        if elapsed - self._last_print < 1.0:
            return
        self._last_print = elapsed
        b = self.latest.get("base_bridge")
        a = self.latest.get("admittance")
        s = self.latest.get("sensor_bridge")
        if not (a and b and s):
            print(f"[{elapsed:6.1f} s] waiting for services...", flush=True)
            return
        bv, av = b.values, a.values
        print(
            f"[{elapsed:6.1f} s] robot x={bv['x']:+.2f} m y={bv['y']:+.2f} m yaw={bv['yaw'] * 57.2958:+6.1f} deg "
            f"speed={bv['speed']:.2f} m/s | safety={av['state']} M={av['M']:.1f} D={av['D']:.1f} | "
            f"wrench {s.published.get('wrench', 0)} sent, {sum(a.dropped_invalid.values()) + sum(a.dropped_stale.values())} dropped",
            flush=True,
        )

    def close(self) -> None:
        try:
            self._sub.undeclare()
        finally:
            self.session.close()
