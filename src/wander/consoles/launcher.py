"""``wander up``: a whole stack from one command, with a live status line,
restarts of the services that may be restarted, and the simulated tuning
session of ``make run``."""

from __future__ import annotations

import math
import signal
import sys
import threading
import time

from pydantic import ValidationError

from wander.bus.inputs import Inputs
from wander.bus.contract import Keys
from wander.bus.messages import AdmittanceValues, BaseBridgeValues, Diagnostics
from wander.bus.session import open_session, wait_alive
from wander.config import DEFAULT_ROUTER_PORT, WanderConfig
from wander.params import H_MAX
from wander.processes import PROFILES, LocalStack, PortTaken, RestartSupervisor, StartFailed, robot_tuned


def up(cfg: WanderConfig, args) -> int:
    from wander.bus.runtime import setup_logging

    setup_logging(cfg.log_level)
    plan = _plan(cfg.model_copy(deep=True), args)
    if plan is None:
        return 2
    stack, port, notes, console_url = plan
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    if not _start(stack):
        return 1
    for note in notes:
        print(note, file=sys.stderr)
    _say_started(stack, args, port, console_url)
    up_s, missing = _wait_up(stack, stop)
    up = len(stack.procs) - len(missing)
    print((f"All {up} processes up" if not missing else f"{up} of {len(stack.procs)} processes up "
           f"({', '.join(missing)} did not say so)") + f" in {up_s:.1f} s"
          + (f"; --duration {args.duration:g} s counts from now" if args.duration is not None else "") + ".",
          flush=True)
    monitor = None if (args.quiet or args.tune or args.profile == "lab") else _Monitor(stack)
    tuning = _start_tuning(stack, args, stop) if args.tune else None
    supervisor = RestartSupervisor(stack)
    try:
        _supervise(supervisor, stop, args.duration, monitor, tuning)
    finally:
        if monitor:
            monitor.close()
        t0 = time.monotonic()
        stack.stop()
        print(f"\nstopped all services in {time.monotonic() - t0:.2f} s")
        if tuning is not None and tuning.is_alive():
            _say_kept(tuning, args.tune)
    failed = supervisor.failed or (tuning is not None and getattr(tuning, "failed", False))
    return 1 if failed else 0


def _plan(cfg: WanderConfig, args) -> tuple[LocalStack, int, list[str], str | None] | None:
    """The stack the flags ask for, not started yet; with the router port
    asked for, the notes to say once it is up and the browser console's URL.
    None, said why, when it may not start."""
    services = PROFILES[args.profile]
    remote = None
    if args.profile == "lab":
        if not cfg.zenoh.connect:
            print("wander up --profile lab: name the robot's router, e.g. --connect tcp/ROBOT:7447", file=sys.stderr)
            return None
        remote = cfg.zenoh.connect[0]
    if args.tune:
        services = tuple(dict.fromkeys(PROFILES["sim"] + ("simulated_subject",)))
        cfg.sensor_bridge.person.path = "tuning"
        if not args.log_level:
            cfg.log_level = "warning"  # the console's progress, not every service's chatter
    if getattr(args, "foxglove", False) and "foxglove" not in services:
        services = services + ("foxglove",)
    if args.path:
        cfg.sensor_bridge.person.path = args.path
    router_listen = None
    port = DEFAULT_ROUTER_PORT if args.port is None else args.port
    if args.profile == "robot":
        secured = _robot_router(cfg, args)
        if secured is None:
            return None
        router_listen, port = secured
        cfg = robot_tuned(cfg)
    notes: list[str] = []  # said once the stack is up: if it does not start, nothing of it uses any port
    console_url = _browser_console(cfg, notes) if "console" in services else None
    if "foxglove" in services:
        _foxglove_port(cfg, notes)
    # Outside the lab profile, --connect names routers ours connects to (on the robot, the ROS side's).
    router_connect = [] if remote else list(cfg.zenoh.connect)
    stack = LocalStack(cfg, port, services, router_listen=router_listen, remote=remote,
                       router_connect=router_connect)
    return stack, port, notes, console_url


