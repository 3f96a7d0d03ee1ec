"""docs/operating.md's wiring beside the ROS side's router, followed as written. A Zenoh
router stands in for rmw_zenohd (or zenoh-bridge-ros2dds) on its default port
7447, and the fake ROS 2 base is an rmw_zenoh node on it: a peer connected to
that router. Where 7447 or 7448 is taken on this machine, the docs' port
numbers are rewritten to free ones; nothing else is changed."""

from __future__ import annotations

import json
import os
import shlex
import signal
import subprocess
import sys
import time

import pytest
import zenoh

from test_deployment import readme_wiring
from test_integration_access import readme_block
from wander.consoles.certs import make_certs
from wander.base_bridge.drivers import ros2_wire as ros2
from wander.bus.contract import Keys
from wander.bus.messages import Diagnostics, Odometry
from wander.processes import CLI_MODULE, free_port, port_free, wait_for_port

pytestmark = pytest.mark.integration

ROS_PORT, OUR_PORT, SERVICES_PORT = 7447, 7448, 7449  # as the docs name them


def _port(default: int) -> int:
    # the docs' ports (below Linux's ephemeral range, so no outgoing connection
    # holds one); another only where something already has the docs'.
    return default if port_free(default) else free_port()


class Procs:
    """The test's processes, each in its own process group, all reaped."""

    def __init__(self, tmp_path):
        self.tmp_path = tmp_path
        self.procs: list[tuple[subprocess.Popen, object]] = []
        self.env = dict(os.environ, PYTHONUNBUFFERED="1", WANDER_SENSOR_BRIDGE__PERSON__PATH="push_forward")

    def wander(self, args: list[str]) -> subprocess.Popen:
        log = open(self.tmp_path / f"{len(self.procs)}-{args[1]}.log", "w+")
        p = subprocess.Popen([sys.executable, "-m", CLI_MODULE, *args], cwd=self.tmp_path, env=self.env,
                             stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, start_new_session=True)
        self.procs.append((p, log))
        return p

    @staticmethod
    def _read(log) -> str:
        log.flush()
        log.seek(0)
        return log.read()

    def log_of(self, proc: subprocess.Popen) -> str:
        return next(self._read(log) for p, log in self.procs if p is proc)

    def logs(self) -> str:
        return "\n".join(f"--- {p.args[3:]} (exit {p.poll()})\n" + self._read(log)[-2000:] for p, log in self.procs)

    def stop(self) -> None:
        for p, _ in reversed(self.procs):  # the ROS side's router last
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGINT)
                try:
                    p.wait(5.0)
                except subprocess.TimeoutExpired:
                    os.killpg(p.pid, signal.SIGKILL)
                    p.wait()
        for _, log in self.procs:
            log.close()


@pytest.fixture
def procs(tmp_path):
    made = Procs(tmp_path)
    yield made
    made.stop()


def _ros_side(procs: Procs, port: int) -> None:
    procs.wander(["run", "router", "--mode", "router", "--listen", f"tcp/127.0.0.1:{port}"])
    wait_for_port(port)


def _client(endpoint: str, credentials: tuple[str, str] | None = None) -> zenoh.Session:
    conf = zenoh.Config()
    conf.insert_json5("mode", '"client"')
    conf.insert_json5("connect/endpoints", json.dumps([endpoint]))
    if credentials:
        conf.insert_json5("transport/auth/usrpwd/user", json.dumps(credentials[0]))
        conf.insert_json5("transport/auth/usrpwd/password", json.dumps(credentials[1]))
    return zenoh.open(conf)


def _watch(endpoint: str, credentials: tuple[str, str] | None, base_endpoint: str):
    """Client sessions recording odometry (where the lab reads it) and the
    fake base's diagnostics (on the ROS side's router, where the base is: our
    router lets the ROS side's link carry the base's ROS topics, not our keys)."""
    session, base_side = _client(endpoint, credentials), _client(base_endpoint)
    keys = Keys("wander1")
    return (session, base_side), session.declare_subscriber(keys.odom), base_side.declare_subscriber(
        keys.diagnostics("fake_ros2_base"))


