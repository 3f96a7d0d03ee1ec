"""Each driver keeps its Protocol (BaseDriver, WrenchSource), tested without
Zenoh: what the node calls is all there is."""

import time

import numpy as np
import pytest

from wander.base_bridge.drivers import BaseDriver, WireSample
from wander.base_bridge.drivers import ros2_wire
from wander.base_bridge.drivers.ros2 import Ros2Base
from wander.base_bridge.drivers.simulated import SimulatedBase
from wander.bus.errors import InputRejected
from wander.bus.messages import Odometry
from wander.config.base_bridge import BaseBridgeConfig, Ros2Config
from wander.config.sensor_bridge import NetFTConfig, SensorBridgeConfig
from wander.evaluation.devices.netft_sim import SimulatedNetFT
from wander.sensor_bridge.drivers import Reading, WrenchSource
from wander.sensor_bridge.drivers.netft import NetFTSource
from wander.sensor_bridge.drivers.simulated import SimulatedPersonSource


# ----- bases -----------------------------------------------------------------------------------
def test_the_simulated_base_moves_toward_the_target_and_reports_odometry():
    drv = SimulatedBase(BaseBridgeConfig())
    assert isinstance(drv, BaseDriver) and drv.command_key is None and drv.feedback_key is None
    odoms = [drv.drive((0.5, 0.0, 0.2), 0.005, 100.0 + 0.005 * i) for i in range(400)]
    assert all(isinstance(o, Odometry) for o in odoms)
    assert [o.seq for o in odoms] == list(range(1, 401))
    last = odoms[-1]
    assert last.vx == pytest.approx(0.5, abs=1e-3) and last.wz == pytest.approx(0.2, abs=1e-3)
    assert last.x > 0.5 and last.yaw > 0.2
    assert drv.pose() == last


@pytest.mark.parametrize("mapping", ["bridge", "rmw_zenoh"])
def test_the_ros2_base_sends_twists_and_turns_ros_odometry_into_ours(mapping):
    drv = Ros2Base(BaseBridgeConfig(driver="ros2", ros2=Ros2Config(mapping=mapping)))
    assert isinstance(drv, BaseDriver)
    assert drv.command_key and drv.feedback_key and drv.pose() is None
    sent = drv.drive((0.3, -0.1, 0.4), 0.01, 100.0)
    assert isinstance(sent, WireSample)
    assert ros2_wire.decode_twist(sent.payload) == pytest.approx((0.3, -0.1, 0.4))
    assert (sent.attachment is not None) == (mapping == "rmw_zenoh")
    o1 = ros2_wire.encode_odometry(ros2_wire.OdomSample(100.0, 1.0, 2.0, 0.5, 0.2, 0.0, 0.1))
    o2 = ros2_wire.encode_odometry(ros2_wire.OdomSample(100.1, 1.02, 2.0, 0.5, 0.3, 0.0, 0.1))
    first, second = drv.feedback(o1, None), drv.feedback(o2, None)
    assert (first.x, first.y, first.yaw) == pytest.approx((1.0, 2.0, 0.5))
    assert second.ax == pytest.approx(1.0) and second.seq == first.seq + 1
    # A stamp that goes back is passed on, with no acceleration made up from
    # it: the base bridge's standstill monitor judges it (odometry_implausible).
    back = drv.feedback(o1, None)
    assert back.stamp == pytest.approx(100.0) and (back.ax, back.ay, back.alpha) == (0.0, 0.0, 0.0)
    assert drv.pose() == back


# ----- wrench sources ---------------------------------------------------------------------------
def test_the_simulated_person_streams_at_its_rate_and_follows_the_robot():
    cfg = SensorBridgeConfig(rate_hz=500.0)
    src = SimulatedPersonSource(cfg)
    assert isinstance(src, WrenchSource) and src.follows_robot
    src.start()
    t0 = time.monotonic()
    readings = [r for _ in range(100) for r in src.read()]
    elapsed = time.monotonic() - t0
    assert len(readings) == 100 and all(isinstance(r, Reading) and len(r.values) == 6 for r in readings)
    assert elapsed >= 99 / cfg.rate_hz * 0.95  # paced, not as fast as it can
    # the sensor hangs under the person: Fz is the supported share of their weight plus the bias
    fz = np.mean([r.values[2] for r in readings])
    p = cfg.person
    assert fz == pytest.approx(-p.body_weight_support * p.mass_kg * 9.81 + cfg.sensor.bias_n[2], abs=1.0)
    now = time.time()
    src.observe_robot(Odometry(stamp=now, seq=1, x=0.0, y=0.0, yaw=0.0, vx=0.0, vy=0.0, wz=0.0))
    with pytest.raises(InputRejected):
        src.observe_robot(Odometry(stamp=now - 1.0, seq=2, x=0.0, y=0.0, yaw=0.0, vx=0.0, vy=0.0, wz=0.0))


def test_the_netft_source_averages_decimated_records_and_keeps_a_status_bit():
    dev = SimulatedNetFT(port=0, rate_hz=1000)
    src = None
    try:
        cfg = SensorBridgeConfig(driver="netft", netft=NetFTConfig(
            host="127.0.0.1", port=dev.port, counts_per_force=1e6, counts_per_torque=1e6, decimation=4))
        src = NetFTSource(cfg)
        assert isinstance(src, WrenchSource) and not src.follows_robot
        src.start()
        got: list[Reading] = []
        deadline = time.monotonic() + 2.0
        while len(got) < 50 and time.monotonic() < deadline:
            got += src.read()
        assert len(got) >= 50
        records = src.values()["records"]
        assert records >= 4 * len(got)  # four records each
        assert np.mean([r.values[2] for r in got]) == pytest.approx(-137.0, abs=0.5)
        dev.fault = True
        deadline = time.monotonic() + 2.0
        while time.monotonic() < deadline and not any(r.status for r in src.read()):
            pass
        assert time.monotonic() < deadline, "a device fault never reached a reading's status"
    finally:
        if src is not None:
            src.close()
        dev.close()