def _start(stack: LocalStack) -> bool:
    """The router, then the services; False, said why and stopped, if the router does not start."""
    try:
        stack.start()
    except PortTaken as exc:
        stack.stop()
        print(f"wander up: port {exc.port} is taken, by {exc.holder or 'a process this user cannot see'}; "
              "nothing was started. Use --port N (--port 0: one the system chooses, said at start), or stop what "
              "holds it. If it is the ROS side's router (zenoh-bridge-ros2dds and rmw_zenohd listen on 7447 by "
              "default), run ours beside it and connect the two (docs/operating.md, \"Wiring beside the ROS side's router\").",
              file=sys.stderr)
        return False
    except (TimeoutError, StartFailed) as exc:
        print(f"wander up: the router did not start: {exc}", file=sys.stderr)
        stack.stop()
        return False
    return True


def _say_started(stack: LocalStack, args, port: int, console_url: str | None) -> None:
    """What runs where, and how the consoles reach it (``port``: the router port asked for)."""
    cfg, remote = stack.cfg, stack.remote
    if console_url is not None:
        console_url = _bound_url(stack, "console", cfg.console, console_url)
    if "foxglove" in stack.services:
        _bound_url(stack, "foxglove", cfg.foxglove, "")
    listens = ", ".join(stack.router_listen or [stack.endpoint])
    where = f"Zenoh router at {listens}" if remote is None else f"robot router {remote}"
    print(f"\nWANDER {args.profile} profile for robot {cfg.robot_id!r}, {where}:")
    for name, p in stack.procs.items():
        role = "router, listen " + listens if name == "router" else "peer -> " + stack.endpoint
        print(f"  {name:<17} pid {p.pid:<8} {role}")
    if "foxglove" in stack.procs:
        fc = cfg.foxglove
        print(f"Foxglove: open connection, Foxglove WebSocket, ws://{fc.host}:{fc.port}; layout: "
              "deploy/foxglove/wander-layout.json (docs/data.md, \"Foxglove, live\").")
    if stack.router_listen and args.config:
        print(f"Consoles on this machine: wander status --config {args.config} --connect {stack.endpoint}; "
              "Ctrl-C stops everything.\n")
    elif port == DEFAULT_ROUTER_PORT or remote:
        print("Consoles on this machine reach it with no flags (wander status, wander estop); Ctrl-C stops everything.\n")
    else:
        print(f"Consoles on this machine: wander status --connect {stack.endpoint}; Ctrl-C stops everything.\n")
    if console_url:
        print(f"Browser console (operator): {console_url}\n  read-only for anyone without the token; a tablet on the "
              "lab network: --set console.host=0.0.0.0 (docs/operating.md, \"The browser console\").\n", flush=True)


def _supervise(supervisor: RestartSupervisor, stop: threading.Event, duration: float | None,
               monitor: _Monitor | None, tuning: threading.Thread | None) -> None:
    """Until Ctrl-C, the tuning session's end or ``duration``: dead services
    restarted or reported (wander.processes.RestartSupervisor), the status line."""
    started = time.monotonic()
    while not stop.wait(0.2):
        if tuning is not None and not tuning.is_alive():
            break
        supervisor.check()
        if monitor:
            monitor.show(time.monotonic() - started)
        if duration is not None and time.monotonic() - started >= duration:
            break


