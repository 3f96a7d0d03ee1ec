"""`wander up`: the local stack as processes, supervised, stopped by Ctrl-C."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from wander.config import ZenohConfig
from wander.bus.contract import Keys
from wander.processes import PROFILES
from wander.bus.session import alive_services, open_session_within

pytestmark = pytest.mark.integration


@pytest.fixture
def up_process(tmp_path):
    procs = []

    def start(*args):
        # --port 0: the router binds a port the system chooses and wander up
        # says which (a port picked "free" here could be taken before its bind).
        out = open(tmp_path / "up.log", "w+")
        p = subprocess.Popen([sys.executable, "-m", "wander.consoles.cli", "up", "--port", "0", *args],
                             stdout=out, stderr=subprocess.STDOUT, start_new_session=True, cwd=tmp_path)
        procs.append((p, out))
        return p, out, said_port(p, out.name)

    yield start
    for p, out in procs:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait()
        out.close()


def said_port(p: subprocess.Popen, log: str, timeout_s: float = 30.0) -> int:
    """The router's port, as wander up says it at start."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        text = open(log).read()
        if m := re.search(r"Zenoh router at tcp/127\.0\.0\.1:(\d+)", text):
            return int(m.group(1))
        if p.poll() is not None:
            raise AssertionError(f"wander up exited with code {p.returncode}:\n{text[-3000:]}")
        time.sleep(0.05)
    raise AssertionError(f"wander up said no router port after {timeout_s:g} s:\n{open(log).read()[-3000:]}")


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


def _processes_in(folder) -> list[int]:
    """Processes whose working directory is ``folder`` (what a stack started there left running)."""
    pids = []
    for proc in Path("/proc").iterdir():
        try:
            if proc.name.isdigit() and Path(os.readlink(proc / "cwd")) == Path(folder):
                pids.append(int(proc.name))
        except OSError:
            pass
    return pids


@pytest.mark.parametrize("after_s", [1.0, 3.5])
def test_ctrl_c_while_the_stack_starts_stops_it_without_a_traceback(tmp_path, after_s):
    out = open(tmp_path / "up.log", "w+")
    p = subprocess.Popen([sys.executable, "-m", "wander.consoles.cli", "up", "--port", "0", "--quiet"], stdout=out,
                         stderr=subprocess.STDOUT, start_new_session=True, cwd=tmp_path,
                         preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))  # as from a terminal
    try:
        time.sleep(after_s)
        os.killpg(p.pid, signal.SIGINT)  # a terminal's Ctrl-C: the launcher's group (each service has its own)
        p.wait(timeout=60)
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait()
        out.close()
    text = (tmp_path / "up.log").read_text()
    assert "Traceback" not in text and "KeyboardInterrupt" not in text, text
    assert p.returncode in (0, 130), (p.returncode, text)
    deadline = time.monotonic() + 10
    while _processes_in(tmp_path) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert not _processes_in(tmp_path), text
