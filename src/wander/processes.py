"""Starting services as OS processes: ``wander up``, the benchmarks and the
integration tests all use this, so what they run is what a lab runs."""

from __future__ import annotations

import contextlib
import ctypes
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Callable

from wander.config import WanderConfig
from wander.ready import READY_FILE_ENV

# The module every service process runs (``wander run <name>``).
CLI_MODULE = "wander.consoles.cli"
STOP_GRACE_S = 1.5
_PR_SET_PDEATHSIG = 1


def free_port() -> int:
    """A port free at the moment of asking, for a person's default (a console
    or bridge beside another stack's). Not for a process started next: by its
    bind the port may be taken (an outgoing connection's is enough). Give such
    a process port 0 and read what it bound (wait_ready, start_router)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@contextlib.contextmanager
def refused_port():
    """A loopback TCP port that is bound and not listening while the block
    runs: connecting to it is refused, and no other process can take it
    meanwhile (a port merely free may be listened on by the time it is tried)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        yield s.getsockname()[1]


def listening(port: int, host: str = "127.0.0.1", timeout_s: float = 0.2) -> bool:
    try:
        with socket.create_connection((host, port), timeout=timeout_s):
            return True
    except OSError:
        return False


def wait_for_port(port: int, timeout_s: float = 10.0, host: str = "127.0.0.1") -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if listening(port, host):
            return
        time.sleep(0.05)
    raise TimeoutError(f"nothing listens on {host}:{port} after {timeout_s:g} s")


class StartFailed(RuntimeError):
    """A started process died, or did not say it was ready in time: with its
    exit code and the last lines it wrote, so the cause is in the failure."""

    def __init__(self, what: str, returncode: int | None, tail: str, waited_s: float):
        self.what, self.returncode, self.tail = what, returncode, tail
        how = (f"exited with code {returncode}" if returncode is not None
               else f"is running but did not say it was ready after {waited_s:.1f} s")
        super().__init__(f"{what} {how}" + (f"; its last output:\n{tail}" if tail else "; it wrote nothing"))


TAIL_LINES = 20


def output_tail(path: str | Path | None, lines: int = TAIL_LINES) -> str:
    """The last lines of a process's output file ("" if there is none)."""
    if path is None:
        return ""
    try:
        with open(path, errors="replace") as f:
            return "".join(f.readlines()[-lines:]).rstrip()
    except OSError:
        return ""


def wait_ready(proc: subprocess.Popen, ready_file: str | Path, timeout_s: float, what: str,
               output: str | Path | None = None) -> dict:
    """What ``proc`` wrote to its ready file (``wander.ready.announce``), once
    it has; StartFailed with its exit code and output if it dies first or
    stays silent past ``timeout_s``."""
    start = time.monotonic()
    while True:
        try:
            with open(ready_file) as f:
                return json.load(f)
        except (FileNotFoundError, json.JSONDecodeError):
            pass
        if proc.poll() is not None:
            raise StartFailed(what, proc.returncode, output_tail(output), time.monotonic() - start)
        if time.monotonic() - start > timeout_s:
            raise StartFailed(what, None, output_tail(output), time.monotonic() - start)
        time.sleep(0.02)


def ready_file_env(path: str | Path) -> dict[str, str]:
    """The environment that asks a started process to announce itself in ``path``."""
    return {READY_FILE_ENV: str(path)}


class PortTaken(Exception):
    """Something (another Zenoh router, often) already listens on the stack's router port."""

    def __init__(self, port: int, holder: str | None):
        self.port, self.holder = port, holder
        super().__init__(f"port {port} is taken" + (f" by {holder}" if holder else ""))


