"""A simulated subject on the bus: it measures each trial of the open
comparison, exactly as the optimizer recorded it (the set the controller
confirmed, from its ``applied_at``), on the live streams (the simulated
person of the sensor bridge keeps walking), and once the latest trial of
both sets is measured it answers by its hidden comfort model
(``comfort.py``), sending the windows it measured with the answer.

The body is the sensor bridge's simulated person (same mass and seed). A
trial's window is [applied_at + settle_s, applied_at + settle_s + trial_s]
on message stamps, cut at the trial's end, and measured once both streams
have passed its end by their stamps; a trial that ran less than
``min_trial_s`` is not judged (the optimizer would refuse the answer), and a
window that began before this subject was listening (it restarted), that the
streams stop short of, or too thin for the felt jerk's filter is not
measured: the console runs the comparison again. The sensor's bias, estimated
once with the robot standing still at the start, is kept on disk
(``<optimizer.data_dir>/simulated_subject-<robot>.json``), so a restarted
subject measures at once, without waiting for the walking person to stop.
"""

from __future__ import annotations

import json
import threading
import time
from pathlib import Path
from collections import deque

import numpy as np

from wander.bus.errors import RequestRejected
from wander.bus.messages import Answer, Odometry, SessionState, Trial, WindowMeasurement, Wrench
from wander.evaluation.metrics import FILTER_MIN_SAMPLES, one_per_stamp
from wander.evaluation.subject.comfort import FELT_BELOW_HZ, ComfortModel, trial_measurements
from wander.bus.runtime import Service
from wander.bus.session import Unreachable, request
from wander.config.admittance import SensorRange

BUFFER_S = 120.0
# Data of a window's last instant is here this long after it (bus latency).
LATENCY_S = 0.1
# A window is measured once both streams have passed its end by their stamps;
# streams that have not within this long after it do not make one.
STREAM_WAIT_S = 5.0


# The fewest samples of each stream a window is judged on: the felt jerk's
# filter needs more odometry samples than this (``metrics.FILTER_MIN_SAMPLES``),
# and an effort needs forces (a gap in the wrench stream read as effort 0); a
# 5 s trial (optimizer.min_trial_s) has 1,000 odometry samples at the base's
# 200 Hz and 5,000 wrenches at the sensor's 1 kHz.
MIN_WINDOW_SAMPLES = FILTER_MIN_SAMPLES


def odometry_in_order(rows: np.ndarray) -> np.ndarray:
    """A window's (stamp, ax, ay) rows in stamp order, one per stamp
    (``metrics.one_per_stamp``: the felt jerk's filter needs a rate)."""
    return rows[one_per_stamp(rows[:, 0])]


def plausible_force(fx: float, fy: float, sensor_range: SensorRange) -> bool:
    """A planar force the sensor can measure: finite and within its range
    (``admittance.sensor_range``, the controller's rule). Anything else on the
    wrench key (a foreign publisher, a corrupt sample) is no force of the person's."""
    return not sensor_range.beyond((fx, fy))


