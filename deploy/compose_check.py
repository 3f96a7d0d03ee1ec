"""``make compose-test``: the docker-compose deployment on a real engine.

The same steps as docs/deployment.md, "Deploying with docker-compose", run for real:

1. install what is missing from Debian's packages (docker.io, docker-compose,
   debootstrap);
2. start dockerd if none answers (and stop it again at the end);
3. the base image ``wander-base:<suite>`` made from Debian's packages with
   debootstrap (no image registry), its tarball cached in the cache folder;
4. ``make image BASE_IMAGE=wander-base:<suite>``: the project's wheels, then
   ``wander:latest`` built with no network;
5. the sim profile up, the router published on a free host port
   (``ROUTER_PORT``); from the host, over that port: the robot moves (its
   odometry), ``wander estop`` is confirmed by both latches and stops it,
   ``wander estop --release`` is confirmed, ``wander status`` answers;
6. the robot profile with the folders deploy/make-config.sh makes (its
   certificates from ``wander certs``): its router refuses a plain-TCP
   client and links the workstation over TLS; the loop comes up on the
   host's network and the workstation sees the robot move; the lab profile
   and the console container answer over TLS;
7. everything torn down (containers, networks; the images stay cached).

Each step's duration is printed at the end. A step that cannot be done fails
the test with the reason; nothing is skipped.

Variables (not WANDER_*, which are the stack's settings): COMPOSE_TEST_CACHE
(default /var/cache/wander-compose-test), COMPOSE_TEST_SUITE (bookworm),
COMPOSE_TEST_MIRROR (http://deb.debian.org/debian).
"""

from __future__ import annotations

import contextlib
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
from pathlib import Path

from wander.processes import free_port, listening

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent  # the project's virtual environment: wander, pip
CACHE = Path(os.environ.get("COMPOSE_TEST_CACHE", "/var/cache/wander-compose-test"))
SUITE = os.environ.get("COMPOSE_TEST_SUITE", "bookworm")
MIRROR = os.environ.get("COMPOSE_TEST_MIRROR", "http://deb.debian.org/debian")
BASE_IMAGE = f"wander-base:{SUITE}"
# What the base image needs beyond minbase: Python with venv (the image's
# virtual environment installs the wheels).
BASE_PACKAGES = ["python3", "python3-venv"]
APT_PACKAGES = {"dockerd": "docker.io", "docker-compose": "docker-compose", "debootstrap": "debootstrap"}
ROBOT_ID = "wander1"
# How far the simulated robot must have moved, seen from the host, to count as moving.
MOVED_M = 0.10
MOVE_TIMEOUT_S = 60.0


class Failed(Exception):
    """A step could not be done; the message says why."""


# ----- running things ---------------------------------------------------------------------------
def run(cmd: list[str], *, check: bool = True, timeout: float | None = 900, env: dict | None = None,
        quiet: bool = False, cwd: Path = ROOT) -> subprocess.CompletedProcess:
    if not quiet:
        print("+ " + " ".join(cmd), flush=True)
    try:
        r = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)
    except FileNotFoundError as exc:
        raise Failed(f"{cmd[0]}: not found ({exc})") from None
    except subprocess.TimeoutExpired as exc:
        raise Failed(f"{' '.join(cmd)}: no end after {timeout:g} s; output so far:\n"
                     f"{(exc.stdout or b'')[-3000:]!s}\n{(exc.stderr or b'')[-3000:]!s}") from None
    if check and r.returncode != 0:
        raise Failed(f"{' '.join(cmd)} exited {r.returncode}:\n{r.stdout[-4000:]}\n{r.stderr[-4000:]}")
    return r


def docker_cli() -> str:
    # The engine's own client first (Debian's docker.io); any docker on PATH otherwise.
    for path in ("/usr/bin/docker", shutil.which("docker")):
        if path and os.access(path, os.X_OK):
            return path
    raise Failed("no docker client (apt-get install docker.io)")


def wait_until(what: str, cond, timeout_s: float, period_s: float = 0.25):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        got = cond()
        if got:
            return got
        time.sleep(period_s)
    raise Failed(f"{what}: not after {timeout_s:g} s")


