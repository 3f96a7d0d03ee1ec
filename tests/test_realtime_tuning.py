"""The robot profile's real-time tuning: what it sets, and that the PM QoS
request really holds while a control-loop service runs and ends with it."""

from __future__ import annotations

import os
import struct

import pytest

from wander.config import WanderConfig
from wander.processes import ROBOT_RT_PRIORITY, robot_tuned
from wander.bus.runtime import Service

PM_QOS = "/dev/cpu_dma_latency"


def test_robot_tuning_fills_only_what_the_configuration_leaves_unset():
    tuned = robot_tuned(WanderConfig())
    assert tuned.realtime_priority == ROBOT_RT_PRIORITY and tuned.cpu_wakeup_latency_us == 0
    own = robot_tuned(WanderConfig(realtime_priority=30, cpu_wakeup_latency_us=40))
    assert own.realtime_priority == 30 and own.cpu_wakeup_latency_us == 40


def _system_latency_us() -> int:
    with open(PM_QOS, "rb") as fh:
        return struct.unpack("i", fh.read(4))[0]


class _Loop(Service):
    name = "loop_probe"
    control_loop = True


class _Console(Service):
    name = "console_probe"


@pytest.mark.skipif(not os.access(PM_QOS, os.R_OK | os.W_OK), reason="needs root and /dev/cpu_dma_latency")
def test_the_wakeup_latency_request_holds_while_the_service_lives():
    before = _system_latency_us()
    want = 7 if before != 7 else 8
    off_loop = _Console(WanderConfig(cpu_wakeup_latency_us=want))
    off_loop._hold_wakeup_latency()
    assert _system_latency_us() == before  # only the control loop asks
    svc = _Loop(WanderConfig(cpu_wakeup_latency_us=want))
    svc._hold_wakeup_latency()
    try:
        assert _system_latency_us() == min(want, before)
    finally:
        os.close(svc._pm_qos_fd)  # what the process's exit does
    assert _system_latency_us() == before
