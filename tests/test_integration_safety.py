"""The safety path as users and attackers meet it, each test written from a
reproduction on the stack before it was fixed (real processes over Zenoh):
a confirmed e-stop, one latch, consoles that answer, inputs bounded in age
and effect, no message that disables a service, bounded memory, a tare that
refuses a push, and a safety state that says what it waits for."""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import threading
import time

import pytest

from wander.bus.errors import RequestRejected
from wander.bus.messages import (
    AdmittanceParams,
    BaseState,
    Diagnostics,
    EStop,
    EStopRelease,
    Odometry,
    ParamsRequest,
    Rejection,
    RecordStatus,
    SafetyState,
    TareReply,
    TareRequest,
    VelocityCommand,
    Wrench,
)
from wander.bus.session import request
from wander.processes import refused_port

pytestmark = pytest.mark.integration

CLI = [sys.executable, "-m", "wander.consoles.cli"]


def wander(stack, *args, timeout=30.0) -> subprocess.CompletedProcess:
    """A console command against the stack, as an operator types it."""
    return subprocess.run([*CLI, *args, "--connect", stack.endpoint, "--robot-id", stack.cfg.robot_id],
                          capture_output=True, text=True, timeout=timeout, env=dict(os.environ, PYTHONUNBUFFERED="1"))


def latches(bus) -> tuple[bool, bool]:
    c = request(bus.session, bus.keys.safety_get, None, SafetyState)
    b = request(bus.session, bus.keys.base_state_get, None, BaseState)
    return c.estop_latched, b.estop_latched


def diagnostics(bus, service: str, until=lambda d: True, timeout: float = 5.0) -> Diagnostics:
    """The service's latest Diagnostics once ``until`` holds for it."""
    name = f"diag-{service}"
    heard = bus.heard.get(name) or bus.record(bus.keys.diagnostics(service), Diagnostics, name=name)
    start = time.time()
    return bus.wait_for(lambda: heard and heard[-1].msg.stamp > start and until(heard[-1].msg) and heard[-1].msg,
                        timeout, f"{service} diagnostics")


def walking(make_stack, path_file, **extra):
    path = path_file([{"pause": 2.0}, {"move": [30.0, 0, 0], "duration": 40.0}])
    return make_stack(sensor_bridge={"person": {"path": path}}, **extra)


class WrenchStream:
    """A stand-in FT sensor on the bus: fresh stamps at 500 Hz, a settable force."""

    def __init__(self, bus, fx: float = 0.0, period: float = 0.002):
        self.pub = bus.publisher(bus.keys.wrench)
        self.fx, self.period, self.offset_s = fx, period, 0.0
        self.paused = threading.Event()
        self.stop = threading.Event()
        self.seq = 0
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self):
        from wander.bus.messages import Vector3

        while not self.stop.is_set():
            if not self.paused.is_set():
                self.seq += 1
                w = Wrench(stamp=time.time() + self.offset_s, seq=self.seq, force=Vector3(x=self.fx), torque=Vector3())
                self.pub.put(w.to_bytes())
            time.sleep(self.period)

    def close(self):
        self.stop.set()
        self.thread.join(1.0)


# ----- 1. a confirmed e-stop --------------------------------------------------------------------
def test_estop_with_nothing_running_exits_non_zero_within_its_deadline():
    with refused_port() as port:
        t0 = time.monotonic()
        out = subprocess.run([*CLI, "estop", "--connect", f"tcp/127.0.0.1:{port}"], capture_output=True,
                             text=True, timeout=30)
    elapsed = time.monotonic() - t0
    assert out.returncode != 0, out.stdout
    assert "engaged" not in out.stdout
    assert elapsed < 5.0  # the interpreter's start-up included