class Steps:
    """Named steps with their durations, printed as a table at the end."""

    def __init__(self) -> None:
        self.done: list[tuple[str, float, str]] = []

    @contextlib.contextmanager
    def __call__(self, name: str):
        print(f"\n=== {name}", flush=True)
        start = time.monotonic()
        status = "FAILED"
        try:
            yield
            status = "ok"
        finally:
            took = time.monotonic() - start
            self.done.append((name, took, status))
            print(f"=== {name}: {status} in {took:.1f} s", flush=True)

    def table(self) -> str:
        width = max((len(n) for n, _, _ in self.done), default=10)
        lines = [f"{'step':<{width}}  {'seconds':>8}  status"]
        lines += [f"{n:<{width}}  {t:8.1f}  {s}" for n, t, s in self.done]
        lines.append(f"{'total':<{width}}  {sum(t for _, t, _ in self.done):8.1f}")
        return "\n".join(lines)


# ----- 1. the tools -----------------------------------------------------------------------------
def install_tools() -> None:
    missing = [pkg for tool, pkg in APT_PACKAGES.items() if shutil.which(tool) is None]
    if not missing:
        print("docker.io, docker-compose and debootstrap are installed")
        return
    if os.geteuid() != 0:
        raise Failed(f"missing {', '.join(missing)} and not root: apt-get install {' '.join(missing)}")
    env = dict(os.environ, DEBIAN_FRONTEND="noninteractive")
    run(["apt-get", "update", "-q"], env=env)
    # No service start from the package scripts: step 2 starts the engine itself.
    policy = Path("/usr/sbin/policy-rc.d")
    made_policy = not policy.exists()
    if made_policy:
        policy.write_text("#!/bin/sh\nexit 101\n")
        policy.chmod(0o755)
    try:
        run(["apt-get", "install", "-y", "-q", "--no-install-recommends", *missing], env=env)
    finally:
        if made_policy:
            policy.unlink()
    still = [pkg for tool, pkg in APT_PACKAGES.items() if shutil.which(tool) is None]
    if still:
        raise Failed(f"installed {', '.join(missing)} but still missing: {', '.join(still)}")


# ----- 2. the engine ----------------------------------------------------------------------------
def engine_answers(docker: str) -> bool:
    return run([docker, "info", "--format", "{{.ServerVersion}}"], check=False, quiet=True,
               timeout=20).returncode == 0


class Engine:
    """dockerd: the running one, or one started here and stopped at the end."""

    def __init__(self) -> None:
        self.proc: subprocess.Popen | None = None
        self.log = CACHE / "dockerd.log"
        self.docker = ""

    def start(self) -> None:
        self.docker = docker_cli()
        if engine_answers(self.docker):
            print("dockerd already runs: " + run([self.docker, "info", "--format", "{{.ServerVersion}}"],
                                               quiet=True).stdout.strip())
            return
        dockerd = shutil.which("dockerd")
        if dockerd is None:
            raise Failed("no dockerd (apt-get install docker.io)")
        if os.geteuid() != 0:
            raise Failed("dockerd does not run and starting it needs root")
        CACHE.mkdir(parents=True, exist_ok=True)
        print(f"starting {dockerd} (log: {self.log})")
        with open(self.log, "w") as log:
            self.proc = subprocess.Popen([dockerd], stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                         start_new_session=True)
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                raise Failed(f"dockerd exited {self.proc.returncode}: the engine cannot start here:\n"
                             + self.tail())
            if engine_answers(self.docker):
                print("dockerd answers: " + run([self.docker, "info", "--format", "{{.ServerVersion}} "
                                                 "{{.Driver}}"], quiet=True).stdout.strip())
                return
            time.sleep(0.5)
        raise Failed("dockerd started but does not answer after 60 s:\n" + self.tail())

    def tail(self, lines: int = 30) -> str:
        try:
            return "\n".join(self.log.read_text(errors="replace").splitlines()[-lines:])
        except OSError:
            return "(no log)"

    def stop(self) -> None:
        if self.proc is None or self.proc.poll() is not None:
            return
        self.proc.send_signal(signal.SIGTERM)
        try:
            self.proc.wait(30)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
        print("dockerd stopped (it was started by this test)")


# ----- 3. the base image, from Debian's packages ------------------------------------------------
def image_exists(docker: str, ref: str) -> bool:
    return run([docker, "image", "inspect", ref], check=False, quiet=True).returncode == 0


