"""A model of the 6-axis FT sensor: frame change, body-weight support, bias,
noise at the stated resolution, and saturation at the range."""

from __future__ import annotations

import math

import numpy as np

from wander.config.sensor_bridge import SensorModelConfig

G = 9.81
NOISE_BLOCK = 1024


class FTSensorModel:
    def __init__(self, cfg: SensorModelConfig, body_mass_kg: float, weight_support: float, seed: int = 0,
                 rate_hz: float = 1000.0):
        """``rate_hz``: how often measure() is called (the device filter's step)."""
        self.cfg = cfg
        self.rng = np.random.default_rng(seed)
        self.bias = np.array(cfg.bias_n + cfg.bias_nm)
        self.noise = np.array(cfg.noise_n + cfg.noise_nm)
        self.range = np.array(cfg.range_n + cfg.range_nm)
        self._bias, self._noise, self._range = self.bias.tolist(), self.noise.tolist(), self.range.tolist()
        self.vertical_load = -weight_support * body_mass_kg * G
        # Noise drawn in blocks: the same numbers in the same order as one
        # draw of six per sample (numpy's Generator fills sequentially), at a
        # fraction of the per-call cost.
        self._normals: list[list[float]] = []
        self._next = 0
        self._filtered: list[float] | None = None  # the device filter's state
        self.filter_hz = cfg.filter_hz
        self._gain = -math.expm1(-2.0 * math.pi * cfg.filter_hz / rate_hz) if cfg.filter_hz else 1.0

    def _filter(self, reading: list[float]) -> list[float]:
        if self._filtered is None:
            self._filtered = list(reading)
        else:
            g = self._gain
            self._filtered = [y + g * (x - y) for x, y in zip(reading, self._filtered)]
        return self._filtered

    def measure(self, wrench_world: np.ndarray, robot_yaw: float) -> tuple[np.ndarray, bool]:
        """The 6-D reading for a planar wrench (Fx, Fy, tau_z) on the robot in
        the world frame; the sensor frame is the base frame. Returns the
        reading and whether any axis saturated."""
        c, s = math.cos(robot_yaw), math.sin(robot_yaw)
        if isinstance(wrench_world, tuple):  # the simulated person's three floats
            fx, fy, tz = wrench_world
        else:
            fx, fy, tz = wrench_world.tolist() if isinstance(wrench_world, np.ndarray) else map(float, wrench_world)
        if self._next >= len(self._normals):
            self._normals, self._next = self.rng.standard_normal((NOISE_BLOCK, 6)).tolist(), 0
        e0, e1, e2, e3, e4, e5 = self._normals[self._next]
        self._next += 1
        (b0, b1, b2, b3, b4, b5), (k0, k1, k2, k3, k4, k5) = self._bias, self._noise
        # scalar arithmetic: this runs at the sensor rate
        reading = [(c * fx + s * fy) + b0 + k0 * e0, (-s * fx + c * fy) + b1 + k1 * e1,
                   self.vertical_load + b2 + k2 * e2, 0.0 + b3 + k3 * e3, 0.0 + b4 + k4 * e4, tz + b5 + k5 * e5]
        if self.filter_hz is not None:
            reading = self._filter(reading)
        saturated = False
        clipped = []
        for x, r in zip(reading, self._range):
            if x >= r:
                saturated, x = True, r
            elif x <= -r:
                saturated, x = True, -r
            clipped.append(x)
        return np.array(clipped), saturated
