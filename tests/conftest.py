"""Fixtures for integration tests: a local stack of real OS processes on a
free port, and a bus client that records what it hears. Every process and
session is reaped by a finalizer, pass or fail."""

from __future__ import annotations

import contextlib
import json
import os
import subprocess
import threading
import time
from dataclasses import dataclass

import pytest
import zenoh

from wander.config import load_config
from wander.processes import ROBOT_RT_PRIORITY, LocalStack
from wander.bus.inputs import Fifo, Inputs
from wander.bus.messages import Message
from wander.bus.session import open_session, wait_alive


@dataclass
class Heard:
    rx: float  # time.monotonic() at receipt
    msg: Message


class Bus:
    """A peer on the stack's router that records samples on chosen keys."""

    def __init__(self, stack: LocalStack):
        self.stack = stack
        self.keys = stack_keys(stack)
        self.session = open_session(stack.peer_config().zenoh)
        self.inputs = Inputs(self.session, self.keys, name="test-bus")
        self._pubs = []
        self.heard: dict[str, list[Heard]] = {}
        self.lock = threading.Lock()
        self.wait_alive(stack.services)

    def wait_alive(self, services, timeout: float = 20.0) -> None:
        wait_alive(self.session, self.keys.alive(), services, timeout)

    def record(self, key: str, model: type[Message], name: str | None = None) -> list[Heard]:
        out: list[Heard] = self.heard.setdefault(name or key, [])

        def keep(m: Message) -> None:
            with self.lock:
                out.append(Heard(time.monotonic(), m))

        self.inputs.subscribe(key, keep, model=model, label=name or key, queue=Fifo(100_000))
        return out

    def publisher(self, key: str, **qos):
        qos = qos or dict(congestion_control=zenoh.CongestionControl.BLOCK)
        pub = self.session.declare_publisher(key, **qos)
        self._pubs.append(pub)
        return pub

    def wait_for(self, predicate, timeout: float, what: str, poll: float = 0.01):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            with self.lock:
                result = predicate()
            if result:
                return result
            time.sleep(poll)
        raise AssertionError(f"timed out after {timeout:g} s waiting for {what}\n{self.stack_log()}")

    def stack_log(self) -> str:
        f = self.stack.output
        if f is None:
            return ""
        f.flush()
        try:
            return "--- stack log (tail) ---\n" + "".join(open(f.name).readlines()[-40:])
        except OSError:
            return ""

    def close(self):
        self.inputs.close()
        for p in self._pubs:
            with contextlib.suppress(Exception):  # closing: an entity already gone is fine
                p.undeclare()
        self.session.close()


def stack_keys(stack: LocalStack):
    from wander.bus.contract import Keys

    return Keys(stack.cfg.robot_id)


@pytest.fixture
def make_stack(tmp_path):
    """make_stack(services=..., **config) -> a started LocalStack."""
    made: list[LocalStack] = []

    def make(services=("base_bridge", "admittance", "sensor_bridge"), **overrides) -> LocalStack:
        cfg = load_config(env={}, overrides=overrides)
        if cfg.realtime_priority is None:
            # A test's stack stands in for the robot, whose control loop runs
            # under SCHED_FIFO (wander up --profile robot): on a busy machine
            # a normally scheduled loop misses its 50 ms wrench deadline, and
            # the supervisor rightly stops the robot, whatever the test tries.
            cfg = cfg.model_copy(update={"realtime_priority": ROBOT_RT_PRIORITY})
        log = open(tmp_path / f"stack{len(made)}.log", "w")
        # Port 0: the router binds one the system chooses and says which (a
        # port picked "free" first can be taken before the router binds it).
        stack = LocalStack(cfg, 0, tuple(services), output=log)
        made.append(stack)
        stack.start()
        return stack

    yield make
    for stack in made:
        stack.stop()
        stack.output.close()
        for name, p in stack.procs.items():
            assert p.poll() is not None, f"{name} still running after stop"
    for stack in made:
        # No service may fail, at work or while it stops (a publish racing the shutdown was one).
        log = open(stack.output.name).read()
        assert "Traceback" not in log, f"a service raised; see {stack.output.name}:\n{log[-3000:]}"


@pytest.fixture
def make_bus():
    buses: list[Bus] = []

    def make(stack: LocalStack) -> Bus:
        bus = Bus(stack)
        buses.append(bus)
        return bus

    yield make
    for bus in buses:
        bus.close()


@pytest.fixture
def path_file(tmp_path):
    def make(segments, name="test_path", loop=False) -> str:
        f = tmp_path / f"{name}.json"
        f.write_text(json.dumps({"name": name, "loop": loop, "segments": segments}))
        return str(f)

    return make


@contextlib.contextmanager
def two_hosts(prefix: str, robot_ip: str, lab_ip: str):
    """A robot and a lab host: two Linux network namespaces joined by a veth
    pair on one /24 (root only). Yields (robot_ns, lab_ns, robot_dev); both
    are deleted afterwards, whatever happened."""
    def sh(*args: str) -> None:
        subprocess.run(args, check=True, capture_output=True)

    tag = str(os.getpid() % 100000)
    robot, lab, vr, vl = f"{prefix}r{tag}", f"{prefix}l{tag}", f"v{prefix}r{tag}", f"v{prefix}l{tag}"
    sh("ip", "netns", "add", robot)
    try:
        sh("ip", "netns", "add", lab)
        sh("ip", "link", "add", vr, "type", "veth", "peer", "name", vl)
        sh("ip", "link", "set", vr, "netns", robot)
        sh("ip", "link", "set", vl, "netns", lab)
        sh("ip", "-n", robot, "addr", "add", f"{robot_ip}/24", "dev", vr)
        sh("ip", "-n", lab, "addr", "add", f"{lab_ip}/24", "dev", vl)
        for ns, dev in ((robot, vr), (lab, vl)):
            sh("ip", "-n", ns, "link", "set", dev, "up")
            sh("ip", "-n", ns, "link", "set", "lo", "up")
        yield robot, lab, vr
    finally:
        subprocess.run(["ip", "netns", "del", robot], capture_output=True)
        subprocess.run(["ip", "netns", "del", lab], capture_output=True)