def test_twenty_estops_each_leave_both_latches_engaged_and_twenty_releases_free_both(make_stack, make_bus):
    stack = make_stack(services=("base_bridge", "admittance"), admittance={"tare_on_start": False})
    bus = make_bus(stack)
    for i in range(20):
        out = wander(stack, "estop", "--reason", f"round {i}")
        assert out.returncode == 0, out.stderr
        assert "confirmed by admittance and base_bridge" in out.stdout
        assert latches(bus) == (True, True), f"round {i}: {out.stdout}"
        out = wander(stack, "estop", "--release")
        assert out.returncode == 0, out.stderr
        assert latches(bus) == (False, False), f"round {i}: {out.stdout}"


def test_estop_without_the_base_bridge_says_who_did_not_confirm_and_fails(make_stack, make_bus):
    stack = make_stack(services=("admittance",), admittance={"tare_on_start": False})
    make_bus(stack)
    out = wander(stack, "estop")
    assert out.returncode != 0
    assert "NOT CONFIRMED by base_bridge" in out.stderr and "confirmed by admittance only" in out.stderr


# ----- 2. one latch -------------------------------------------------------------------------------
def test_a_release_on_the_engage_key_does_not_release_the_base(make_stack, make_bus):
    stack = make_stack(services=("base_bridge", "admittance"), admittance={"tare_on_start": False})
    bus = make_bus(stack)
    assert wander(stack, "estop").returncode == 0
    pub = bus.publisher(bus.keys.estop)
    for _ in range(5):
        pub.put(EStop(stamp=time.time(), engaged=False, source="anyone").to_bytes())
        time.sleep(0.02)
    time.sleep(0.3)
    assert latches(bus) == (True, True)
    diag = diagnostics(bus, "base_bridge", until=lambda d: d.dropped_invalid.get("estop", 0) >= 5)
    assert "ignored" in diag.last_rejection


def test_a_split_latch_shows_in_status_and_release_resolves_it(make_stack, make_bus):
    # The base bridge latched alone (the controller was not there to hear the e-stop).
    stack = make_stack(services=("base_bridge",))
    bus = make_bus(stack)
    pub = bus.publisher(bus.keys.estop)
    bus.wait_for(lambda: (pub.put(EStop(stamp=time.time(), source="test").to_bytes()) or
                          request(bus.session, bus.keys.base_state_get, None, BaseState).estop_latched), 5.0,
                 "the base bridge to latch")
    stack.cfg.admittance.tare_on_start = False
    stack.restart("admittance")
    bus.wait_alive(["admittance"])
    status = wander(stack, "status")
    assert status.returncode == 0, status.stderr
    assert "controller released, base bridge ENGAGED" in status.stdout
    assert "disagree" in status.stderr
    out = wander(stack, "estop", "--release")
    assert out.returncode == 0, out.stderr
    assert latches(bus) == (False, False)


# ----- 3. consoles that always answer --------------------------------------------------------------
def test_twenty_status_calls_all_answer(make_stack, make_bus):
    stack = make_stack(services=("base_bridge", "admittance"), admittance={"tare_on_start": False})
    make_bus(stack)
    for i in range(20):
        out = wander(stack, "status")
        assert out.returncode == 0, f"call {i}: {out.stderr}"
        assert '"state"' in out.stdout and "e-stop latches" in out.stdout


