"""`wander up`: the local stack as processes, supervised, stopped by Ctrl-C."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time

import pytest

from wander.config import ZenohConfig
from wander.bus.keys import Keys
from wander.processes import PROFILES, free_port
from wander.bus.session import alive_services, open_session_within

pytestmark = pytest.mark.integration


@pytest.fixture
def up_process(tmp_path):
    procs = []

    def start(*args):
        port = free_port()
        out = open(tmp_path / "up.log", "w+")
        p = subprocess.Popen([sys.executable, "-m", "wander.consoles.cli", "up", "--port", str(port), *args],
                             stdout=out, stderr=subprocess.STDOUT, start_new_session=True, cwd=tmp_path)
        procs.append((p, out))
        return p, out, port

    yield start
    for p, out in procs:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait()
        out.close()


@pytest.fixture
def console():
    sessions = []

    def make(port):
        # a client of the router, as every console is (a peer would also
        # dial each service directly and see tokens only over those links);
        # a client needs the router up, which `wander up` starts first
        s = open_session_within(ZenohConfig(mode="client", connect=[f"tcp/127.0.0.1:{port}"]), 15.0)
        sessions.append(s)
        return s

    yield make
    for s in sessions:
        s.close()


def _alive(session) -> set[str]:
    return alive_services(session, Keys("wander1").alive())


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    # a zombie is gone for our purposes
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().split()[2] != "Z"
    except FileNotFoundError:
        return False


def test_up_reports_a_crash_and_ctrl_c_stops_everything_within_2_s(up_process, console):
    p, out, port = up_process()
    time.sleep(1.0)
    session = console(port)
    deadline = time.monotonic() + 30
    want = {"router", *PROFILES["sim"]}
    alive: set[str] = set()
    while time.monotonic() < deadline and not want <= alive:
        time.sleep(0.3)
        alive = _alive(session)
    assert want <= alive, open(out.name).read()
    log = open(out.name).read()
    pids = {name: int(pid) for name, pid in re.findall(r"^\s+(\w+)\s+pid (\d+)", log, re.M)}
    assert set(pids) == want
    os.kill(pids["sensor_bridge"], signal.SIGKILL)
    deadline = time.monotonic() + 5
    while time.monotonic() < deadline and "!!! sensor_bridge exited" not in open(out.name).read():
        time.sleep(0.1)
    assert "!!! sensor_bridge exited with code -9" in open(out.name).read()
    assert p.poll() is None  # the launcher carries on; the watchdogs hold safety
    # the optimizer is off the control loop and resumes from disk: it is restarted
    os.kill(pids["optimizer"], signal.SIGKILL)
    deadline = time.monotonic() + 10
    alive = set()
    while time.monotonic() < deadline and "optimizer" not in alive:
        time.sleep(0.2)
        alive = _alive(session) if "restarting" in open(out.name).read() else set()
    assert "optimizer exited with code -9; restarting it" in open(out.name).read()
    assert "optimizer" in alive, f"alive: {sorted(alive)}\n{open(out.name).read()}"
    pids.update({n: int(pid) for n, pid in re.findall(r"^\s+(\w+)\s+pid (\d+)", open(out.name).read(), re.M)})
    t0 = time.monotonic()
    p.send_signal(signal.SIGINT)
    p.wait(timeout=5)
    elapsed = time.monotonic() - t0
    print(f"\nwander up stopped in {elapsed:.2f} s")
    assert elapsed < 2.0
    assert not any(_pid_alive(pid) for pid in pids.values())
    assert "stopped all services" in open(out.name).read()


def test_robot_and_lab_profiles_meet_through_the_robot_router(up_process, console):
    robot, robot_out, port = up_process("--profile", "robot", "--insecure", "--quiet")
    lab = subprocess.Popen([sys.executable, "-m", "wander.consoles.cli", "up", "--profile", "lab", "--connect",
                            f"tcp/127.0.0.1:{port}"], stdout=open(robot_out.name + ".lab", "w"), stderr=subprocess.STDOUT,
                           start_new_session=True, cwd=os.path.dirname(robot_out.name))
    try:
        time.sleep(1.0)
        session = console(port)
        want = {"router", "sensor_bridge", "admittance", "base_bridge", "optimizer", "recorder"}
        deadline = time.monotonic() + 30
        alive: set[str] = set()
        while time.monotonic() < deadline and not want <= alive:
            time.sleep(0.3)
            alive = _alive(session)
        assert want <= alive, open(robot_out.name + ".lab").read()
        # unprotected, the robot's router stays on loopback: nothing off this computer reaches it
        assert f"listen tcp/127.0.0.1:{port}" in open(robot_out.name).read()
    finally:
        lab.send_signal(signal.SIGINT)
        lab.wait(5)