def port_holder(port: int) -> str | None:
    """Which process listens on a TCP port ("pid 123: zenohd ..."), from
    /proc; None where it cannot be seen (another namespace, no rights)."""
    inodes = set()
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        try:
            with open(table) as f:
                next(f)
                for line in f:
                    fields = line.split()
                    local, state, inode = fields[1], fields[3], fields[9]
                    if state == "0A" and int(local.rsplit(":", 1)[1], 16) == port:  # 0A: LISTEN
                        inodes.add(f"socket:[{inode}]")
        except OSError:
            continue
    if not inodes:
        return None
    for pid in filter(str.isdigit, os.listdir("/proc")):
        try:
            fds = os.listdir(f"/proc/{pid}/fd")
            if any(os.readlink(f"/proc/{pid}/fd/{fd}") in inodes for fd in fds):
                with open(f"/proc/{pid}/cmdline", "rb") as f:
                    cmd = f.read().replace(b"\0", b" ").decode(errors="replace").strip()
                return f"pid {pid}: {cmd[:120]}"
        except OSError:
            continue
    return None


def endpoint_port(endpoint: str) -> int | None:
    """The port of a ``proto/host:port`` endpoint."""
    try:
        return int(endpoint.split("#")[0].rsplit(":", 1)[1])
    except (IndexError, ValueError):
        return None


def port_free(port: int) -> bool:
    """Nothing listens on it, on any address (a bind to all of them succeeds)."""
    with socket.socket() as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind(("0.0.0.0", port))
        except OSError:
            return False
    return not listening(port)


def _die_with_parent() -> None:
    # A stack whose launcher dies must not keep moving the robot on its own.
    try:
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(_PR_SET_PDEATHSIG, signal.SIGTERM)
    except OSError:
        pass


def spawn_service(name: str, cfg: WanderConfig, output: IO | None = None,
                  prefix: tuple[str, ...] = (), ready_file: str | Path | None = None) -> subprocess.Popen:
    """``prefix`` runs it under another command, e.g. ("ip", "netns", "exec", NS);
    ``ready_file``: where it says what it bound once alive (wait_ready)."""
    env = dict(os.environ, WANDER_CONFIG_JSON=cfg.model_dump_json(), PYTHONUNBUFFERED="1")
    env.pop(READY_FILE_ENV, None)  # a started stack's own file is not its children's
    if ready_file is not None:
        env.update(ready_file_env(ready_file))
    return subprocess.Popen(
        [*prefix, sys.executable, "-m", CLI_MODULE, "run", name],
        env=env,
        stdout=output,
        stderr=subprocess.STDOUT if output is not None else None,
        stdin=subprocess.DEVNULL,
        start_new_session=True,
        preexec_fn=_die_with_parent,
    )


def stop_processes(procs: list[subprocess.Popen], grace_s: float = STOP_GRACE_S) -> None:
    """SIGTERM to all, then SIGKILL whatever is still running after the grace.
    A service stops on either signal the same way once it runs; one still
    importing dies quietly of SIGTERM, where SIGINT printed a traceback."""
    for p in procs:
        if p.poll() is None:
            try:
                p.send_signal(signal.SIGTERM)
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


ROUTER_START_S = 30.0


def start_router(cfg: WanderConfig, output: IO | None = None, prefix: tuple[str, ...] = (),
                 timeout_s: float = ROUTER_START_S) -> tuple[subprocess.Popen, list[str]]:
    """A router process (``cfg.zenoh`` in router mode) and the endpoints it
    listens on, ports chosen by the system where the configuration says 0,
    in the order configured; StartFailed, with its output, if it does not come up."""
    ready_dir = Path(tempfile.mkdtemp(prefix="wander-ready-"))
    try:
        proc = spawn_service("router", cfg, output, prefix, ready_file=ready_dir / "router.json")
        facts = wait_ready(proc, ready_dir / "router.json", timeout_s, "the Zenoh router", getattr(output, "name", None))
    finally:
        shutil.rmtree(ready_dir, ignore_errors=True)
    return proc, bound_in_order(cfg.zenoh.listen, facts["listen"])


def bound_in_order(configured: list[str], bound: list[str]) -> list[str]:
    """The configured endpoints with each port 0 replaced by the one bound for
    it: matched by protocol, in order (a router reports its locators by
    protocol), once the configured fixed ports are set aside."""
    fixed = {endpoint_port(e) for e in configured} - {0, None}
    by_proto: dict[str, list[str]] = {}
    for e in bound:
        if endpoint_port(e) not in fixed:
            by_proto.setdefault(e.split("/", 1)[0], []).append(e)
    out = []
    for e in configured:
        free = by_proto.get(e.split("/", 1)[0])
        if endpoint_port(e) == 0 and free:
            out.append(f"{e.split('#')[0].rsplit(':', 1)[0]}:{endpoint_port(free.pop(0))}")
        else:
            out.append(e)
    return out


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