def base_image(docker: str) -> None:
    """``wander-base:<suite>``: kept by the engine between runs; its tarball is
    kept in the cache folder (a new engine imports it in seconds); made with
    debootstrap only on a machine that has neither."""
    if image_exists(docker, BASE_IMAGE):
        print(f"{BASE_IMAGE} is in the engine (cached)")
        return
    tarball = CACHE / f"wander-base-{SUITE}.tar"
    if not tarball.exists():
        CACHE.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryDirectory(prefix="wander-rootfs-", dir=CACHE) as tmp:
            rootfs = Path(tmp) / "rootfs"
            run(["debootstrap", "--variant=minbase", f"--include={','.join(BASE_PACKAGES)}", SUITE, str(rootfs),
                 MIRROR], timeout=1500)
            # What an image does not need: the downloaded packages and the package lists.
            for sub in ("var/cache/apt/archives", "var/lib/apt/lists"):
                for p in (rootfs / sub).glob("*"):
                    if p.is_file():
                        p.unlink()
            partial = tarball.with_suffix(".partial")
            run(["tar", "-C", str(rootfs), "--numeric-owner", "-cf", str(partial), "."])
            partial.rename(tarball)  # only a whole tarball is ever cached
    else:
        print(f"base tarball cached: {tarball}")
    with open(tarball, "rb") as f:
        r = subprocess.run([docker, "import", "-c", "ENV LANG=C.UTF-8", "-", BASE_IMAGE], stdin=f,
                           capture_output=True, text=True, timeout=600)
    if r.returncode != 0:
        raise Failed(f"docker import of {tarball} failed: {r.stderr.strip()}")
    check = run([docker, "run", "--rm", "--network", "none", BASE_IMAGE, "python3", "-c",
                 "import venv, sys; print(sys.version.split()[0])"])
    print(f"{BASE_IMAGE}: python {check.stdout.strip()}")


# ----- 4. the project's image -------------------------------------------------------------------
def project_image(docker: str) -> None:
    wheels = CACHE / "wheels"
    wheels.mkdir(parents=True, exist_ok=True)
    run(["make", "image", f"BASE_IMAGE={BASE_IMAGE}", f"DOCKER={docker}", f"WHEEL_CACHE={wheels}"], timeout=1500)
    # The dependencies' wheels for the next run: it resolves them with no index.
    for whl in (ROOT / "wheels" / "deps").glob("*.whl"):
        if not (wheels / whl.name).exists():
            shutil.copy2(whl, wheels / whl.name)
    r = run([docker, "run", "--rm", "--network", "none", "wander:latest", "wander", "keys"], quiet=True)
    if "base/odom" not in r.stdout:
        raise Failed(f"wander:latest does not run wander: {r.stdout[-500:]} {r.stderr[-500:]}")
    size = run([docker, "image", "inspect", "wander:latest", "--format", "{{.Size}}"], quiet=True).stdout.strip()
    print(f"wander:latest: {int(size) / 1e6:.0f} MB")


# ----- 5, 6. compose ----------------------------------------------------------------------------
class Compose:
    """docker-compose on the repository's file, in a project of its own (so
    that nothing else on the machine is touched) with its own variables."""

    def __init__(self, project: str, variables: dict[str, str]) -> None:
        self.project = project
        self.env = dict(os.environ, **variables)
        # The test's variables only: nothing of the caller's WANDER_* reaches the containers.
        for name in list(self.env):
            if name.startswith("WANDER_"):
                del self.env[name]

    def __call__(self, *args: str, check: bool = True, timeout: float = 300) -> subprocess.CompletedProcess:
        return run(["docker-compose", "-f", str(ROOT / "docker-compose.yml"), "-p", self.project, *args],
                   env=self.env, check=check, timeout=timeout)

    def logs(self) -> str:
        r = self("--profile", "sim", "--profile", "robot", "logs", "--no-color", "--tail", "40", check=False)
        return r.stdout[-12000:] + r.stderr[-2000:]

    def down(self) -> None:
        self("--profile", "sim", "--profile", "robot", "--profile", "lab", "down", "--volumes", "--remove-orphans",
             "--timeout", "5", check=False)