# ----- 4. inputs bounded in age and effect ----------------------------------------------------------
def test_a_frozen_controller_resumes_without_acting_on_old_data_or_stepping_the_base(make_stack, make_bus,
                                                                                     path_file):
    stack = walking(make_stack, path_file)
    bus = make_bus(stack)
    cmds = bus.record(bus.keys.cmd_vel, VelocityCommand)
    odom = bus.record(bus.keys.odom, Odometry)
    bus.wait_for(lambda: odom and odom[-1].msg.vx > 0.4, 30.0, "the base to walk at > 0.4 m/s")
    ctl = stack.procs["admittance"]
    ctl.send_signal(signal.SIGSTOP)
    t_freeze = time.monotonic()
    time.sleep(2.0)
    ctl.send_signal(signal.SIGCONT)
    time.sleep(3.0)
    with bus.lock:
        after = [h.msg for h in cmds if h.rx > t_freeze and h.msg.wrench_stamp is not None]
        samples = [(h.msg.stamp, h.msg.vx, h.msg.vy) for h in odom if h.rx > t_freeze - 0.5]
    assert after, "no command from a wrench after the freeze"
    oldest = max(c.stamp - c.wrench_stamp for c in after)
    assert oldest < 0.100, f"a command computed from a wrench {1e3 * oldest:.0f} ms old"
    worst = 0.0
    for i, (t, vx, vy) in enumerate(samples):
        j = next((j for j in range(i, len(samples)) if samples[j][0] - t >= 0.05), None)
        if j is None:
            break
        t2, vx2, vy2 = samples[j]
        worst = max(worst, math.hypot(vx2 - vx, vy2 - vy) / (t2 - t))
    print(f"\nfrozen 2 s at walking speed: oldest input acted on {1e3 * oldest:.1f} ms, "
          f"largest base acceleration over 50 ms {worst:.2f} m/s^2")
    assert worst <= 1.1


def test_old_wrenches_are_dropped_not_acted_on(make_stack, make_bus):
    stack = make_stack(services=("base_bridge", "admittance"), admittance={"tare_on_start": False})
    bus = make_bus(stack)
    cmds = bus.record(bus.keys.cmd_vel, VelocityCommand)
    stream = WrenchStream(bus, fx=0.0)
    try:
        time.sleep(0.5)  # at rest: motion allowed
        stream.offset_s, stream.fx = -1.0, 60.0  # a firm push, but stamped a second ago
        time.sleep(1.0)
    finally:
        stream.close()
    with bus.lock:
        fastest = max((math.hypot(h.msg.vx, h.msg.vy) for h in cmds), default=0.0)
    assert fastest == 0.0, f"the robot moved at {fastest:.2f} m/s on 1 s-old data"
    diag = diagnostics(bus, "admittance")
    assert diag.dropped_stale.get("wrench", 0) > 100 and "old" in diag.last_rejection


def test_a_second_stream_stamped_ahead_cannot_starve_the_real_sensor_silently(make_stack, make_bus, path_file):
    stand = path_file([{"pause": 600.0}])
    stack = make_stack(sensor_bridge={"person": {"path": stand}})
    bus = make_bus(stack)
    safety = bus.record(bus.keys.safety, SafetyState)
    bus.wait_for(lambda: safety and safety[-1].msg.state == "ok", 20.0, "the stack to be ok")
    before = diagnostics(bus, "admittance")
    # 0.4 s ahead (the reproduction): refused outright, the real sensor goes on.
    fake = WrenchStream(bus, fx=0.0)
    fake.offset_s = 0.4
    try:
        time.sleep(1.5)
    finally:
        fake.close()
    after = diagnostics(bus, "admittance")
    invalid = after.dropped_invalid.get("wrench", 0) - before.dropped_invalid.get("wrench", 0)
    stale = after.dropped_stale.get("wrench", 0) - before.dropped_stale.get("wrench", 0)
    with bus.lock:
        states = [h.msg for h in safety if h.msg.stamp > time.time() - 2.0]
    assert invalid > 100 and stale < 10, (invalid, stale)
    assert all(s.state == "ok" for s in states), "the real sensor was starved"
    # A few ms ahead, inside every window: the two streams interleave, and the
    # controller stops with a fault that says so instead of starving silently.
    fake = WrenchStream(bus, fx=0.0)
    fake.offset_s = 0.03
    try:
        st = bus.wait_for(lambda: next((h.msg for h in safety if "second_wrench_stream" in h.msg.faults), None),
                          3.0, "the second-stream fault")
    finally:
        fake.close()
    assert st.state == "fault" and "two streams" in st.reason
    bus.wait_for(lambda: safety[-1].msg.state == "ok", 10.0, "the stack to recover once the second stream stops")


