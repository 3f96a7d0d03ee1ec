"""The standstill rows of ``wander bench faults`` (issue 29): a base that does
not obey, or odometry that lies, on the simulated base and on the fake ROS 2
base, each on a fresh stack of OS processes over Zenoh (about 15 s a row).

The person walks the robot forward at 0.5 m/s (the fault bench's walk). The
base's fault (``base_bridge.model.fault``) begins after ``FAULT_AFTER_S`` of
commanded motion, while it cruises; the base says when (its diagnostics'
``fault_began``). A fault of the base's motion is harmless until a stop, so
the bench then asks for one, as an operator would (an e-stop), 0.1 s after
the fault's start; an odometry fault is judged from its start. Each row says how long from that moment
(the stop request, or the fault's start when the monitor found it first)
to the detection (the base bridge's fault event) and to the hard stop (the
simulated base brakes in the same step; the ROS 2 base's hard-stop Bool as
it arrives on the bus), how far the base travelled after it (its true path,
from its driver's ``travelled``, whatever its odometry said), the largest
acceleration its odometry showed, and whether a fault stayed latched with
the base at rest.
"""

from __future__ import annotations

import math
import sys
import threading
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import zenoh

from wander.base_bridge.base_faults import MOTION_FAULTS, ODOMETRY_FAULTS
from wander.base_bridge.drivers import ros2_wire as ros2
from wander.base_bridge.standstill import StandstillFault
from wander.bus.inputs import Fifo, Inputs
from wander.bus.contract import Keys
from wander.bus.messages import BaseState, Diagnostics, EStop, FaultEvent, Odometry
from wander.bus.session import CONTROL, open_session, request, wait_alive
from wander.config import WanderConfig
from wander.processes import LocalStack

FAULT_AFTER_S = 8.0  # of commanded motion: the robot cruises at 0.5 m/s by then
STOP_AFTER_FAULT_S = 0.1  # the stop request, after the motion fault's start
DETECT_WITHIN_S = 0.5  # the target
OBSERVE_S = 4.0  # after the detection (or the stop request), for the base to come to rest
WINDOW_S = 0.05  # acceleration is judged over windows this long
CHECKS = {f.value for f in StandstillFault}
DRIVERS = {"sim": "mock", "ROS 2 fake base": "ros2"}


def row_names() -> list[str]:
    return [f"base {fault} ({where})" for where in DRIVERS for fault in MOTION_FAULTS + ODOMETRY_FAULTS]


@dataclass
class StandstillRow:
    fault: str
    driver: str
    reference: str = ""  # "stop request" or "fault start"
    detected: str = ""  # the check that failed
    detected_s: float | None = None  # from the reference
    hard_stop_s: float | None = None
    travelled_m: float | None = None  # after the reference
    max_accel: float = 0.0  # m/s^2 over any 50 ms window of the odometry after the reference
    latched_at_rest: bool = False  # a fault latched and the base standing still at the end
    within_target: bool = False
    detail: str = ""
    note: str = ""


class _Watch:
    """What the bench hears: odometry, the base bridge's fault events, the
    diagnostics, the ROS 2 hard-stop output; wall-clock receipt times."""

    def __init__(self, session: zenoh.Session, keys: Keys, hard_stop_key: str | None):
        self.lock = threading.Lock()
        self.odom: list[tuple[float, Odometry]] = []
        self.faults: list[FaultEvent] = []
        self.diag: dict[str, list[Diagnostics]] = {}
        self.hard_stops: list[float] = []
        self.inputs = Inputs(session, keys, name="bench-standstill")
        for key, label, model, keep in (
                (keys.odom, "odom", Odometry, lambda t, m: self.odom.append((t, m))),
                (keys.fault, "fault", FaultEvent, lambda t, m: self.faults.append(m)),
                (keys.diagnostics("*"), "diagnostics", Diagnostics,
                 lambda t, m: self.diag.setdefault(m.service, []).append(m)),
                (hard_stop_key, "hard_stop", lambda payload, _attachment: ros2.decode_bool(payload),
                 lambda t, engaged: engaged and self.hard_stops.append(t))):
            if key:
                self.inputs.subscribe(key, self._kept(keep), model=model, label=label, queue=Fifo(100_000),
                                      with_receipt=True)

    def _kept(self, keep):
        def handler(msg, received_at: float) -> None:
            with self.lock:
                keep(received_at, msg)
        return handler

    def latest(self, service: str) -> Diagnostics | None:
        with self.lock:
            got = self.diag.get(service)
            return got[-1] if got else None

    def close(self) -> None:
        self.inputs.close()