class SimulatedSubjectNode(Service):
    name = "simulated_subject"

    def setup(self) -> None:
        person = self.cfg.sensor_bridge.person
        self.model = ComfortModel(person.mass_kg, person.seed)
        self.lock = threading.Lock()
        self.forces: deque = deque(maxlen=int(BUFFER_S * self.cfg.sensor_bridge.rate_hz))
        self.accs: deque = deque(maxlen=int(BUFFER_S * self.cfg.base_bridge.rate_hz))
        self.bias_buf: list[tuple[float, float]] = []
        self.sensor_range = self.cfg.admittance.sensor_range
        self.implausible = 0  # wrench samples beyond the sensor's range, dropped
        self.bias_file = Path(self.cfg.optimizer.data_dir).expanduser() / f"simulated_subject-{self.cfg.robot_id}.json"
        self.bias: np.ndarray | None = self._load_bias()
        self.robot_still = False
        self.state: SessionState | None = None
        # per trial id: (measurement, cost), or None when it cannot be measured
        self.measured: dict[str, tuple[WindowMeasurement, float] | None] = {}
        self.answered: set[tuple[str, int]] = set()
        self.subscribe(self.keys.wrench, self.on_wrench)
        self.subscribe(self.keys.odom, self.on_odom)
        self.subscribe(self.keys.session_state, self.on_state)
        self.every(0.1, self.tick, "subject")
        self.log.info("simulated subject: %.0f kg, prefers M ~ %.0f kg, D ~ %.0f N s/m (hidden)",
                      self.model.body_mass_kg, self.model.m_pref, self.model.d_pref)

    def on_wrench(self, w: Wrench) -> None:
        if not plausible_force(w.force.x, w.force.y, self.sensor_range):
            self.implausible += 1
            if self.implausible == 1 or self.implausible % 1000 == 0:
                self.log.warning("%d wrench samples beyond the sensor's range dropped (the latest: %g, %g N)",
                                 self.implausible, w.force.x, w.force.y)
            return
        with self.lock:
            if self.bias is None:
                # the sensor's bias, from the person standing still at the start
                if self.robot_still:
                    self.bias_buf.append((w.force.x, w.force.y))
                    if len(self.bias_buf) >= self.cfg.admittance.tare_samples:
                        self.bias = np.mean(self.bias_buf, axis=0)
                        self._save_bias()
                return
            self.forces.append((w.stamp, w.force.x - self.bias[0], w.force.y - self.bias[1]))

    def _load_bias(self) -> np.ndarray | None:
        try:
            doc = json.loads(self.bias_file.read_text())
            bias = np.array([float(doc["fx"]), float(doc["fy"])])
        except (OSError, ValueError, KeyError, TypeError):
            return None  # none yet (or damaged): estimated again at rest
        if not plausible_force(bias[0], bias[1], self.sensor_range):
            self.log.warning("the kept sensor bias %s (%s) is beyond the sensor's range: estimated again at rest",
                             bias.tolist(), self.bias_file)
            return None
        return bias

    def _save_bias(self) -> None:
        self.bias_file.parent.mkdir(parents=True, exist_ok=True)
        tmp = self.bias_file.with_suffix(".tmp")
        tmp.write_text(json.dumps({"fx": float(self.bias[0]), "fy": float(self.bias[1])}))
        tmp.replace(self.bias_file)

    def on_odom(self, o: Odometry) -> None:
        with self.lock:
            self.robot_still = abs(o.vx) + abs(o.vy) + abs(o.wz) < 1e-4
            self.accs.append((o.stamp, o.ax, o.ay))

    def on_state(self, st: SessionState) -> None:
        with self.lock:
            if self.state is None or st.seq > self.state.seq or st.session_id != self.state.session_id:
                self.state = st

    def _window(self, samples, t0: float, t1: float) -> np.ndarray:
        rows = [s for s in samples if t0 <= s[0] <= t1]
        return np.array(rows).reshape(-1, 3)

    def window_of(self, t: Trial) -> tuple[float, float]:
        """The window of a trial this subject judges by (see the docstring)."""
        cfg = self.cfg.optimizer
        t0 = t.applied_at + cfg.settle_s
        t1 = t0 + cfg.trial_s
        return t0, t1 if t.ended_at is None else min(t1, t.ended_at)

    def _measure(self, t: Trial, now: float) -> None:
        """Measure a trial once its window has passed (lock held)."""
        cfg = self.cfg.optimizer
        if t.trial_id in self.measured:
            return
        t0, t1 = self.window_of(t)
        if t.ended_at is None and now < t1 + LATENCY_S:
            return
        if t.ran_s(now) < cfg.min_trial_s or t1 <= t0:
            self.measured[t.trial_id] = None  # too short to be judged
            return
        if not self.forces or not self.accs or self.forces[0][0] > t0 or self.accs[0][0] > t0:
            self.measured[t.trial_id] = None
            self.log.warning("comparison %d, set %s: its window began before I was listening; not measured",
                             t.iteration + 1, t.which)
            return
        if self.forces[-1][0] < t1 or self.accs[-1][0] < t1:
            # The window's last samples are still on their way: their stamps say so, not the clock (a
            # trial's end arrives as soon as the console switches; a restarted or starved process
            # receives the streams late). Streams that stop short of it do not make a window.
            if now < t1 + STREAM_WAIT_S:
                return
            self.measured[t.trial_id] = None
            self.log.warning("comparison %d, set %s: its window ends at %.3f, the last wrench is stamped %.3f and "
                             "the last odometry %.3f, %.1f s later (a stream stopped, or its clock is behind); "
                             "not measured", t.iteration + 1, t.which, t1, self.forces[-1][0], self.accs[-1][0],
                             STREAM_WAIT_S)
            return
        f = self._window(self.forces, t0, t1)
        a = odometry_in_order(self._window(self.accs, t0, t1))
        if len(a) <= MIN_WINDOW_SAMPLES or len(f) <= MIN_WINDOW_SAMPLES:
            self.measured[t.trial_id] = None  # too thin to be judged; the console runs it again
            self.log.warning("comparison %d, set %s: %d odometry samples and %d wrenches in its window; not judged",
                             t.iteration + 1, t.which, len(a), len(f))
            return
        effort, jerk = trial_measurements(f[:, 1:], a[:, 0], a[:, 1:], FELT_BELOW_HZ)  # measured odometry: what is felt
        if not (np.isfinite(effort) and np.isfinite(jerk)):
            self.measured[t.trial_id] = None  # never an answer from a broken measurement; the console runs it again
            self.log.warning("comparison %d, set %s: effort %s, jerk %s are no measurement; not judged",
                             t.iteration + 1, t.which, effort, jerk)
            return
        p = t.params
        cost = self.model.cost(effort, jerk, p.M, p.D)
        self.measured[t.trial_id] = (WindowMeasurement(t0=t0, t1=t1, effort_n=effort, jerk=jerk, samples=len(f)), cost)
        self.log.info("comparison %d, set %s (M = %.1f kg, D = %.1f N s/m): effort %.1f N, jerk %.2f m/s^3, "
                      "cost %.3f", t.iteration + 1, t.which, p.M, p.D, effort, jerk, cost)

    def tick(self) -> None:
        now = time.time()
        with self.lock:
            st = self.state
            if st is None or st.session_id is None or st.finished or st.abandoned:
                return
            for t in st.trials:
                self._measure(t, now)
            key = (st.session_id, st.iteration)
            if key in self.answered:
                return
            judged = {}
            for which in ("A", "B"):
                mine = [t for t in st.trials if t.which == which]
                m = self.measured.get(mine[-1].trial_id) if mine else None
                if m is None:
                    return  # the latest trial of this set is not measured (yet)
                judged[which] = m
            pi = self.model.compare(judged["B"][1], judged["A"][1], self.model.flip_draw(st.iteration))
        answer = Answer(answer_id=f"{st.session_id}-{st.iteration + 1}-sim", iteration=st.iteration + 1, pi=pi,
                        measured={w: m for w, (m, _) in judged.items()})
        try:
            request(self.session, self.keys.session_answer, answer, SessionState, timeout_s=5.0)
            with self.lock:
                self.answered.add(key)
            self.log.info("comparison %d answered %+d", st.iteration + 1, pi)
        except Unreachable as exc:
            # It may have been taken with its reply lost or late: the same id
            # goes again while the session still waits, and counts once.
            self.log.warning("no reply yet to the answer to comparison %d (%s); sent again, with the same id, while "
                             "the session waits for it", st.iteration + 1, exc)
        except RequestRejected as exc:
            self.log.warning("answer to comparison %d not taken: %s", st.iteration + 1, exc)