def console(*args: str, timeout: float = 30) -> subprocess.CompletedProcess:
    """A ``wander`` console on the host, as an operator runs it."""
    env = {k: v for k, v in os.environ.items() if not k.startswith("WANDER_")}
    start = time.monotonic()
    r = run([str(BIN / "wander"), *args], check=False, timeout=timeout, env=env)
    print(f"  (wander {args[0]}: exit {r.returncode} after {time.monotonic() - start:.1f} s)")
    return r


def client_session(endpoint: str, **zenoh_settings):
    from wander.bus.session import open_session
    from wander.config import ZenohConfig

    return open_session(ZenohConfig.model_validate({"mode": "client", "connect": [endpoint], **zenoh_settings}))


class OdometryWatch:
    """The robot's odometry as the host sees it over the published port."""

    def __init__(self, endpoint: str, zenoh_cfg=None) -> None:
        from wander.bus.inputs import Fifo, Inputs
        from wander.bus.contract import Keys
        from wander.bus.messages import Odometry

        self.samples: list = []
        self.lock = threading.Lock()
        self.session = wait_until(f"a Zenoh client session to {endpoint}", lambda: self._open(endpoint, zenoh_cfg),
                                  30, 1.0)

        def on_odom(odom: Odometry) -> None:
            with self.lock:
                self.samples.append((time.monotonic(), odom))

        keys = Keys(ROBOT_ID)
        self.inputs = Inputs(self.session, keys, name="compose-check")
        self.inputs.subscribe(keys.odom, on_odom, queue=Fifo(100_000))

    @staticmethod
    def _open(endpoint: str, zenoh_cfg):
        import zenoh

        from wander.bus.session import open_session

        try:
            return client_session(endpoint) if zenoh_cfg is None else open_session(zenoh_cfg)
        except zenoh.ZError:
            return None

    def since(self, t0: float) -> list:
        with self.lock:
            return [o for t, o in self.samples if t >= t0]

    def close(self) -> None:
        with contextlib.suppress(Exception):
            self.inputs.close()
        with contextlib.suppress(Exception):
            self.session.close()


def wait_moving(watch: OdometryWatch, timeout_s: float) -> str:
    t0 = time.monotonic()

    def moved():
        seen = watch.since(t0)
        if len(seen) < 2:
            return None
        first = seen[0]
        far = max(math.hypot(o.x - first.x, o.y - first.y) for o in seen)
        fast = max(math.hypot(o.vx, o.vy) for o in seen)
        if far >= MOVED_M and fast > 0.05:
            return (f"moved {far:.2f} m (up to {fast:.2f} m/s) in {time.monotonic() - t0:.1f} s, "
                    f"{len(seen)} odometry samples, seq {seen[0].seq}..{seen[-1].seq}")
        return None

    try:
        return wait_until(f"the robot moving {MOVED_M} m (odometry seen from the host)", moved, timeout_s)
    except Failed as exc:
        seen = watch.since(t0)
        last = seen[-1] if seen else None
        raise Failed(f"{exc}; {len(seen)} odometry samples, last {last}") from None


