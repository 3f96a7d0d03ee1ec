"""Walking paths as data: the simulated person's intent.

A path is JSON: ``{"name": ..., "loop": bool, "intro": [...], "segments": [...]}``;
the optional intro is walked once before the (looping) segments. Segments:

* ``{"pause": seconds}``
* ``{"move": [dx, dy, dyaw_deg], "duration": s, "frame": "body"|"world",
  "ramp": s}`` -- a displacement from the segment's start pose, in the
  person's heading frame by default; with ``ramp``, walked at a steady speed
  between a start and a stop that each take ``ramp`` seconds (a walk at a
  comfortable pace rather than one long acceleration and deceleration);
* ``{"figure8": {"length": m, "width": m}, "duration": s,
  "heading": "tangent"|"fixed", "ramp": s}`` -- a lemniscate of Gerono that
  starts and ends at the current pose, entered walking straight ahead (with
  ``ramp``: its parameter advances at a steady rate between the ramps).

Every moving segment follows a minimum-jerk phase s(tau) = 10 tau^3 - 15 tau^4
+ 6 tau^5, so velocity and acceleration are zero at both ends (a short
duration makes an abrupt start and stop). A ramped move's speed rises along
that same minimum-jerk shape, v(t) = v_c s(t / ramp), holds v_c, and falls
mirrored: acceleration is continuous and zero at both ends too.
"""

from __future__ import annotations

import bisect
import json
import math
from dataclasses import dataclass
from functools import cached_property
from importlib import resources
from pathlib import Path as FsPath

import numpy as np

FD_STEP_S = 1e-3


def min_jerk(tau: float) -> float:
    tau = min(max(tau, 0.0), 1.0)
    return tau**3 * (10.0 - 15.0 * tau + 6.0 * tau * tau)


def ramped(tau: float, ramp_frac: float) -> float:
    """Phase in [0, 1] of a move that ramps its speed up over the first
    ``ramp_frac`` of its duration (v = v_c min_jerk(t / ramp)), cruises, and
    ramps down over the last ``ramp_frac``. The ramp's distance is the
    integral of min_jerk, v_c r (2.5 x^4 - 3 x^5 + x^6), x = t / r; the
    whole move covers v_c (T - r), which fixes v_c. The second half mirrors
    the first."""
    tau = min(max(tau, 0.0), 1.0)
    if ramp_frac <= 0.0:
        return tau
    if tau > 0.5:
        return 1.0 - _ramped_first_half(1.0 - tau, ramp_frac)
    return _ramped_first_half(tau, ramp_frac)


def _ramped_first_half(tau: float, r: float) -> float:
    total = 1.0 - r  # v_c (T - r) with T = 1, v_c = 1
    if tau <= r:
        x = tau / r
        return r * x**4 * (2.5 - 3.0 * x + x * x) / total
    return (r * 1.0**4 * (2.5 - 3.0 * 1.0 + 1.0 * 1.0) + (tau - r)) / total


def _rot(yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s], [s, c]])


@dataclass
class _Segment:
    start: np.ndarray  # pose (x, y, yaw) at the segment start
    duration: float

    def __post_init__(self):
        self._start = tuple(float(v) for v in self.start)

    def pose3(self, tau: float) -> tuple[float, float, float]:
        """The pose at phase ``tau`` as three floats (scalar arithmetic: the
        person asks for three poses a step, at the sensor rate)."""
        raise NotImplementedError

    def pose(self, tau: float) -> np.ndarray:
        return np.array(self.pose3(tau))

    @property
    def end(self) -> np.ndarray:
        return self.pose(1.0)


class _Pause(_Segment):
    def pose3(self, tau: float) -> tuple[float, float, float]:
        return self._start


class _Move(_Segment):
    def __init__(self, start, duration, delta_world: np.ndarray, ramp_s: float | None = None):
        super().__init__(start, duration)
        self.delta = delta_world
        self._delta = tuple(float(v) for v in delta_world)
        self.ramp_frac = None if ramp_s is None else min(ramp_s / duration, 0.5) if duration > 0 else 0.5

    def pose3(self, tau: float) -> tuple[float, float, float]:
        phase = min_jerk(tau) if self.ramp_frac is None else ramped(tau, self.ramp_frac)
        (x0, y0, yaw0), (dx, dy, dyaw) = self._start, self._delta
        return x0 + phase * dx, y0 + phase * dy, yaw0 + phase * dyaw


