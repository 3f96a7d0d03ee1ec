"""The recorder's rules without Zenoh or files (wander.recorder.rules): lost
samples from gaps in seq, per recording and since the start, and the
messages that also become events."""

import json

import pytest

from wander.bus import messages as m
from wander.bus.contract import Keys
from wander.recorder.rules import AutoEvents, GapCount

K = Keys("r1")
T = 1.7e9


def odom(seq: int) -> bytes:
    return m.Odometry(stamp=T + seq, seq=seq, x=0, y=0, yaw=0, vx=0, vy=0, wz=0).to_bytes()


def test_a_gap_in_seq_is_the_samples_lost_and_each_key_counts_alone():
    gaps = GapCount()
    assert [gaps.see(K.odom, odom(s)) for s in (1, 2, 5, 6)] == [0, 0, 2, 0]
    assert gaps.see(K.wrench, m.Wrench(stamp=T, seq=100, force=m.Vector3(), torque=m.Vector3()).to_bytes()) == 0
    assert gaps.see(K.odom, odom(4)) == 0  # late (older than the newest): no gap, and no step back
    assert gaps.see(K.odom, odom(8)) == 1
    assert (gaps.recording, gaps.total) == (3, 3)


def test_a_message_without_a_seq_is_no_gap():
    gaps = GapCount()
    est = m.EStop(stamp=T, source="console").to_bytes()
    assert gaps.see(K.estop, est) == 0 and gaps.see(K.estop, est) == 0 and gaps.total == 0


def test_record_stop_reports_its_recording_and_the_service_keeps_the_total():
    gaps = GapCount()
    for s in (1, 4):  # 2 lost in the first recording
        gaps.see(K.odom, odom(s))
    gaps.start_recording()
    assert gaps.recording == 0 and gaps.total == 2
    # the samples between the recordings are no gap in the second
    assert gaps.see(K.odom, odom(50)) == 0
    gaps.see(K.odom, odom(52))
    assert (gaps.recording, gaps.total) == (1, 3)


def test_estops_and_releases_are_events_with_their_stamp():
    ev = AutoEvents(K.estop, K.estop_released, K.session_state)
    engaged = m.EStop(stamp=T, source="console", reason="test").to_bytes()
    released = m.EStop(stamp=T + 1, engaged=False, source="console").to_bytes()
    [(kind, detail, stamp)] = ev.events(K.estop, engaged)
    assert kind == "estop" and detail["reason"] == "test" and stamp == T
    [(kind, _, stamp)] = ev.events(K.estop_released, released)
    assert kind == "estop_release" and stamp == T + 1
    assert ev.events(K.odom, odom(1)) == []


def session(answers: int, sid: str = "s1") -> bytes:
    return json.dumps({"stamp": T + answers, "session_id": sid,
                       "answers": [{"answer": -1, "n": k} for k in range(answers)]}).encode()


def test_each_new_answer_is_one_event_per_session():
    ev = AutoEvents(K.estop, K.estop_released, K.session_state)
    assert ev.events(K.session_state, session(0)) == []
    [(kind, detail, stamp)] = ev.events(K.session_state, session(1))
    assert kind == "answer" and detail == {"session_id": "s1", "answer": -1, "n": 0} and stamp == T + 1
    assert ev.events(K.session_state, session(1)) == []  # the same state again (at 1 Hz): no new event
    assert [d["n"] for _, d, _ in ev.events(K.session_state, session(2))] == [1]
    assert len(ev.events(K.session_state, session(1, "s2"))) == 1  # another session counts its own


def test_a_payload_that_is_not_json_raises_for_the_node_to_count():
    ev = AutoEvents(K.estop, K.estop_released, K.session_state)
    with pytest.raises(ValueError):
        ev.events(K.estop, b"\xff not json")