def wait_stopped(watch: OdometryWatch, within_s: float = 1.0) -> str:
    """After the e-stop the base stops at once: its velocity is zero within ``within_s``."""
    t0 = time.monotonic()
    time.sleep(within_s)
    seen = watch.since(t0)
    if len(seen) < 10:
        raise Failed(f"only {len(seen)} odometry samples in {within_s:g} s after the e-stop: is the base alive?")
    tail = seen[len(seen) // 2:]
    fastest = max(math.hypot(o.vx, o.vy) + abs(o.wz) for o in tail)
    if fastest > 1e-3:
        raise Failed(f"the base still moves after the e-stop: up to {fastest:.3f} (m/s + rad/s) over the last "
                     f"{len(tail)} samples")
    return f"stopped: {len(tail)} odometry samples at zero velocity"


def sim_profile(steps: Steps, compose: Compose, port: int) -> None:
    endpoint = f"tcp/127.0.0.1:{port}"
    remote = ["--mode", "client", "--connect", endpoint]
    with steps("sim: up"):
        compose("--profile", "sim", "up", "-d")
        wait_until(f"the router published on 127.0.0.1:{port}", lambda: listening(port, timeout_s=0.3), 60)
    watch = None
    try:
        with steps("sim: the robot moves (odometry over the published port)"):
            watch = OdometryWatch(endpoint)
            print(wait_moving(watch, MOVE_TIMEOUT_S))
        with steps("sim: wander estop, confirmed by both latches"):
            r = console("estop", *remote, "--reason", "compose test")
            print(r.stdout + r.stderr)
            if r.returncode != 0 or "confirmed by admittance and base_bridge" not in r.stdout:
                raise Failed(f"wander estop exited {r.returncode}: {r.stdout} {r.stderr}")
            print(wait_stopped(watch))
        with steps("sim: wander status (both latches engaged)"):
            r = console("status", *remote)
            print(r.stdout[-600:] + r.stderr)
            if r.returncode != 0 or "controller ENGAGED, base bridge ENGAGED" not in r.stdout:
                raise Failed(f"wander status exited {r.returncode}: {r.stdout[-2000:]} {r.stderr}")
        with steps("sim: wander estop --release, confirmed"):
            r = console("estop", "--release", *remote)
            print(r.stdout + r.stderr)
            if r.returncode != 0 or "confirmed by admittance and base_bridge" not in r.stdout:
                raise Failed(f"wander estop --release exited {r.returncode}: {r.stdout} {r.stderr}")
            r = console("status", *remote)
            if r.returncode != 0 or "controller released, base bridge released" not in r.stdout:
                raise Failed(f"wander status after the release exited {r.returncode}: {r.stdout[-2000:]} {r.stderr}")
            print("wander status: both latches released")
    except Failed:
        print(compose.logs())
        raise
    finally:
        if watch is not None:
            watch.close()


def robot_profile(steps: Steps, compose: Compose, out: Path, tls_port: int) -> None:
    """The robot profile, configured from the folder deploy/make-config.sh made
    (certificates from ``wander certs``), as deploy/robot/README.md says."""
    import zenoh

    from wander.config import load_config

    laptop = out / "lab-lab1" / "laptop.toml"
    lab_zenoh = load_config(laptop, env={}).zenoh
    try:
        with steps("robot: the secured router up (TLS, users, access control)"):
            compose("--profile", "robot", "up", "-d", "robot_router")
            wait_until(f"the robot router's TLS listener on {tls_port}", lambda: listening(tls_port, timeout_s=0.3), 60)
        with steps("robot: plain TCP gets no link; the workstation links over TLS"):
            plain = f"tcp/127.0.0.1:{tls_port}"
            for creds in ({}, {"user": lab_zenoh.user, "password": lab_zenoh.password}):
                try:
                    session = client_session(plain, **creds)
                except zenoh.ZError as exc:
                    print(f"plain TCP to {plain}{' with a valid password' if creds else ''}: no link "
                          f"({str(exc).split(' at /')[0][:100]})")
                    continue
                session.close()
                raise Failed(f"the robot router accepted a plain TCP link on {plain} (no TLS)")
            r = console("status", "--mode", "client", "--connect", plain)
            if r.returncode == 0:
                raise Failed(f"wander status answered over plain TCP to the robot router: {r.stdout}")
            print(f"wander status over plain TCP: exit {r.returncode}: {r.stderr.strip()[:160]}")
            from wander.bus.session import open_session

            open_session(lab_zenoh).close()
            print(f"lab1 (certificate and password) linked over TLS to {lab_zenoh.connect[0]}")
        with steps("robot: the loop up on the host's network, seen from the workstation over TLS"):
            compose("--profile", "robot", "up", "-d")
            r = wait_until("wander status --config laptop.toml answering over TLS",
                           lambda: (lambda r: r if r.returncode == 0 else None)(
                               console("status", "--config", str(laptop))), 60, 1.0)
            print(r.stdout[-400:])
        with steps("robot: the robot moves, its odometry seen by the workstation over TLS"):
            watch = OdometryWatch(lab_zenoh.connect[0], lab_zenoh)
            try:
                print(wait_moving(watch, MOVE_TIMEOUT_S))
            finally:
                watch.close()
        with steps("lab: the lab profile up, a console container over TLS"):
            compose("--profile", "lab", "up", "-d")
            r = wait_until("docker-compose run --rm console wander status answering over TLS",
                           lambda: (lambda r: r if r.returncode == 0 else None)(
                               compose("run", "--rm", "console", "wander", "status", check=False)), 60, 1.0)
            alive = [line for line in r.stdout.splitlines() if line.startswith("services alive")]
            print(f"the console container answered: {alive[0] if alive else r.stdout[-300:]}")
    except Failed:
        print(compose.logs())
        raise


def robot_deploy_folder(tmp: Path, inner_port: int, tls_port: int, robot_host: str) -> Path:
    """The folders deploy/make-config.sh makes, with this test's ports (the robot
    profile shares the host's network, where 7447 may be taken)."""
    run([str(ROOT / "deploy" / "make-config.sh"), "--out", str(tmp), "--robot-host", robot_host,
         "--control", "lab1", "--telemetry", "viewer", "--tls-port", str(tls_port),
         "--loopback-port", str(inner_port)], env=dict(os.environ, WANDER_BIN=str(BIN / "wander")))
    robot = tmp / "robot"
    for must in ("router.toml", "services.toml", "users.txt", "certs/ca.pem", "certs/robot.pem", "certs/robot.key"):
        if not (robot / must).exists():
            raise Failed(f"deploy/make-config.sh made no robot/{must}")
    if list(robot.rglob("ca.key")):
        raise Failed("the robot's folder holds the CA's key")
    return robot


# ----- the robot's address as the lab containers reach it ----------------------------------------
def bridge_address(network: dict, interface_address) -> str:
    """The host's IPv4 address on an engine network, from ``docker network inspect``'s record.

    The IPAM record names a gateway only when the bridge interface had an
    address before dockerd started: on a fresh machine (no docker0 yet) it
    holds the subnet alone, and the address is then the interface's own,
    read by ``interface_address(name)`` (None when it has none).
    """
    for config in (network.get("IPAM") or {}).get("Config") or []:
        gateway = (config or {}).get("Gateway", "")
        if gateway and ":" not in gateway:
            return gateway
    name = (network.get("Options") or {}).get("com.docker.network.bridge.name", "")
    address = interface_address(name) if name else None
    if not address:
        raise Failed(f"the engine's bridge network names no gateway and its interface {name or '(unnamed)'} "
                     f"has no IPv4 address: the lab containers could not reach the robot")
    return address


def interface_ipv4(name: str) -> str | None:
    out = run(["ip", "-4", "-o", "addr", "show", "dev", name], check=False, quiet=True).stdout.split()
    return out[out.index("inet") + 1].split("/")[0] if "inet" in out else None


def bridge_host_address(docker: str) -> str:
    record = json.loads(run([docker, "network", "inspect", "bridge"], quiet=True).stdout)[0]
    return bridge_address(record, interface_ipv4)


# ----- the whole test ---------------------------------------------------------------------------
def main() -> int:
    steps = Steps()
    engine = Engine()
    compose: Compose | None = None
    tmp = Path(tempfile.mkdtemp(prefix="wander-compose-"))
    ok = False
    try:
        with steps("install docker.io, docker-compose, debootstrap (when missing)"):
            install_tools()
        with steps("engine: dockerd"):
            engine.start()
        with steps(f"base image {BASE_IMAGE} (debootstrap, cached)"):
            base_image(engine.docker)
        with steps("make image: wheels, then wander:latest with no network"):
            project_image(engine.docker)
        port, inner, tls = free_port(), free_port(), free_port()
        host = bridge_host_address(engine.docker)
        deploy = robot_deploy_folder(tmp, inner, tls, host)
        compose = Compose(f"wanderci{os.getpid()}", {"ROUTER_PORT": str(port), "ROBOT_CONFIG_DIR": str(deploy),
                                                     "LAB_CONFIG_DIR": str(tmp / "lab-lab1")})
        sim_profile(steps, compose, port)
        with steps("sim: down"):
            compose.down()
        robot_profile(steps, compose, tmp, tls)
        ok = True
    except Failed as exc:
        print(f"\ncompose test FAILED: {exc}", file=sys.stderr)
    finally:
        with steps("teardown"):
            if compose is not None:
                compose.down()
            engine.stop()
            shutil.rmtree(tmp, ignore_errors=True)
        print("\n" + steps.table())
    print("\ncompose test " + ("passed" if ok else "FAILED"))
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
