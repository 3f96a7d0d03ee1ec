"""The hidden comfort model of a simulated subject: what makes them prefer
one set of admittance parameters to another.

A trial yields two measurements from the live streams:

* effort E: the mean planar force the person exerts on the robot [N];
* smoothness J: the mean jerk magnitude of the base, sqrt(Jx^2 + Jy^2), from
  its acceleration samples [m/s^3] (the paper's J_mean); read off the
  odometry (the live subject), of the accelerations below FELT_BELOW_HZ.

The subject's cost of a set (M, D) trades the two off and adds a personal
preference that depends on body mass (the paper found r = 0.59 between
weight and optimal mass):

    cost = E / E_REF + W_SMOOTH J / J_REF
           + W_PERSONAL [((M - M_pref) / 30)^2 + ((D - D_pref) / 60)^2]
    M_pref = clip(0.95 body_mass + 8 n1, 10, 100),  D_pref = 40 + 60 u

with n1 ~ N(0, 1) and u ~ U(0, 1) drawn once per subject from its seed.
Comparing B with A, the subject answers "the same" (0) when the costs differ
by less than SAME_BELOW of their mean, and otherwise names the cheaper one,
wrongly with probability 0.5 exp(-|diff| / (FLIP_SCALE mean)): close calls
are noisy, clear ones are not. The NASA-TLX of issue 4 is filled from the
same terms.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from wander.evaluation.metrics import mean_jerk
from wander.params import M_RANGE
E_REF = 20.0  # N
J_REF = 2.0  # m/s^3
W_SMOOTH = 0.5
W_PERSONAL = 1.0
SAME_BELOW = 0.02
FLIP_SCALE = 0.10
# The live subject reads the base's accelerations off its odometry, which are
# differences of measured speeds (``odom_speed_noise_m_s``). Differentiated
# once more, the readings' noise is a jerk floor of about 2 m/s^3 at the
# simulated base's 200 Hz: three to six times the chassis' own jerk in a
# tuning trial (0.3-0.8 m/s^3), the same for every set, and nothing a person
# strapped to the chassis feels. Judged on it, the subject's jerk term is flat
# and out of order: on one tuning lap of a 70 kg person (the loop in-process
# at 200 Hz), (70, 40) read 2.17 and (33, 72.6) 2.15, where the chassis moved
# at 0.47 and 0.69. So the live subject judges the jerk of the accelerations
# below FELT_BELOW_HZ, where the chassis' motion in these trials is (the gait
# near 2 Hz, the starts and stops); that leaves about 0.01 m/s^3 of the floor
# on a standing base (2.01 unfiltered). The in-process study and
# ``wander bench demo`` measure the chassis itself at 100 Hz, which carries no
# readings' noise, unfiltered: on one tuning lap of a 70 kg person the two
# agree within 0.03 m/s^3 from M = 33 up, and at LT1's M = 10 the chassis'
# jerk above 10 Hz (the sensor's noise through a light set) is felt by the
# study's subject and not by the live one (0.81 against 0.54 m/s^3).
FELT_BELOW_HZ = 10.0
# A subject's wrong answers are drawn from its seed plus this (apart from its preferences' 7919).
ANSWER_SEED = 104729


@dataclass
class ComfortModel:
    body_mass_kg: float
    seed: int = 0

    def __post_init__(self) -> None:
        rng = np.random.default_rng(7919 + self.seed)
        self.m_pref = float(np.clip(0.95 * self.body_mass_kg + 8.0 * rng.standard_normal(), *M_RANGE))
        self.d_pref = float(40.0 + 60.0 * rng.random())
        self.rng = np.random.default_rng(ANSWER_SEED + self.seed)

    def personal(self, m, d):
        """The personal term's bracket at (m, d) (arrays broadcast)."""
        return ((m - self.m_pref) / 30.0) ** 2 + ((d - self.d_pref) / 60.0) ** 2

    def cost(self, effort_n: float, jerk: float, m: float, d: float) -> float:
        return effort_n / E_REF + W_SMOOTH * jerk / J_REF + W_PERSONAL * self.personal(m, d)

    def compare(self, cost_b: float, cost_a: float, draw: float | None = None) -> int:
        """pi(B, A): -1 B preferred, 0 the same, +1 A preferred. ``draw``: the
        uniform number that decides a flip; None takes the model's next one
        (the study's and the benchmarks' sequence)."""
        mean = max(0.5 * (cost_a + cost_b), 1e-9)
        diff = cost_b - cost_a
        if abs(diff) < SAME_BELOW * mean:
            return 0
        answer = -1 if diff < 0 else 1
        if (self.rng.random() if draw is None else draw) < 0.5 * math.exp(-abs(diff) / (FLIP_SCALE * mean)):
            answer = -answer
        return answer

    def flip_draw(self, comparison: int) -> float:
        """The flip's uniform number for one comparison of a session, from
        the seed and the comparison's number alone: a subject restarted in the
        middle of a session answers as it would have (a draw from the running
        sequence would start again from its seed)."""
        return float(np.random.default_rng((ANSWER_SEED + self.seed, comparison)).random())


def trial_measurements(force_xy: np.ndarray, acc_t: np.ndarray, acc_xy: np.ndarray,
                       felt_below_hz: float | None = None) -> tuple[float, float]:
    """(E, J) from a trial's tared planar forces (N x 2) and the base's
    acceleration samples (K x 2) at their stamps (K); J is the paper's
    J_mean (``wander.evaluation.metrics.mean_jerk``) of the accelerations
    below ``felt_below_hz`` (None: as they are), 0 with no samples."""
    effort = float(np.mean(np.hypot(force_xy[:, 0], force_xy[:, 1]))) if len(force_xy) else 0.0
    return effort, mean_jerk(acc_t, acc_xy, felt_below_hz) or 0.0
