"""The sensor bridge on a (simulated) ATI Net F/T over UDP, with the
controller and base over Zenoh: a status fault stops the robot; an unplugged
device (no packets) stops it through the watchdog."""

from __future__ import annotations

import math
import os
import subprocess
import sys

import pytest

from wander.bus.messages import Odometry, SafetyState, VelocityCommand
from wander.bus.session import request
from wander.processes import ROBOT_RT_PRIORITY, ready_file_env, wait_ready

pytestmark = pytest.mark.integration


def as_hardware() -> None:
    """The simulated device stands in for a sensor's own electronics, which
    stream at 1 kHz whatever the computer does: on a busy machine a normally
    scheduled simulator falls silent for tens of milliseconds, a fault a real
    sensor does not have. (In the child, before exec; root runs the suite.)"""
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(ROBOT_RT_PRIORITY))
    except OSError:
        pass


@pytest.fixture
def netft_device(tmp_path):
    procs = []

    def start(*args):
        # Port 0 for both: the device binds what the system gives it and says
        # which (ports picked "free" first raced other processes: a UDP port
        # free is no sign its TCP twin is, and either can be taken before the bind).
        log_path, ready = tmp_path / "netft.log", tmp_path / "netft.ready.json"
        log = open(log_path, "w")
        p = subprocess.Popen([sys.executable, "-m", "wander.consoles.cli", "netft-sim", "--port", "0", "--http-port",
                              "0", *args], stdout=log, stderr=subprocess.STDOUT, preexec_fn=as_hardware,
                             env=dict(os.environ, **ready_file_env(ready)))
        procs.append((p, log))
        bound = wait_ready(p, ready, 20.0, "the simulated Net F/T", log_path)
        return bound["port"], bound["http_port"]

    yield start
    for p, log in procs:
        p.terminate()
        try:
            p.wait(3)
        except subprocess.TimeoutExpired:
            p.kill()
        log.close()


def netft_stack(make_stack, udp, http):
    return make_stack(sensor_bridge={"driver": "netft", "netft": {
        "host": "127.0.0.1", "port": udp, "config_url": f"http://127.0.0.1:{http}/netftapi2.xml"}})


@pytest.mark.parametrize("fault", ["--fault-after", "--unplug-after"])
def test_a_status_fault_or_an_unplugged_sensor_stops_the_robot(fault, netft_device, make_stack, make_bus):
    udp, http = netft_device("--push", "40", "--push-after", "4", fault, "9")
    stack = netft_stack(make_stack, udp, http)
    bus = make_bus(stack)
    cmds = bus.record(bus.keys.cmd_vel, VelocityCommand)
    odom = bus.record(bus.keys.odom, Odometry)
    bus.wait_for(lambda: odom and odom[-1].msg.vx > 0.2, 20.0, "the push to move the robot")
    # On a busy machine the robot may already stand, waiting for the push to
    # end after a transient silence (a timeout, then "back at rest" first): so
    # wait for the fault itself, then for the robot to stand.
    expected = "sensor_status" if fault == "--fault-after" else "wrench_timeout"
    st = bus.wait_for(lambda: (s := request(bus.session, bus.keys.safety_get, None, SafetyState)).state == "fault"
                      and expected in s.faults and s, 20.0, f"the {expected} fault")
    bus.wait_for(lambda: odom[-1].msg.x > 0.5 and abs(odom[-1].msg.vx) < 1e-3, 20.0, "the robot to stop")
    st = request(bus.session, bus.keys.safety_get, None, SafetyState)
    assert st.state == "fault" and expected in st.faults
    last = cmds[-1].msg
    assert math.hypot(last.vx, last.vy) == 0.0
