"""The paper's parameter facts, defined once (Fortuna et al., Table I and
Section IV-A, as numbered in the paper's source beside this project).

Everything that needs the (M, D) box, the rotational ratios, eta, or the
two literature conditions of the evaluation imports them from here: the
controller's bounds and defaults, the optimizer's search box, the study,
the protocol console and the benchmarks.
"""

from __future__ import annotations

import itertools
from typing import NamedTuple


class Range(NamedTuple):
    lo: float
    hi: float


class MassDamping(NamedTuple):
    M: float  # translational virtual mass [kg]
    D: float  # translational damping [N s/m]


# Table I: the search box of the preference-based optimization.
M_RANGE = Range(10.0, 100.0)  # kg ("9 % of system mass", empirical)
D_RANGE = Range(40.0, 200.0)  # N s/m (empirical)
MD_BOX: tuple[Range, Range] = (M_RANGE, D_RANGE)

# Table I: what is planned rather than tuned.
JZ_PER_M = 0.33  # Jz = 0.33 M_{x,y} [kg m^2 per kg]
DZ_PER_D = 0.33  # Dz = 0.33 D_{x,y} [N m s/rad per N s/m]
ETA = 0.7  # damping factor along the motion direction (eq. 4)

# Table I: comparisons of one tuning session.
H_MAX = 15

# Section IV-A: the two literature conditions of the evaluation phase.
LT1 = MassDamping(10.0, 120.0)  # a light, damped system
LT2 = MassDamping(33.0, 72.6)  # from Aguirre-Ollinger et al.; also the controller's start-up set
CONDITIONS: dict[str, MassDamping] = {"LT1": LT1, "LT2": LT2}
# The three conditions in every order, cycled over subjects (counterbalanced).
ORDERS: list[tuple[str, ...]] = list(itertools.permutations([*CONDITIONS, "PBO"]))

# Section IV-B: the NASA-TLX subscales, each rated 0-100 after a condition.
TLX = ("mental", "physical", "temporal", "performance", "effort", "frustration")


def planned(m: float, d: float, jz_per_m: float = JZ_PER_M, dz_per_d: float = DZ_PER_D,
            eta: float = ETA) -> tuple[float, float, float]:
    """(Jz, Dz, eta) planned for a translational (M, D): Table I's rule, or
    the controller's configured ratios (the one rule for both)."""
    return jz_per_m * m, dz_per_d * d, eta
