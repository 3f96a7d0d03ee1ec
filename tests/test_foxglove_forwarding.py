"""The Foxglove bridge's forwarding rules without Zenoh or a server
(wander.foxglove.forwarding): which samples become channels, at what time
they are logged, which are decimated, and which feed the parameters and the
odometry's standard messages."""

from wander.bus import messages as m
from wander.bus.contract import Keys
from wander.bus.schemas import EVENTS_TOPIC
from wander.foxglove.forwarding import Forwarding, PathThrottle

K = Keys("r1")
T = 1.7e9


def rules(max_hz=None, default_hz=None) -> Forwarding:
    return Forwarding(K.prefix, K.params, K.odom, max_hz or {}, default_hz)


def wrench(t: float, seq: int = 0) -> bytes:
    return m.Wrench(stamp=t, seq=seq, force=m.Vector3(), torque=m.Vector3()).to_bytes()


def odom(t: float) -> bytes:
    return m.Odometry(stamp=t, seq=0, x=0, y=0, yaw=0, vx=0, vy=0, wz=0).to_bytes()


def test_a_key_of_ours_gets_its_model_schema_and_a_foreign_one_is_refused():
    r = rules()
    assert r.schema(K.wrench)[0] == "Wrench"
    assert r.schema(K.diagnostics("admittance"))[0] == "Diagnostics"  # a family's member
    assert r.schema(EVENTS_TOPIC)[0] == "SessionEvent"
    assert r.route("wander/r2/sensor/wrench", wrench(T), T) is None  # another robot's
    assert r.route(f"{K.prefix}/no/such/key", b"{}", T) is None


def test_the_log_time_is_the_stamp_where_plausible_else_the_arrival():
    r = rules()
    assert r.route(K.wrench, wrench(T + 0.25), T + 9).log_ns == int((T + 0.25) * 1e9)
    for bad in (b"0.0", b"-3", b"5e9"):  # zero, negative, after 2099: raw bytes off the bus, not our model's
        assert r.route(K.odom, b'{"stamp":' + bad + b',"seq":1}', T + 9).log_ns == int((T + 9) * 1e9)
    assert r.route(K.estop, b'{"source":"console"}', T + 3).log_ns == int((T + 3) * 1e9)  # no stamp


def test_each_channel_is_decimated_to_its_rate_by_the_stamps():
    r = rules({"sensor/wrench": 50.0}, default_hz=None)
    kept = sum(r.route(K.wrench, wrench(T + i / 1000, i), T).send for i in range(1000))  # 1 s at 1 kHz
    assert 48 <= kept <= 51
    assert all(r.route(K.odom, odom(T + i / 1000), T).send for i in range(200))  # no rate: every one
    assert r.forwarded == kept + 200


def test_params_feed_the_panel_even_when_decimated_and_only_sent_odom_makes_standard_messages():
    r = rules({"admittance/params": 1.0, "base/odom": 1.0})
    p = m.AdmittanceParams(M=10, D=30, Jz=1, Dz=3, eta=0.5).to_bytes()  # no stamp: by arrival
    first, second = r.route(K.params, p, T), r.route(K.params, p, T)
    assert first.params and second.params and first.send and not second.send
    a, b = r.route(K.odom, odom(T), T), r.route(K.odom, odom(T + 0.01), T)
    assert (a.odom, b.odom) == (True, False)
    assert not r.route(K.wrench, wrench(T), T).odom


def test_the_path_is_resent_at_most_every_period_and_at_once_after_a_jump_back():
    due = PathThrottle(0.5)
    assert due.due(T, changed=True)
    assert not due.due(T + 0.2, changed=True)
    assert not due.due(T + 0.6, changed=False)  # the trail did not change: nothing to send
    assert due.due(T + 0.6, changed=True)
    assert due.due(T - 10, changed=True)  # a replay looped
