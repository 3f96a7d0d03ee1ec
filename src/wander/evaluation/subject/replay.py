"""Table II replayed: a simulated subject whose hidden preference has its
optimum at the (M, D) that subject chose in the paper (Table II).

The subject still feels what the trials measure: its cost of a set keeps
the effort and jerk terms of ``comfort.py`` and adds a personal term,

    cost(M, D) = E / E_REF + W_SMOOTH J / J_REF                      (measured)
                 + W_PERSONAL [((M - M*) / M_SCALE)^2 + ((D - D*) / D_SCALE)^2]
                 - g . (x - x*)                                       (personal)

where x* = (M*, D*) is Table II's set and g is the gradient at x* of the
measured terms, taken from a grid of simulated trials over the box
(``MeasuredSurface``). The tilt -g cancels the measured terms' slope at x*,
so the total's slope is zero there and its curvature is the personal
term's (plus the measured terms' own, small by comparison): the argmin of
the total over the box is x*. ``check`` verifies that on a fine grid of
the measured surface and says by how much it misses, in box units.

Answers: "the same" (0) below SAME_BELOW of the mean cost; otherwise the
cheaper set, except that a close call (the costs within CLOSE_CALL of
their mean) is answered wrongly with probability ``error_rate``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from wander.evaluation.subject.comfort import ANSWER_SEED, E_REF, J_REF, SAME_BELOW, W_SMOOTH
from wander.params import D_RANGE, M_RANGE

# 1.0 left 5 of the 12 argmins off Table II (by up to 30 % of the box) on the measured
# grids of the committed study (docs/study): near the box's edges the measured terms
# curve more than a weak personal term does; 4.0 puts all 12 within 0.3 % on the same grids.
W_PERSONAL = 4.0
M_SCALE = 30.0  # kg
D_SCALE = 60.0  # N s/m
CLOSE_CALL = 0.10  # costs within 10 % of their mean: a close call
BOX = np.array([[M_RANGE.lo, M_RANGE.hi], [D_RANGE.lo, D_RANGE.hi]])
BOX_WIDTH = BOX[:, 1] - BOX[:, 0]
CHECK_TOLERANCE = 0.02  # the argmin within 2 % of the box (normalized distance)


def box_distance(a, b) -> float:
    """Distance between two (M, D) sets in box units: each axis divided by its range."""
    return float(np.hypot(*((np.asarray(a, dtype=float) - np.asarray(b, dtype=float)) / BOX_WIDTH)))


def measured_terms(effort_n, jerk):
    return np.asarray(effort_n) / E_REF + W_SMOOTH * np.asarray(jerk) / J_REF


@dataclass
class MeasuredSurface:
    """Effort and jerk of simulated trials on a grid of (M, D), interpolated
    between the nodes (cubic, as the quantities are smooth in M and D)."""

    m: np.ndarray  # (nm,)
    d: np.ndarray  # (nd,)
    effort: np.ndarray  # (nm, nd) [N]
    jerk: np.ndarray  # (nm, nd) [m/s^3]

    def __post_init__(self) -> None:
        from scipy.interpolate import RegularGridInterpolator

        self.m, self.d = np.asarray(self.m, dtype=float), np.asarray(self.d, dtype=float)
        values = measured_terms(np.asarray(self.effort, dtype=float), np.asarray(self.jerk, dtype=float))
        method = "cubic" if min(len(self.m), len(self.d)) >= 4 else "linear"
        self._f = RegularGridInterpolator((self.m, self.d), values, method=method)

    def terms(self, m, d) -> np.ndarray:
        """E / E_REF + W_SMOOTH J / J_REF at (m, d) (arrays broadcast)."""
        m, d = np.broadcast_arrays(np.asarray(m, dtype=float), np.asarray(d, dtype=float))
        pts = np.stack([np.clip(m, self.m[0], self.m[-1]), np.clip(d, self.d[0], self.d[-1])], axis=-1)
        return self._f(pts.reshape(-1, 2)).reshape(m.shape)

    def gradient(self, m: float, d: float) -> np.ndarray:
        """Slope of the measured terms at (m, d) by central differences,
        one-sided at the box's edges (the set may lie on them)."""
        out = []
        for axis, h in ((0, 1e-3 * BOX_WIDTH[0]), (1, 1e-3 * BOX_WIDTH[1])):
            lo, hi = np.array([m, d], dtype=float), np.array([m, d], dtype=float)
            lo[axis] = max(lo[axis] - h, BOX[axis, 0])
            hi[axis] = min(hi[axis] + h, BOX[axis, 1])
            out.append(float((self.terms(*hi) - self.terms(*lo)) / (hi[axis] - lo[axis])))
        return np.array(out)

    def as_dict(self) -> dict:
        return {"M": self.m.tolist(), "D": self.d.tolist(), "effort_n": np.asarray(self.effort).tolist(),
                "jerk": np.asarray(self.jerk).tolist()}