class _Figure8(_Segment):
    def __init__(self, start, duration, length: float, width: float, tangent: bool, ramp_s: float | None = None):
        super().__init__(start, duration)
        self.ramp_frac = None if ramp_s is None else min(ramp_s / duration, 0.5) if duration > 0 else 0.5
        self.a, self.b = length / 2.0, width
        self.tangent = tangent
        # Rotate the curve so that it is entered straight ahead.
        self.entry = math.atan2(self.b, self.a)
        u = np.linspace(0.0, 2.0 * math.pi, 4001)
        heading = np.unwrap(np.arctan2(self.b * np.cos(2 * u), self.a * np.cos(u)))
        self._u, self._heading = u, heading - heading[0]
        self._u_list, self._heading_list = u.tolist(), self._heading.tolist()
        self._turn = _rot(self.start[2] - self.entry).tolist()

    def _heading_at(self, u: float) -> float:
        """``np.interp(u, self._u, self._heading)`` in scalar arithmetic, the
        same operations in the same order (numpy's per-call cost is most of
        a figure-8 pose, and the person asks for three a step)."""
        if u != u:  # NaN in, NaN out, as numpy's
            return math.nan
        xs, ys = self._u_list, self._heading_list
        j = bisect.bisect_right(xs, u) - 1
        if j < 0:
            return ys[0]
        if j >= len(xs) - 1:
            return ys[-1]
        if xs[j] == u:
            return ys[j]
        slope = (ys[j + 1] - ys[j]) / (xs[j + 1] - xs[j])
        return slope * (u - xs[j]) + ys[j]

    def pose3(self, tau: float) -> tuple[float, float, float]:
        u = 2.0 * math.pi * (min_jerk(tau) if self.ramp_frac is None else ramped(tau, self.ramp_frac))
        lx, ly = self.a * math.sin(u), self.b * math.sin(u) * math.cos(u)
        (r00, r01), (r10, r11) = self._turn
        x0, y0, yaw0 = self._start
        yaw = yaw0 + (self._heading_at(u) if self.tangent else 0.0)
        return x0 + (r00 * lx + r01 * ly), y0 + (r10 * lx + r11 * ly), yaw


