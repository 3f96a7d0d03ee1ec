"""A simulated subject on the bus: whenever set A or B is put on the robot,
it measures the trial on the live streams (the simulated person of the
sensor bridge keeps walking), and once both sets of a comparison are
measured it answers by its hidden comfort model (``comfort.py``).

The body is the sensor bridge's simulated person (same mass and seed). Trial
windows are [switch + settle_s, switch + settle_s + trial_s] on message stamps.
"""

from __future__ import annotations

import threading
import time
from collections import deque

import numpy as np

from wander.bus.errors import RequestRejected
from wander.bus.messages import Answer, Odometry, SessionState, Wrench
from wander.evaluation.subject.comfort import ComfortModel, trial_measurements
from wander.bus.runtime import Service
from wander.bus.session import Unreachable, request

BUFFER_S = 120.0


class SimulatedSubjectNode(Service):
    name = "simulated_subject"

    def setup(self) -> None:
        person = self.cfg.sensor_bridge.person
        self.model = ComfortModel(person.mass_kg, person.seed)
        self.lock = threading.Lock()
        self.forces: deque = deque(maxlen=int(BUFFER_S * self.cfg.sensor_bridge.rate_hz))
        self.accs: deque = deque(maxlen=int(BUFFER_S * self.cfg.base_bridge.rate_hz))
        self.bias_buf: list[tuple[float, float]] = []
        self.bias: np.ndarray | None = None
        self.robot_still = False
        self.state: SessionState | None = None
        # every time a set went on the robot: (session, iteration, which, since, params)
        self.episodes: dict[tuple, object] = {}
        self.costs: dict[tuple[str, int], dict[str, float]] = {}
        self.answered: set[tuple[str, int]] = set()
        self.subscribe(self.keys.wrench, "wrench", Wrench, self.on_wrench)
        self.subscribe(self.keys.odom, "odom", Odometry, self.on_odom)
        self.subscribe(self.keys.session_state, "session_state", SessionState, self.on_state)
        self.every(0.1, self.tick, "subject")
        self.log.info("simulated subject: %.0f kg, prefers M ~ %.0f kg, D ~ %.0f N s/m (hidden)",
                      self.model.body_mass_kg, self.model.m_pref, self.model.d_pref)

    def on_wrench(self, w: Wrench) -> None:
        with self.lock:
            if self.bias is None:
                # the sensor's bias, from the person standing still at the start
                if self.robot_still:
                    self.bias_buf.append((w.force.x, w.force.y))
                    if len(self.bias_buf) >= self.cfg.admittance.tare_samples:
                        self.bias = np.mean(self.bias_buf, axis=0)
                return
            self.forces.append((w.stamp, w.force.x - self.bias[0], w.force.y - self.bias[1]))

    def on_odom(self, o: Odometry) -> None:
        with self.lock:
            self.robot_still = abs(o.vx) + abs(o.vy) + abs(o.wz) < 1e-4
            self.accs.append((o.stamp, o.ax, o.ay))

    def on_state(self, st: SessionState) -> None:
        with self.lock:
            if self.state is None or st.seq > self.state.seq or st.session_id != self.state.session_id:
                self.state = st
            if st.session_id and st.active and st.active_since and not st.finished:
                params = st.a if st.active == "A" else st.b
                if params is not None:
                    self.episodes.setdefault((st.session_id, st.iteration, st.active, st.active_since), params)

    def _window(self, samples, t0: float, t1: float) -> np.ndarray:
        rows = [s for s in samples if t0 <= s[0] <= t1]
        return np.array(rows).reshape(-1, 3)

    def tick(self) -> None:
        cfg = self.cfg.optimizer
        now = time.time()
        with self.lock:
            # measure every trial whose window has passed, current or not
            for (sid, k, which, since), params in list(self.episodes.items()):
                t0 = since + cfg.settle_s
                t1 = t0 + cfg.trial_s
                if now < t1 + 0.1:
                    continue
                del self.episodes[(sid, k, which, since)]
                f = self._window(self.forces, t0, t1)
                a = self._window(self.accs, t0, t1)
                effort, jerk = trial_measurements(f[:, 1:], a[:, 0], a[:, 1:])
                cost = self.model.cost(effort, jerk, params.M, params.D)
                self.costs.setdefault((sid, k), {})[which] = cost
                self.log.info("comparison %d, set %s (M=%.1f, D=%.1f): effort %.1f N, jerk %.2f m/s^3, cost %.3f",
                              k + 1, which, params.M, params.D, effort, jerk, cost)
            st = self.state
            if st is None or st.session_id is None or st.finished:
                return
            key = (st.session_id, st.iteration)
            done = self.costs.get(key, {})
            if not ("A" in done and "B" in done) or key in self.answered:
                return
            pi = self.model.compare(done["B"], done["A"])
        answer = Answer(answer_id=f"{st.session_id}-{st.iteration + 1}-sim", iteration=st.iteration + 1, pi=pi)
        try:
            request(self.session, self.keys.session_answer, answer, SessionState, timeout_s=5.0)
            with self.lock:
                self.answered.add(key)
            self.log.info("comparison %d answered %+d", st.iteration + 1, pi)
        except (RequestRejected, Unreachable) as exc:
            self.log.warning("answer to comparison %d not taken: %s", st.iteration + 1, exc)