# ----- 5. no single message disables anything --------------------------------------------------------
def test_a_command_stamped_1e308_does_not_stop_the_base_for_good(make_stack, make_bus):
    stack = make_stack(services=("base_bridge",))
    bus = make_bus(stack)
    odom = bus.record(bus.keys.odom, Odometry)
    pub = bus.publisher(bus.keys.cmd_vel)
    pub.put(b'{"stamp": 1e308, "seq": 1, "vx": 0.0, "vy": 0.0, "wz": 0.0}')
    pub.put(b'{"stamp": 1e11, "seq": 2, "vx": 0.0, "vy": 0.0, "wz": 0.0}')
    time.sleep(0.2)
    for i in range(300):  # 1.5 s of honest commands
        pub.put(VelocityCommand(stamp=time.time(), seq=10 + i, vx=0.3, vy=0.0, wz=0.0).to_bytes())
        time.sleep(0.005)
    assert bus.wait_for(lambda: odom and odom[-1].msg.vx > 0.2, 2.0, "the base to follow honest commands")


def test_absurd_odometry_does_not_stop_the_simulated_person(make_stack, make_bus, path_file):
    stand = path_file([{"pause": 600.0}])
    stack = make_stack(services=("sensor_bridge", "admittance"), sensor_bridge={"person": {"path": stand}})
    bus = make_bus(stack)
    wrenches = bus.record(bus.keys.wrench, Wrench)
    pub = bus.publisher(bus.keys.odom)
    pub.put(b'{"stamp": 1e308, "seq": 1, "x": 1e308, "y": 0, "yaw": 0, "vx": 0, "vy": 0, "wz": 0}')
    time.sleep(0.5)
    n0 = len(wrenches)
    time.sleep(1.0)
    assert len(wrenches) - n0 > 500, "the sensor bridge stopped streaming"


def test_an_absurd_stamp_does_not_kill_the_recorder(make_stack, make_bus, tmp_path):
    stack = make_stack(services=("recorder",), recorder={"folder": str(tmp_path / "rec")})
    bus = make_bus(stack)
    pub = bus.publisher(bus.keys.wrench)
    for payload in (b'{"stamp": 1e400}', b'{"stamp": 1e11}', b'{"stamp": -5}', b'{"stamp": "soon"}'):
        pub.put(payload)
    time.sleep(0.5)
    first = request(bus.session, bus.keys.record_status, None, RecordStatus)
    fault = bus.publisher(bus.keys.fault)
    for i in range(50):
        fault.put(json.dumps({"stamp": time.time(), "source": "test", "code": f"c{i}"}).encode())
    bus.wait_for(lambda: request(bus.session, bus.keys.record_status, None, RecordStatus).messages
                 >= first.messages + 50, 5.0, "the recorder to go on writing")
    assert stack.procs["recorder"].poll() is None


# ----- 6. bounded memory ---------------------------------------------------------------------------
def rss_mb(pid: int) -> float:
    for line in open(f"/proc/{pid}/status"):
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    raise AssertionError("no VmRSS")


def test_ten_megabyte_payloads_leave_memory_bounded(make_stack, make_bus, tmp_path):
    stack = make_stack(services=("base_bridge", "admittance", "recorder"),
                       admittance={"tare_on_start": False}, recorder={"folder": str(tmp_path / "rec")})
    bus = make_bus(stack)
    time.sleep(2.0)
    names = ("admittance", "base_bridge", "recorder")
    rss = [{n: rss_mb(stack.procs[n].pid) for n in names}]
    big = b"{" + b" " * (10 << 20) + b"}"
    keys = (bus.keys.wrench, bus.keys.cmd_vel, bus.keys.estop, bus.keys.odom)
    pubs = [bus.publisher(k) for k in keys]
    for _ in range(3):
        for pub in pubs:
            for _ in range(5):
                pub.put(big)
        for r in bus.session.get(bus.keys.params_set, payload=big, timeout=5.0):
            assert r.err is not None
        time.sleep(2.0)
        rss.append({n: rss_mb(stack.procs[n].pid) for n in names})
    print("\nRSS MB at start and after each round of 10 MB payloads:",
          "; ".join(f"{n} " + " -> ".join(f"{r[n]:.0f}" for r in rss) for n in names))
    for n in names:
        # Dropped unread and freed: what stays is Zenoh's reassembly buffers,
        # allocated once (on a busy machine in the second round as often as
        # in the first), the same after two rounds as after three (before:
        # +375 MB and rising).
        assert rss[3][n] - rss[2][n] < 5.0, f"{n} grows with every round"
        assert rss[3][n] < rss[0][n] + 40.0, f"{n}: {rss[0][n]:.0f} -> {rss[3][n]:.0f} MB"
    assert latches(bus) == (False, False)  # and none of it was taken for an e-stop


