"""The recorder on the live stack over real Zenoh: queryables, and kill -9
while recording, then recovery up to the last flush."""

from __future__ import annotations

import json
import signal
import time

import pytest
from mcap.reader import make_reader

from wander.bus.messages import Mark, RecordStart, RecordStatus
from wander.bus.session import request

pytestmark = pytest.mark.integration

SERVICES = ("base_bridge", "admittance", "sensor_bridge", "recorder")


def read_all(path):
    with open(path, "rb") as fh:
        return [(ch.topic, msg) for _, ch, msg in make_reader(fh).iter_messages()]


def test_start_mark_stop_records_the_live_stack(make_stack, make_bus, tmp_path):
    folder = tmp_path / "rec"
    stack = make_stack(SERVICES, recorder={"folder": str(folder), "autostart": False})
    bus = make_bus(stack)
    st = request(bus.session, bus.keys.record_start, RecordStart(name="trial1", subject="s01", condition="LT1"),
                 RecordStatus)
    assert st.recording and st.name == "trial1"
    time.sleep(1.0)
    request(bus.session, bus.keys.record_mark, Mark(kind="condition_start", detail={"condition": "LT1"}), RecordStatus)
    time.sleep(1.0)
    st = request(bus.session, bus.keys.record_stop, None, RecordStatus)
    assert not st.recording and st.messages > 1000 and st.dropped == 0
    records = read_all(st.files[0])
    topics = {t for t, _ in records}
    assert {bus.keys.wrench, bus.keys.cmd_vel, bus.keys.odom, "/events"} <= topics
    events = [json.loads(msg.data) for t, msg in records if t == "/events"]
    assert events[0]["kind"] == "condition_start"
    wrench_seq = [json.loads(msg.data)["seq"] for t, msg in records if t == bus.keys.wrench]
    assert wrench_seq == list(range(wrench_seq[0], wrench_seq[0] + len(wrench_seq)))  # none dropped
    # The recorder runs Zenoh with one receive thread: its subscriptions never block.
    assert _zenoh_rx_threads(stack.procs["recorder"].pid) == 1


def _zenoh_rx_threads(pid: int) -> int:
    from pathlib import Path

    names = [(t / "comm").read_text().strip() for t in Path(f"/proc/{pid}/task").iterdir()]
    return sum(1 for n in names if n.startswith("rx-"))


def test_recorder_killed_while_recording_is_recovered_up_to_its_last_flush(make_stack, make_bus, tmp_path):
    folder = tmp_path / "rec"
    stack = make_stack(SERVICES, recorder={"folder": str(folder), "flush_s": 0.5})
    bus = make_bus(stack)
    time.sleep(3.0)
    stack.procs["recorder"].send_signal(signal.SIGKILL)
    t_kill = time.time()
    stack.procs["recorder"].wait()
    (broken,) = folder.glob("*.mcap")
    size = broken.stat().st_size
    stack.restart("recorder")
    bus.wait_alive(["recorder"])
    recovered = list(folder.glob("*.recovered.mcap"))
    assert len(recovered) == 1 and list(folder.glob("*.mcap.damaged"))
    records = read_all(recovered[0])
    last = max(msg.log_time for _, msg in records) / 1e9
    print(f"\nrecorder killed after 3 s: {size} bytes on disk, {len(records)} messages recovered, "
          f"the last {t_kill - last:.2f} s before the kill lost")
    assert t_kill - last <= 0.5 + 0.5  # the flush period, plus delivery and scheduling slack
    assert len(records) > 1500


def test_dropped_counts_the_gaps_of_the_recording_not_of_the_streams_before_it(make_stack, make_bus, tmp_path):
    stack = make_stack(("recorder",), recorder={"folder": str(tmp_path / "rec"), "autostart": False})
    bus = make_bus(stack)
    pub = bus.publisher(bus.keys.odom)

    def odom(seq):
        return json.dumps({"stamp": time.time(), "seq": seq, "x": 0.0, "y": 0.0, "yaw": 0.0,
                           "vx": 0.0, "vy": 0.0, "wz": 0.0}, separators=(",", ":")).encode()  # as the services write

    for seq in (1, 2, 50, 51):  # a gap of 47 while nothing records
        pub.put(odom(seq))
        time.sleep(0.01)
    time.sleep(0.5)
    st = request(bus.session, bus.keys.record_start, RecordStart(name="gaps"), RecordStatus)
    assert st.recording
    time.sleep(0.3)
    for seq in (100, 101, 102, 105, 106):  # 2 lost in the recording
        pub.put(odom(seq))
        time.sleep(0.01)
    time.sleep(0.5)
    st = request(bus.session, bus.keys.record_stop, None, RecordStatus)
    assert st.dropped == 2, st
    seqs = [json.loads(msg.data)["seq"] for t, msg in read_all(st.files[0]) if t == bus.keys.odom]
    assert seqs == [100, 101, 102, 105, 106]
    # A second recording says its own gaps (none), not the 2 of the first;
    # the service's statistics keep the total.
    st = request(bus.session, bus.keys.record_start, RecordStart(name="after"), RecordStatus)
    assert st.recording and st.dropped == 0, st
    time.sleep(0.3)
    for seq in (107, 108, 109):
        pub.put(odom(seq))
        time.sleep(0.01)
    time.sleep(0.5)
    st = request(bus.session, bus.keys.record_stop, None, RecordStatus)
    assert st.dropped == 0 and st.messages >= 3, st