def _browser_console(cfg: WanderConfig, notes: list[str]) -> str:
    """The console's token fixed here, so that its URL can be said; its port
    a free one when the configured one is taken (another stack's console)."""
    import secrets

    from wander.processes import port_free, port_holder

    cc = cfg.console
    if cc.token is None:
        cc.token = secrets.token_urlsafe(12)
    if cc.port and not port_free(cc.port):
        notes.append(f"wander up: the browser console's port {cc.port} is taken "
                     f"({port_holder(cc.port) or 'by a process this user cannot see'}); it uses one the system "
                     "chooses (said below)")
        cc.port = 0
    host = "localhost" if cc.host in ("127.0.0.1", "0.0.0.0", "::", "localhost") else cc.host
    return f"http://{host}:{cc.port}/?token={cc.token}"


def _foxglove_port(cfg: WanderConfig, notes: list[str]) -> None:
    """The Foxglove bridge's port: a free one when the configured one is taken (another stack's bridge)."""
    from wander.processes import port_free, port_holder

    fc = cfg.foxglove
    if fc.port and not port_free(fc.port):
        notes.append(f"wander up: the Foxglove bridge's port {fc.port} is taken "
                     f"({port_holder(fc.port) or 'by a process this user cannot see'}); it uses one the system "
                     "chooses (said below)")
        fc.port = 0


# How long wander up waits for all its services to say they are alive.
UP_WITHIN_S = 60.0


def _wait_up(stack: LocalStack, stop: threading.Event) -> tuple[float, list[str]]:
    """Seconds until every started service said it is alive (a Ctrl-C ends
    the wait at once), and the ones that did not: each is said here, and the
    supervision below restarts or reports it."""
    t0 = time.monotonic()
    missing = []
    for name in stack.procs:
        if name == "router":
            continue  # LocalStack.start waited for it
        while True:
            if stop.is_set():
                missing.append(name)
                break
            try:
                stack.ready(name, timeout_s=0.5)
                break
            except StartFailed as exc:
                if exc.returncode is not None or time.monotonic() - t0 > UP_WITHIN_S:
                    missing.append(name)
                    print(f"wander up: {exc}", file=sys.stderr)
                    break
    return time.monotonic() - t0, missing


def _bound_url(stack: LocalStack, name: str, section, url: str) -> str:
    """With port 0 the service binds one the system chooses (no other process
    can take it between a pick and the bind) and says which once it is up: the
    URL gets that port, and so does a restart of the service."""
    if section.port != 0:
        return url
    try:
        section.port = stack.ready(name)["port"]
    except StartFailed as exc:
        print(f"wander up: {exc}", file=sys.stderr)
        return url
    return url.replace(":0/", f":{section.port}/", 1)


def _robot_router(cfg: WanderConfig, args) -> tuple[list[str] | None, int] | None:
    """The robot's router: secured as the configuration says, or (with
    --insecure) open on loopback only. None, said why, when it may not start."""
    from wander.bus.security import loopback_endpoint, robot_router_problems
    from wander.processes import endpoint_port

    if args.insecure:
        port = DEFAULT_ROUTER_PORT if args.port is None else args.port
        print(f"wander up: --insecure: the router has no TLS, credentials or access control and listens on "
              f"tcp/127.0.0.1:{port} only; nothing off this computer can reach it.", file=sys.stderr)
        return None, port
    problems = robot_router_problems(cfg.zenoh)
    if problems:
        print("wander up --profile robot: refusing to open the robot to the network without its protections. "
              "Missing:\n" + "\n".join(f"  - {p}" for p in problems)
              + "\nSee docs/deployment.md, \"Security on the robot-lab link\" (wander certs, the users file, robot.toml), then "
                "wander up --profile robot --config robot.toml. On a bench with no network: --insecure.",
              file=sys.stderr)
        return None
    if args.port is not None:
        print("wander up --profile robot: a secured router listens where zenoh.listen says; set the ports there, "
              "not with --port", file=sys.stderr)
        return None
    if cfg.zenoh.connect and cfg.base_bridge.driver == "ros2":
        # The ROS side's router links in with no credentials: the base's ROS
        # 2 topics are all that link may carry (docs/operating.md, "Wiring beside the ROS
        # side's router").
        from wander.base_bridge.drivers.ros2_wire import ros_side_keys

        sec = cfg.zenoh.security
        sec.ros_side_keys, sec.ros_side_commands = ros_side_keys(cfg.base_bridge.ros2)
    inner = loopback_endpoint(cfg.zenoh.listen)
    return list(cfg.zenoh.listen), endpoint_port(inner)


