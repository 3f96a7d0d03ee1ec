"""The closed loop composed in-process from the same cores the services use:
simulated person -> FT sensor model -> admittance pipeline -> the base
bridge's safety line (its watchdog and standstill monitor) -> simulated
base, on a simulated clock (faster than real time, deterministic for a seed).

The services run this same loop over Zenoh, one core per process; a
standstill fault here does what the base bridge does with one: both latches,
the base's brakes (``faults`` lists each).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from wander.admittance.pipeline import AdmittancePipeline
from wander.base_bridge.base_faults import FaultyBase
from wander.base_bridge.base_model import OmniBase
from wander.base_bridge.standstill import Detected, StandstillMonitor
from wander.base_bridge.watchdog import BaseWatchdog
from wander.config import WanderConfig
from wander.bus.messages import Wrench
from wander.sensor_bridge.ft_sensor import FTSensorModel
from wander.sensor_bridge.paths import WalkingPath, load_path_spec
from wander.sensor_bridge.person import SimulatedPerson

EPOCH = 1.0e9  # simulated stamps start here (seconds), well clear of zero


@dataclass
class Trace:
    t: list = field(default_factory=list)
    cmd: list = field(default_factory=list)
    pose: list = field(default_factory=list)
    vel: list = field(default_factory=list)
    acc: list = field(default_factory=list)
    wrench: list = field(default_factory=list)
    state: list = field(default_factory=list)

    def arrays(self) -> dict[str, np.ndarray]:
        return {k: np.array(v) for k, v in self.__dict__.items()}


class ClosedLoop:
    def __init__(self, cfg: WanderConfig, path: WalkingPath | None = None, epoch: float = EPOCH):
        sb = cfg.sensor_bridge
        self.epoch = epoch  # the stamp of simulated time zero
        self.cfg = cfg
        self.path = path or WalkingPath(load_path_spec(sb.person.path), loop=sb.person.loop)
        self.person = SimulatedPerson(sb.person, self.path)
        self.sensor = FTSensorModel(sb.sensor, sb.person.mass_kg, sb.person.body_weight_support, sb.person.seed,
                                    rate_hz=sb.rate_hz)
        self.pipeline = AdmittancePipeline(cfg.admittance)
        self.base = OmniBase(cfg.base_bridge.model)
        self.faulty = FaultyBase(cfg.base_bridge.model, self.base)
        self.watchdog = BaseWatchdog(cfg.base_bridge)
        self.monitor = StandstillMonitor(cfg.base_bridge)
        self.faults: list[Detected] = []
        self.dt = 1.0 / sb.rate_hz
        self.odom_every = max(1, round(sb.rate_hz / cfg.base_bridge.rate_hz))
        self.t = 0.0
        self.k = 0
        self.cmd = (0.0, 0.0, 0.0)
        self._odometry = None  # the base's true odometry of the last step that made one
        # What the sensor side knows of the robot: the last odometry sample (floats).
        self.seen_pose = self.base.pose3
        self.seen_vel = self.base.world_velocity3()

    def set_params(self, m: float, d: float) -> None:
        """Apply (M, D) as the controller's parameter queryable would (Table I rule for the rest)."""
        from wander.bus.messages import ParamsRequest

        self.pipeline.set_params(ParamsRequest(M=m, D=d))

    def safety(self) -> str:
        """The controller's safety state's name now ("ok", "waiting", "fault", "estop")."""
        return self.pipeline.safety_key().name

    def step(self) -> np.ndarray:
        """One step of the whole loop; the sensor's reading."""
        self.t += self.dt
        self.k += 1
        planar = self.person.step(self.t, self.dt, self.seen_pose, self.seen_vel)
        reading, saturated = self.sensor.measure(planar, self.seen_pose[2])
        wall = self.epoch + self.t  # the sensor's stamp and the controller's clock: one simulated clock
        values = tuple(reading.tolist())
        self._sample = (wall, self.k, values, saturated)
        # The controller and the base bridge's line as their nodes run them, but
        # handed the sample's and the command's fields: nothing is sent, so no message is built.
        vx, vy, wz, stopping = self.pipeline.take_sample(wall, values, saturated, 0, rx=self.t, wall=wall)
        self.cmd = (vx, vy, wz)
        self.watchdog.accept_velocity(wall, vx, vy, wz, stopping, self.t, wall)
        out = self.watchdog.step(self.t)
        self.faulty.step(out.target, self.dt)
        self.odom_due = self.k % self.odom_every == 0
        if self.odom_due:
            self.seen_pose = self.base.pose3
            self.seen_vel = self.base.world_velocity3()
            self._odometry = self.base.odometry(wall, self.k)
            reported = self.faulty.report(self._odometry)
            if reported is not None:
                self._escalate(self.monitor.observe(reported, self.t), wall)
            self._escalate(self.monitor.step(self.t, out.target, out.stopping), wall)
        return reading

    def _escalate(self, found: Detected | None, wall: float) -> None:
        if found is None:
            return
        self.faults.append(found)
        self.watchdog.engage()
        self.pipeline.engage_estop(wall, "base_bridge", f"{found.fault.value}: {found.detail}")
        self.base.braked = True

    @property
    def last_wrench(self) -> Wrench:
        """The last step's sensor sample as the sensor bridge would publish it."""
        stamp, seq, values, saturated = self._sample
        return Wrench.of(stamp, seq, values, saturated=saturated)

    def odometry(self):
        """The base's state as the base bridge would publish it now (the
        step's own, when this step made one and the base has not moved since)."""
        made = self._odometry
        if made is not None and made.seq == self.k:
            return made
        return self.base.odometry(self.epoch + self.t, self.k)

    def run(self, seconds: float, trace_every: int = 1) -> dict[str, np.ndarray]:
        tr = Trace()
        for i in range(int(round(seconds / self.dt))):
            reading = self.step()
            if i % trace_every == 0:
                tr.t.append(self.t)
                tr.cmd.append(self.cmd)
                tr.pose.append(self.base.pose.copy())
                tr.vel.append(self.base.vel.copy())
                tr.acc.append(self.base.acc.copy())
                tr.wrench.append(reading)
                tr.state.append(self.safety())
        return tr.arrays()
