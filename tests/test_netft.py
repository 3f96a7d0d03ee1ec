"""ATI Net F/T RDT: byte layouts, calibration, loss detection, and the driver against the simulated device."""

import time

import numpy as np
import pytest

from wander.sensor_bridge import netft
from wander.config.sensor_bridge import NetFTConfig
from wander.sensor_bridge.drivers.netft import NetFTDriver, load_calibration
from wander.evaluation.devices.netft_sim import FAULT_STATUS, SimulatedNetFT


def test_request_bytes_are_exact():
    assert netft.encode_request(netft.CMD_START, 0) == bytes.fromhex("1234 0002 00000000")
    assert netft.encode_request(netft.CMD_BIAS, 0) == bytes.fromhex("1234 0042 00000000")
    assert netft.encode_request(netft.CMD_STOP, 10) == bytes.fromhex("1234 0000 0000000a")
    assert netft.decode_request(bytes.fromhex("1234 0002 00000005")) == (netft.CMD_START, 5)
    with pytest.raises(ValueError):
        netft.decode_request(bytes.fromhex("4321 0002 00000000"))


def test_record_bytes_are_exact():
    r = netft.Record(7, 9, 0x80000000, (1, -1, 1000000, -2, 3, -4))
    data = netft.encode_record(r)
    assert len(data) == 36
    assert data == (bytes.fromhex("00000007 00000009 80000000 00000001 ffffffff 000f4240")
                    + bytes.fromhex("fffffffe 00000003 fffffffc"))
    assert netft.decode_records(data + data) == [r, r]
    with pytest.raises(ValueError):
        netft.decode_records(data[:35])


def test_units_are_converted_to_si():
    cal = netft.parse_config_xml(netft.config_xml(netft.Calibration(1_000_000, 1_000_000, "N", "Nmm")))
    si = cal.to_si((2_500_000, 0, -1_000_000, 3_000_000, 0, 0))
    assert np.allclose(si, [2.5, 0, -1.0, 0.003, 0, 0])  # torque counts are N mm
    lbf = netft.Calibration(100, 100, "lbf", "lbfin")
    assert np.allclose(lbf.to_si((100, 0, 0, 100, 0, 0))[[0, 3]], [4.4482216, 0.1129848])
    assert np.allclose(cal.to_si(cal.to_counts([1, 2, 3, 0.1, 0.2, 0.3])), [1, 2, 3, 0.1, 0.2, 0.3], atol=1e-6)
    with pytest.raises(ValueError, match="no <cfgcpt>"):
        netft.parse_config_xml("<netft><cfgcpf>1</cfgcpf></netft>")


def test_sequence_gaps_count_lost_packets_and_wrap():
    t = netft.SequenceTracker()
    assert [t.update(s) for s in (1, 2, 5, 6)] == [0, 0, 2, 0]
    assert t.update(6) == -1 and t.update(3) == -1  # repeated, old
    t2 = netft.SequenceTracker()
    assert [t2.update(s) for s in ((1 << 32) - 2, (1 << 32) - 1, 0, 2)] == [0, 0, 0, 1]
    assert t.lost == 2 and t2.lost == 1


@pytest.fixture
def device():
    devs = []

    def make(**kw):
        d = SimulatedNetFT(port=0, **kw)
        devs.append(d)
        return d

    yield make
    for d in devs:
        d.close()


def read_for(driver, seconds):
    out = []
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        out += driver.read()
    return out


def test_driver_streams_detects_loss_and_faults_from_the_simulated_device(device):
    dev = device(rate_hz=1000, loss=0.05)
    cfg = NetFTConfig(host="127.0.0.1", port=dev.port, config_url=f"http://127.0.0.1:{dev.http_port}/netftapi2.xml")
    drv = NetFTDriver(cfg, load_calibration(cfg))
    try:
        got = read_for(drv, 1.0)
        assert len(got) > 700
        assert np.mean([w[2] for _, w in got]) == pytest.approx(-137.0, abs=0.5)
        lost_fraction = drv.tracker.lost / (drv.tracker.lost + drv.tracker.received)
        assert 0.02 < lost_fraction < 0.09
        dev.fault = True
        assert any(r.status & netft.STATUS_ERROR_MASK for r, _ in read_for(drv, 0.2))
        assert FAULT_STATUS & netft.STATUS_ERROR_MASK
    finally:
        drv.close()


def test_a_lost_start_request_is_sent_again(device):
    dev = device(rate_hz=500)
    cfg = NetFTConfig(host="127.0.0.1", port=dev.port, counts_per_force=1e6, counts_per_torque=1e6, restart_ms=50)
    drv = NetFTDriver(cfg, load_calibration(cfg))
    try:
        assert read_for(drv, 0.3)
        dev.client = None  # as if the device rebooted and forgot us
        time.sleep(0.2)
        got = read_for(drv, 0.5)
        assert got and drv.restarts >= 1
        starts = [c for c, _ in dev.requests if c == netft.CMD_START]
        assert len(starts) >= 2
        drv.bias()
        # Records the device sent before it took the bias are still on their
        # way (in the socket or in flight): the first biased one marks the change.
        deadline = time.monotonic() + 2.0
        while time.monotonic() < deadline and not any(abs(w[2]) < 1.0 for _, w in drv.read()):
            pass
        assert time.monotonic() < deadline, "the bias never took effect"
        assert abs(np.mean([w[2] for _, w in read_for(drv, 0.3)])) < 1.0  # biased to zero by the device
    finally:
        drv.close()