@pytest.mark.parametrize("wiring", ["beside", "clients"])
def test_readme_wiring_beside_the_ros_sides_router(wiring, procs):
    ros_port, our_port, services_port = _port(ROS_PORT), _port(OUR_PORT), _port(SERVICES_PORT)

    def as_here(text: str) -> str:
        return (text.replace(str(ROS_PORT), str(ros_port)).replace(str(OUR_PORT), str(our_port))
                .replace(str(SERVICES_PORT), str(services_port)))

    toml, commands = readme_wiring()[wiring]
    if wiring == "beside":  # the certificates and users of docs/deployment.md's security section, made as it says
        make_certs(procs.tmp_path / "certs", [], ["lab1", "viewer"])
        (procs.tmp_path / "users.txt").write_text(readme_block("users.txt"))
    config_name = toml.splitlines()[0].lstrip("# ").strip()
    (procs.tmp_path / config_name).write_text(as_here(toml))
    _ros_side(procs, ros_port)
    # The robot's ROS 2 base: an rmw_zenoh node, a peer of its router.
    procs.wander(["run", "fake_ros2_base", "--config", config_name, "--mode", "peer",
                  "--connect", f"tcp/127.0.0.1:{ros_port}", "--listen", "tcp/127.0.0.1:0",
                  # a ROS node has none of our credentials
                  "--set", "zenoh.user=null", "--set", "zenoh.security.users_file=null"])
    for command in commands:
        procs.wander(shlex.split(as_here(command))[1:])
    # The lab reaches our router where there is one, else the robot's only router.
    # (beside: through our router's loopback listener, as a console on the robot)
    lab_port = services_port if wiring == "beside" else ros_port
    wait_for_port(lab_port, 20.0)
    sessions, odom_sub, diag_sub = _watch(f"tcp/127.0.0.1:{lab_port}",
                                          ("robot", "change-me-robot") if wiring == "beside" else None,
                                          f"tcp/127.0.0.1:{ros_port}")
    try:
        deadline, x, diag = time.monotonic() + 40.0, 0.0, None
        while time.monotonic() < deadline and not (x > 0.5 and diag and diag.values["twists"] > 200):
            for s in iter(odom_sub.try_recv, None):
                x = Odometry.from_bytes(s.payload.to_bytes()).x
            for s in iter(diag_sub.try_recv, None):
                diag = Diagnostics.from_bytes(s.payload.to_bytes())
            time.sleep(0.05)
        assert x > 0.5 and diag is not None, f"the base did not move (x = {x:.2f})\n{procs.logs()}"
        assert diag.values["attachments_ok"] == diag.values["twists"] > 200
        assert f"MP /robot/robotnik_base_controller/cmd_vel {ros2.dds_type_name(ros2.TWIST)} " \
               f"{ros2.HUMBLE_TYPE_HASH} wander_base_bridge" in diag.values["graph"], diag.values["graph"]
        if wiring == "beside":
            # The ROS side's link is no identity: nothing it sends under our keys reaches our services.
            ours, ros_side = sessions
            keys = Keys("wander1")
            marked = []
            sub = ours.declare_subscriber("wander/**", lambda s: marked.append(str(s.key_expr))
                                          if b"4242.25" in s.payload.to_bytes() else None)
            time.sleep(0.5)
            for k in (keys.cmd_vel, keys.estop_released, keys.params, keys.safety, keys.estop):
                for _ in range(10):
                    ros_side.put(k, b'{"stamp": 4242.25}')
            time.sleep(1.0)
            sub.undeclare()
            assert marked == [], marked
    finally:
        odom_sub.undeclare()
        diag_sub.undeclare()
        for session in sessions:
            session.close()


def test_wander_up_on_the_ros_sides_port_says_what_to_do(procs):
    ros_port = _port(ROS_PORT)
    _ros_side(procs, ros_port)
    p = procs.wander(["up", "--profile", "robot", "--insecure", "--port", str(ros_port)])
    assert p.wait(30) == 1, procs.logs()
    out = procs.log_of(p)
    assert f"port {ros_port} is taken, by pid " in out and "run router" in out  # names the ROS side's router
    assert "Wiring beside the ROS side's router" in out and "nothing was started" in out
    assert "up: robot" not in out  # no service of ours joined the ROS side's router