def bench_standstill(cfg: WanderConfig, names: list[str] | None, tmp: Path, progress: bool = True) -> list[dict]:
    rows = []
    for name in names or row_names():
        fault, where = name[len("base "):].split(" (", 1)
        row = StandstillRow(fault, where.rstrip(")"))
        try:
            _measure(row, cfg, tmp / f"standstill-{len(rows):02d}")
        except Exception as exc:  # noqa: BLE001 - a row that could not be measured says why
            row.note = f"not measured: {exc}"
        rows.append(asdict(row))
        if progress:
            print(f"  {name}: {row.detected or 'NOT DETECTED'} after {_s(row.detected_s)} from the "
                  f"{row.reference or '?'}, hard stop {_s(row.hard_stop_s)}, travelled "
                  f"{'?' if row.travelled_m is None else f'{row.travelled_m:.3f} m'}", file=sys.stderr, flush=True)
    return rows


def _measure(row: StandstillRow, cfg: WanderConfig, tmp: Path) -> None:
    from wander.evaluation.bench.faults import walking_config

    c = walking_config(cfg, tmp)
    c.base_bridge.model.fault = row.fault
    c.base_bridge.model.fault_after_s = FAULT_AFTER_S
    driver = DRIVERS[row.driver]
    c.base_bridge.driver = driver
    services = ("base_bridge", "admittance", "sensor_bridge") + (("fake_ros2_base",) if driver == "ros2" else ())
    truth = "fake_ros2_base" if driver == "ros2" else "base_bridge"
    rc = c.base_bridge.ros2
    hard_key = ros2.key_for(rc.hard_stop_topic, ros2.BOOL, rc) if driver == "ros2" and rc.hard_stop_topic else None
    stack = session = watch = None
    with open(tmp / "stack.log", "w") as log:
        try:
            stack = LocalStack(c, 0, services, output=log)
            stack.start()
            keys = Keys(c.robot_id)
            session = open_session(stack.peer_config().zenoh)
            wait_alive(session, keys.alive(), stack.services, 30.0)
            watch = _Watch(session, keys, hard_key)
            estop = session.declare_publisher(keys.estop, **CONTROL)  # declared early: its routes exist when used
            moved = _wait(lambda: next((m.stamp for _, m in list(watch.odom) if abs(m.vx) > 1e-3), None), 40.0,
                          "the base to move")
            asked = None
            if row.fault in MOTION_FAULTS:
                # The motion faults show at a stop: ask for one, as an operator
                # would, just after the fault begins (its commanded motion
                # began with the base's first motion).
                time.sleep(max(0.0, moved + FAULT_AFTER_S + STOP_AFTER_FAULT_S - time.time()))
                asked = time.time()
                estop.put(EStop(stamp=asked, engaged=True, source="bench", reason="stop request").to_bytes())
            began = float(_wait(lambda: (d := watch.latest(truth)) is not None and d.values.get("fault_began"),
                                FAULT_AFTER_S + 40.0, "the simulated fault to begin"))
            t_ref, row.reference = began, "fault start"
            if asked is not None:
                if asked < began:
                    row.note = f"the stop was asked {began - asked:.2f} s before the fault began"
                found = _detected(watch)
                if found is None or found.stamp > asked:
                    t_ref, row.reference = asked, "stop request"
            _wait(lambda: _detected(watch), DETECT_WITHIN_S + 3.0, "", fail=False)
            time.sleep(OBSERVE_S)
            d0 = _travelled_at(watch, truth, t_ref)
            final = _wait(lambda: (d := watch.latest(truth)) is not None and d.stamp > time.time() - 0.5 and d, 3.0,
                          "fresh diagnostics of the base")
            row.travelled_m = None if d0 is None else max(0.0, float(final.values["travelled"]) - d0)
            _judge(row, watch, t_ref, request(session, keys.base_state_get, None, BaseState))
        finally:
            if watch is not None:
                watch.close()
            if session is not None:
                session.close()
            if stack is not None:
                stack.stop()