# ----- 7. tare refuses a push ------------------------------------------------------------------------
def test_a_retare_under_a_steady_push_is_refused_with_the_reason(make_stack, make_bus):
    stack = make_stack(services=("base_bridge", "admittance"), admittance={"tare_on_start": False})
    bus = make_bus(stack)
    stream = WrenchStream(bus, fx=0.0)
    try:
        time.sleep(0.3)
        first = request(bus.session, bus.keys.tare, TareRequest(samples=200), TareReply, timeout_s=10.0)
        assert first.force.x == pytest.approx(0.0, abs=0.1)
        stream.fx = 250.0  # someone leans on the robot, perfectly still
        time.sleep(0.2)
        with pytest.raises(RequestRejected, match="steady push of 250 N"):
            request(bus.session, bus.keys.tare, TareRequest(samples=200), TareReply, timeout_s=10.0)
    finally:
        stream.close()


# ----- 8. a safety state that says what it waits for ----------------------------------------------------
def test_waiting_after_a_transient_timeout_says_for_what(make_stack, make_bus):
    stack = make_stack(services=("base_bridge", "admittance"), admittance={"tare_on_start": False})
    bus = make_bus(stack)
    stream = WrenchStream(bus, fx=0.0)
    try:
        time.sleep(0.3)
        stream.fx = 23.0
        stream.paused.set()  # a silence longer than a transient dropout: wrench_timeout
        time.sleep(0.2 + stack.cfg.admittance.transient_timeout_ms * 1e-3)
        stream.paused.clear()  # back, but the person keeps pushing
        time.sleep(0.5)
        st = request(bus.session, bus.keys.safety_get, None, SafetyState)
        assert st.state == "waiting"
        assert "dead band" in st.reason and "|F| = 23 N" in st.reason
        out = wander(stack, "status")
        assert "waiting for the force to return inside the dead band: |F| = 23 N" in out.stdout
    finally:
        stream.close()


# ----- (access control) the second line: queryables refuse wildcards ------------------------------
def test_a_wildcard_query_reaches_no_handler_even_without_the_routers_acl(make_stack, make_bus):
    stack = make_stack(services=("base_bridge", "admittance"), admittance={"tare_on_start": False})
    bus = make_bus(stack)
    assert wander(stack, "estop").returncode == 0
    before = request(bus.session, bus.keys.params_get, None, AdmittanceParams)
    answers = []
    for expr, payload in [("estop/*", EStopRelease(source="wildcard")), ("admittance/params/*",
                                                                        ParamsRequest(M=99, D=199)),
                          ("**", ParamsRequest(M=99, D=199))]:
        for r in bus.session.get(f"{bus.keys.prefix}/{expr}", payload=payload.to_bytes(), timeout=2.0):
            answers.append((expr, r.ok is not None, r.err and Rejection.from_bytes(r.err.payload.to_bytes())))
    assert answers and all(not ok and rej.code == "forbidden" for _, ok, rej in answers), answers
    assert latches(bus) == (True, True)
    assert request(bus.session, bus.keys.params_get, None, AdmittanceParams) == before