def _start_tuning(stack: LocalStack, args, stop: threading.Event) -> threading.Thread:
    """A scripted session with the simulated subject, on a thread of its own."""
    from wander.consoles.cli import build_parser, cmd_tune

    def run() -> None:
        probe = open_session(stack.peer_config().zenoh)
        try:
            wait_alive(probe, Keys(stack.cfg.robot_id).alive(), stack.procs, timeout_s=30.0)
        finally:
            probe.close()
        print(f"tuning {args.tune} with the simulated subject: {stack.cfg.optimizer.trial_s:g} s on each set, "
              f"{H_MAX} comparisons\n", flush=True)
        tune_args = build_parser().parse_args(
            ["tune", "--subject", args.tune, "--simulated", "--connect", stack.endpoint,
             "--robot-id", stack.cfg.robot_id] + (["--config", args.config] if args.config else []))
        tune_args.set = args.set
        thread.tune_args = tune_args
        try:
            code = cmd_tune(tune_args)
        except Exception as exc:  # noqa: BLE001 - reported, and the stack is stopped
            print(f"tuning failed: {exc}", file=sys.stderr)
            code = 1
        thread.failed = code != 0

    thread = threading.Thread(target=run, name="tuning", daemon=True)
    thread.failed = False
    thread.start()
    return thread


def _say_kept(tuning: threading.Thread, subject: str) -> None:
    """Stopped mid-session: the session log is kept; say how to go on."""
    from wander.consoles.tuning import kept_message

    console = getattr(getattr(tuning, "tune_args", None), "console", None)
    st = None if console is None else console.last
    if st is not None and st.session_id and not st.finished:
        print(kept_message(st, subject).replace("wander tune --subject", "wander up --tune"), flush=True)


class _Monitor:
    """A one-line live status from the services' 1 Hz diagnostics."""

    def __init__(self, stack: LocalStack):
        self.session = open_session(stack.peer_config().zenoh)
        self.latest: dict[str, Diagnostics] = {}
        keys = Keys(stack.cfg.robot_id)
        self._inputs = Inputs(self.session, keys, name="launcher")
        self._diagnostics = self._inputs.mailbox(keys.diagnostics("*"))
        self._last_print = 0.0

    def show(self, elapsed: float) -> None:
        for d in self._diagnostics.take():
            self.latest[d.service] = d
        if elapsed - self._last_print < 1.0:
            return
        self._last_print = elapsed
        b = self.latest.get("base_bridge")
        a = self.latest.get("admittance")
        s = self.latest.get("sensor_bridge")
        if not (a and b and s):
            print(f"[{elapsed:6.1f} s] waiting for services...", flush=True)
            return
        try:
            bv, av = b.values_as(BaseBridgeValues), a.values_as(AdmittanceValues)
        except ValidationError as exc:  # a service of another version: say so, once a second
            print(f"[{elapsed:6.1f} s] unreadable diagnostics: {exc.errors()[0]['msg']}", flush=True)
            return
        print(
            f"[{elapsed:6.1f} s] robot x={bv.x:+.2f} m y={bv.y:+.2f} m yaw={math.degrees(bv.yaw):+6.1f} deg "
            f"speed={bv.speed:.2f} m/s | safety={av.state} M={av.M:.1f} D={av.D:.1f} | "
            f"wrench {s.published.get('wrench', 0)} sent, {a.dropped} dropped",
            flush=True,
        )
        if av.reason:
            print(f"           {av.reason}", flush=True)

    def close(self) -> None:
        try:
            self._inputs.close()
        finally:
            self.session.close()