# The control loop's services, in the order they start: the one list every stack and check uses.
CONTROL_LOOP: tuple[str, ...] = ("base_bridge", "admittance", "sensor_bridge")
# What ``wander up --profile`` starts, mirroring docker-compose.yml's profiles.
# The browser console (``console``) runs where the operator is: the sim host, the lab workstation.
PROFILES: dict[str, tuple[str, ...]] = {
    "sim": CONTROL_LOOP + ("optimizer", "recorder", "console"),
    "robot": CONTROL_LOOP,
    "lab": ("optimizer", "recorder", "console", "foxglove"),
}
# Added to any profile by ``wander up --foxglove`` (the lab profile has it already).
OPTIONAL_SERVICES = ("foxglove",)


@dataclass
class LocalStack:
    """A router on 127.0.0.1:port and the services as peers connected to it.
    Peers also listen on loopback, so after discovery through the router
    they exchange data directly (one hop). With ``remote`` (the lab profile)
    no router is started and the services connect to the robot's router.
    Port 0: the router binds one the system chooses, and ``port`` is it once started."""

    cfg: WanderConfig
    port: int
    services: tuple[str, ...] = CONTROL_LOOP
    output: IO | None = None
    procs: dict[str, subprocess.Popen] = field(default_factory=dict)
    router_listen: list[str] | None = None  # default: loopback only
    remote: str | None = None
    # Routers ours connects to: the ROS side's (zenoh-bridge-ros2dds, rmw_zenohd).
    router_connect: list[str] = field(default_factory=list)
    _ready_dir: Path | None = field(default=None, repr=False)
    _peer_users: Path | None = field(default=None, repr=False)

    @property
    def endpoint(self) -> str:
        return self.remote or f"tcp/127.0.0.1:{self.port}"

    def peer_config(self) -> WanderConfig:
        if self.remote:
            # Zenoh clients talk only to the router: the lab never reaches a
            # robot service directly, so the router's access control holds.
            return with_zenoh(self.cfg, mode="client", connect=[self.endpoint], listen=[], multicast_scouting=False)
        peer = with_zenoh(self.cfg, mode="peer", connect=[self.endpoint], listen=["tcp/127.0.0.1:0"],
                          multicast_scouting=False)
        if self._peer_users is not None:
            # A peer's own listener has no access control (only the router
            # enforces it): it must admit the robot identity alone, or another
            # identity's password on the robot PC would reach a service directly.
            peer.zenoh.security = peer.zenoh.security.model_copy(update={"users_file": str(self._peer_users)})
        return peer

    def _robot_only_users(self) -> Path | None:
        """With access control on our router: the users file's robot lines
        alone (0600, beside the ready files), for the peers' listeners."""
        sec = self.cfg.zenoh.security
        if self.remote is not None or not (sec.enabled and sec.users_file and sec.robot):
            return None
        lines = [line for line in Path(sec.users_file).read_text().splitlines()
                 if line.split(":", 1)[0].strip() in sec.robot]
        path = self._ready_dir / "robot-users.txt"
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
        with os.fdopen(fd, "w") as fh:
            fh.write("\n".join(lines) + "\n")
        return path

    def start(self) -> None:
        self._ready_dir = Path(tempfile.mkdtemp(prefix="wander-ready-"))
        if self.remote is None:
            # Checked first: with the port taken, our router would fail while
            # the services joined whatever listens there, unnoticed. Port 0
            # (tests, benchmarks) is the system's choice at bind, never taken.
            for port in {self.port, *filter(None, map(endpoint_port, self.router_listen or []))} - {0}:
                if not port_free(port):
                    raise PortTaken(port, port_holder(port))
            self.start_router()
        self._peer_users = self._robot_only_users()
        peer = self.peer_config()
        for name in self.services:
            self._spawn(name, peer)

    def _spawn(self, name: str, cfg: WanderConfig) -> None:
        ready = self._ready_dir / f"{name}.json"
        ready.unlink(missing_ok=True)
        self.procs[name] = spawn_service(name, cfg, self.output, ready_file=ready)

    def ready(self, name: str, timeout_s: float = ROUTER_START_S) -> dict:
        """What a service said once alive (the ports it bound), or StartFailed."""
        return wait_ready(self.procs[name], self._ready_dir / f"{name}.json", timeout_s, name,
                          getattr(self.output, "name", None))

    def start_router(self) -> None:
        # The router checks credentials (its users file) and shows none: a
        # Zenoh node that offers a username cannot link to one without a users
        # file, such as the ROS side's router it connects to.
        listen = self.router_listen or [self.endpoint]
        router = with_zenoh(self.cfg, mode="router", listen=listen,
                            connect=self.router_connect, multicast_scouting=False, user=None, password=None)
        self._spawn("router", router)
        # Starting Python and Zenoh takes a fraction of a second on an idle
        # machine and several seconds on a busy one; nothing else waits on it.
        try:
            bound = self.ready("router", ROUTER_START_S)["listen"]
        except StartFailed:
            if self.port and not port_free(self.port):
                # Taken between the check and its bind: what answers on the
                # port is not ours, and no service may join it.
                raise PortTaken(self.port, port_holder(self.port)) from None
            raise
        if self.port == 0:
            # The ports the system chose; the stack's own endpoint is the first listener.
            listen = bound_in_order(listen, bound)
            self.port = endpoint_port(listen[0]) or 0
            if self.router_listen:
                self.router_listen = listen

    def restart(self, name: str) -> None:
        """Start a service again (after it died), as it was started."""
        self._spawn(name, self.peer_config())

    def stop(self) -> None:
        # Services first, the router last, so nobody loses its link mid-shutdown.
        stop_processes([p for n, p in self.procs.items() if n != "router"])
        stop_processes([p for n, p in self.procs.items() if n == "router"])
        if self._ready_dir is not None:
            shutil.rmtree(self._ready_dir, ignore_errors=True)