class ReplayPreference:
    """The hidden preference of one replayed subject (module docstring)."""

    def __init__(self, target: tuple[float, float], surface: MeasuredSurface, error_rate: float = 0.1,
                 seed: int = 0):
        if not 0.0 <= error_rate <= 0.5:
            raise ValueError(f"error_rate must be in [0, 0.5], not {error_rate}")
        self.target = np.asarray(target, dtype=float)
        self.surface = surface
        self.error_rate = float(error_rate)
        self.tilt = -surface.gradient(*self.target)
        self.rng = np.random.default_rng(ANSWER_SEED + seed)
        self.wrong_answers = 0
        self.close_calls = 0

    @property
    def m_pref(self) -> float:
        return float(self.target[0])

    @property
    def d_pref(self) -> float:
        return float(self.target[1])

    def personal(self, m, d):
        dm, dd = np.asarray(m) - self.target[0], np.asarray(d) - self.target[1]
        return W_PERSONAL * ((dm / M_SCALE) ** 2 + (dd / D_SCALE) ** 2) + self.tilt[0] * dm + self.tilt[1] * dd

    def cost(self, effort_n: float, jerk: float, m: float, d: float) -> float:
        return float(measured_terms(effort_n, jerk) + self.personal(m, d))

    def surface_cost(self, m, d):
        """The total cost with the measured terms from the grid of trials."""
        return self.surface.terms(m, d) + self.personal(m, d)

    def compare(self, cost_b: float, cost_a: float) -> int:
        """pi(B, A): -1 B preferred, 0 the same, +1 A preferred."""
        mean = max(0.5 * (abs(cost_a) + abs(cost_b)), 1e-9)
        diff = cost_b - cost_a
        if abs(diff) < SAME_BELOW * mean:
            return 0
        answer = -1 if diff < 0 else 1
        if abs(diff) < CLOSE_CALL * mean:
            self.close_calls += 1
            if self.rng.random() < self.error_rate:
                self.wrong_answers += 1
                return -answer
        return answer

    def check(self, step_frac: float = 0.005) -> dict:
        """The argmin of the total cost over the box on a grid of ``step_frac``
        of each range (the measured terms interpolated from the trials), its
        distance from Table II's set in box units, and whether it is within
        CHECK_TOLERANCE."""
        n = int(round(1.0 / step_frac)) + 1
        mm, dd = np.meshgrid(np.linspace(*BOX[0], n), np.linspace(*BOX[1], n), indexing="ij")
        total = self.surface_cost(mm, dd)
        i, j = np.unravel_index(int(np.argmin(total)), total.shape)
        argmin = (float(mm[i, j]), float(dd[i, j]))
        error = box_distance(argmin, self.target)
        return {"target": self.target.tolist(), "argmin": list(argmin), "error_box": error,
                "ok": bool(error <= CHECK_TOLERANCE), "grid_step_box": step_frac,
                "cost_at_target": float(self.surface_cost(*self.target)), "cost_min": float(total[i, j])}