class WalkingPath:
    """Intent pose, velocity and acceleration (world frame) as functions of time."""

    def __init__(self, spec: dict, start_pose=(0.0, 0.0, 0.0), loop: bool | None = None):
        self.name = spec.get("name", "path")
        self.loop = bool(spec.get("loop", False)) if loop is None else loop
        self.spec = spec
        self._intro = self._build(np.asarray(start_pose, dtype=float), spec.get("intro", []))
        loop_start = self._intro[-1].end if self._intro else np.asarray(start_pose, dtype=float)
        self._segments = self._build(loop_start, spec.get("segments", []))
        self.intro_duration = sum(s.duration for s in self._intro)
        lap_delta = self._segments[-1].end - self._segments[0].start if self._segments else np.zeros(3)
        # A path that does not return to its start goes on from its end.
        self._lap_delta = tuple(float(v) for v in lap_delta) if np.abs(lap_delta).max() > 1e-9 else None
        self._end = self._segments[-1].pose3(1.0) if self._segments else None
        self.period = sum(s.duration for s in self._segments)
        if self.period <= 0:
            raise ValueError(f"path {self.name!r} has no duration")

    def _build(self, pose: np.ndarray, specs: list) -> list[_Segment]:
        out: list[_Segment] = []
        for i, seg in enumerate(specs):
            if "pause" in seg:
                s: _Segment = _Pause(pose.copy(), float(seg["pause"]))
            elif "move" in seg:
                dx, dy, dyaw = (float(v) for v in seg["move"])
                d_xy = np.array([dx, dy])
                if seg.get("frame", "body") == "body":
                    d_xy = _rot(pose[2]) @ d_xy
                ramp = seg.get("ramp")
                s = _Move(pose.copy(), float(seg["duration"]), np.array([d_xy[0], d_xy[1], math.radians(dyaw)]),
                          None if ramp is None else float(ramp))
            elif "figure8" in seg:
                f = seg["figure8"]
                ramp = seg.get("ramp")
                s = _Figure8(pose.copy(), float(seg["duration"]), float(f["length"]), float(f["width"]),
                             seg.get("heading", "tangent") == "tangent", None if ramp is None else float(ramp))
            else:
                raise ValueError(f"path {self.name!r}: segment {i} is not pause, move or figure8: {seg}")
            if s.duration < 0:
                raise ValueError(f"path {self.name!r}: segment {i} has a negative duration")
            out.append(s)
            pose = s.end
        return out

    @property
    def duration(self) -> float:
        """Intro plus one pass of the segments."""
        return self.intro_duration + self.period

    def pose(self, t: float) -> np.ndarray:
        return np.array(self.pose3(t))

    def pose3(self, t: float) -> tuple[float, float, float]:
        """The pose at time ``t`` as three floats."""
        if t < 0:
            t = 0.0
        if t < self.intro_duration:
            for seg in self._intro:
                if t <= seg.duration:
                    return seg.pose3(t / seg.duration if seg.duration > 0 else 1.0)
                t -= seg.duration
        t = max(t - self.intro_duration, 0.0)
        laps = 0.0
        if self.loop:
            laps, t = divmod(t, self.period)
        p = None
        for seg in self._segments:
            if t <= seg.duration:
                p = seg.pose3(t / seg.duration if seg.duration > 0 else 1.0)
                break
            t -= seg.duration
        if p is None:
            p = self._end
        if laps and self._lap_delta is not None:
            ox, oy, oyaw = self._lap_delta
            return p[0] + laps * ox, p[1] + laps * oy, p[2] + laps * oyaw
        return p

    def stop_ahead(self, t: float) -> tuple[float, float, float, float, float, float] | None:
        """Where the straight move walked at time ``t`` comes to rest, if it
        ends in a pause (or the path's end): (x, y, ux, uy, t_start, t_end),
        the stop point, the move's unit direction (world frame) and the path
        times the move starts and ends at; None in a pause, a figure-8, a
        turn on the spot or the intro. A walker who knows the path sees the
        stop coming. (The person asks at every step: segments are found by
        bisection in a table made once.)"""
        if t < self.intro_duration:
            return None
        t -= self.intro_duration
        laps = 0.0
        if self.loop:
            laps, t = divmod(t, self.period)
        ends, stops = self._stop_table
        i = bisect.bisect_left(ends, t)
        if i >= len(stops) or stops[i] is None:
            return None
        x, y, ux, uy, t0, t1 = stops[i]
        if laps and self._lap_delta is not None:
            x, y = x + laps * self._lap_delta[0], y + laps * self._lap_delta[1]
        begun = self.intro_duration + laps * self.period
        return x, y, ux, uy, begun + t0, begun + t1

    @cached_property
    def _stop_table(self) -> tuple[list[float], list[tuple[float, ...] | None]]:
        """Each segment's end time (from the first segment's start) and, for
        a straight move that ends in a pause or the path's end, its stop."""
        ends, stops, begun = [], [], 0.0
        segs = self._segments
        for i, seg in enumerate(segs):
            after = segs[i + 1] if i + 1 < len(segs) else (segs[0] if self.loop else None)
            stop = None
            if isinstance(seg, _Move) and (after is None or isinstance(after, _Pause)):
                dx, dy = seg._delta[0], seg._delta[1]
                n = math.hypot(dx, dy)
                if n >= 1e-9:
                    x, y, _yaw = seg.pose3(1.0)
                    stop = (x, y, dx / n, dy / n, begun, begun + seg.duration)
            begun += seg.duration
            ends.append(begun)
            stops.append(stop)
        return ends, stops

    def intent(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Pose, velocity and acceleration by central differences of the pose."""
        return tuple(np.array(v) for v in self.intent3(t))

    def intent3(self, t: float) -> tuple[tuple[float, float, float], ...]:
        """``intent`` as three triples of floats (the person's step, at the sensor rate)."""
        h = FD_STEP_S
        (p0, p1, p2), (m0, m1, m2), (q0, q1, q2) = self.pose3(t), self.pose3(t - h), self.pose3(t + h)
        h2, hh = 2 * h, h * h
        return ((p0, p1, p2), ((q0 - m0) / h2, (q1 - m1) / h2, (q2 - m2) / h2),
                ((q0 - 2 * p0 + m0) / hh, (q1 - 2 * p1 + m1) / hh, (q2 - 2 * p2 + m2) / hh))


def builtin_paths() -> list[str]:
    folder = resources.files("wander.sensor_bridge") / "paths"
    return sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".json"))


def load_path_spec(name_or_file: str) -> dict:
    """A built-in path by name, or a JSON file by its path."""
    candidate = FsPath(name_or_file)
    if candidate.suffix == ".json" or candidate.is_file():
        return json.loads(candidate.read_text())
    folder = resources.files("wander.sensor_bridge") / "paths"
    res = folder / f"{name_or_file}.json"
    if not res.is_file():
        raise ValueError(f"unknown path {name_or_file!r}; built-in paths: {', '.join(builtin_paths())}")
    return json.loads(res.read_text())