# Services that ``wander up`` restarts after a crash: they are off the control
# loop and resume from disk (session logs, recordings). The control loop's
# services are not restarted behind the operator's back: their crash stops
# the robot and is reported.
RESTARTED = ("optimizer", "recorder", "simulated_subject", "console", "foxglove")
MAX_RESTARTS = 5


def _say_on_stderr(line: str) -> None:
    print(line, file=sys.stderr, flush=True)


@dataclass
class RestartSupervisor:
    """Watches a started stack's processes (``check``, called every so often):
    one that died is started again if it is off the control loop
    (``restarted``), up to ``max_restarts`` times; any other death is said
    once and counts as the stack's failure (``failed``)."""

    stack: LocalStack
    restarted: tuple[str, ...] = RESTARTED
    max_restarts: int = MAX_RESTARTS
    say: Callable[[str], None] = _say_on_stderr
    restarts: dict[str, int] = field(default_factory=dict)
    reported: set[str] = field(default_factory=set)

    def check(self) -> None:
        for name, p in list(self.stack.procs.items()):
            if p.poll() is None:
                continue
            if name in self.restarted and self.restarts.get(name, 0) < self.max_restarts:
                # Off the control loop and resumable from disk: bring it back.
                self.restarts[name] = self.restarts.get(name, 0) + 1
                self.say(f"\n!!! {name} exited with code {p.returncode}; restarting it "
                         f"({self.restarts[name]} of {self.max_restarts}) !!!\n")
                self.stack.restart(name)
            elif name not in self.reported:
                self.reported.add(name)
                self.say(f"\n!!! {name} exited with code {p.returncode}. The others hold safety: "
                         f"the controller and the base stop motion on silence. !!!\n")

    @property
    def failed(self) -> bool:
        """A process died that is not restarted (or not any more)."""
        return bool(self.reported)