def _detected(watch: _Watch) -> FaultEvent | None:
    with watch.lock:
        return next((f for f in watch.faults if f.source == "base_bridge" and f.active and f.code in CHECKS), None)


def _travelled_at(watch: _Watch, truth: str, t: float) -> float | None:
    """The true path length at wall time ``t``: the last diagnostics before
    it, plus the odometry's path from then to ``t`` (true before the fault's
    consequences: the reference is the fault's start or a stop request)."""
    with watch.lock:
        before = [d for d in watch.diag.get(truth, []) if d.stamp <= t]
        odom = list(watch.odom)
    if not before:
        return None
    d = before[-1]
    path = float(d.values["travelled"])
    seen = [(m.stamp, math.hypot(m.vx, m.vy)) for _, m in odom if d.stamp < m.stamp <= t]
    prev = d.stamp
    for stamp, v in seen:
        path += v * (stamp - prev)
        prev = stamp
    return path


def _judge(row: StandstillRow, watch: _Watch, t_ref: float, base: BaseState) -> None:
    found = _detected(watch)
    if found is not None:
        row.detected, row.detail = found.code, found.detail
        row.detected_s = max(0.0, found.stamp - t_ref)
        with watch.lock:
            hard = [t for t in watch.hard_stops if t >= found.stamp - 0.01]
        if row.driver == "sim":
            row.hard_stop_s = row.detected_s  # the simulated base brakes in the same step
        elif hard:
            row.hard_stop_s = hard[0] - t_ref
    with watch.lock:
        odom = [m for t, m in watch.odom if t >= t_ref - 0.05]
    # Windows within runs of forward stamps: where the stamps stepped back
    # (odometry_backwards) they are offset, and a window across it is no time.
    runs, run = [], []
    for m in odom:
        if run and m.stamp <= run[-1][0]:
            runs.append(run)
            run = []
        run.append((m.stamp, math.hypot(m.vx, m.vy)))
    runs.append(run)
    for speeds in runs:
        for i, (s0, v0) in enumerate(speeds):
            j = next((j for j in range(i, len(speeds)) if speeds[j][0] - s0 >= WINDOW_S), None)
            if j is None:
                break
            row.max_accel = max(row.max_accel, abs(speeds[j][1] - v0) / (speeds[j][0] - s0))
    final = watch.latest("base_bridge" if row.driver == "sim" else "fake_ros2_base")
    still = final is not None and float(final.values.get("speed", 1.0)) < 0.02
    row.latched_at_rest = bool(base.standstill_fault) and base.estop_latched and base.hard_stop and still
    row.within_target = (row.detected_s is not None and row.detected_s <= DETECT_WITHIN_S
                         and row.hard_stop_s is not None and row.hard_stop_s <= DETECT_WITHIN_S
                         and row.latched_at_rest)


def _wait(pred, timeout_s: float, what: str, fail: bool = True):
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        got = pred()
        if got:
            return got
        time.sleep(0.01)
    if fail:
        raise TimeoutError(f"waited {timeout_s:.0f} s for {what}")
    return None


def _s(x: float | None) -> str:
    return "never" if x is None else f"{x:.2f} s"


def table(rows: list[dict]) -> str:
    out = ["| base fault | base | from | detected as | after | hard stop after | travelled after | "
           "max accel (50 ms) | latched at rest | within 0.5 s |",
           "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        travelled = "?" if r["travelled_m"] is None else f"{r['travelled_m']:.3f} m"
        out.append(f"| {r['fault']} | {r['driver']} | {r['reference'] or '-'} | {r['detected'] or 'NOT DETECTED'} | "
                   f"{_s(r['detected_s'])} | {_s(r['hard_stop_s'])} | {travelled} | {r['max_accel']:.2f} m/s^2 | "
                   f"{'yes' if r['latched_at_rest'] else 'NO'} | {'yes' if r['within_target'] else 'NO'}"
                   f"{' - ' + r['note'] if r['note'] else ''} |")
    return "\n".join(out)
