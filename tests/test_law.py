"""Paper eqs. 1-5 and their exact discretization."""

import itertools
import math

import numpy as np
import pytest
from scipy.linalg import expm

from wander.admittance.law import Gains, direction_projection, steady_velocity, variable_damping, zoh_step


def table1(M, D, eta=0.7):
    return Gains(M=M, D=D, Jz=0.33 * M, Dz=0.33 * D, eta=eta)


def simulate(gains, t_ext, dt, n):
    v = np.zeros(3)
    out = []
    for _ in range(n):
        v = np.array(zoh_step(gains, v, t_ext, dt))
        out.append(v)
    return np.array(out)


@pytest.mark.parametrize("M,D", [(10, 40), (33, 72.6), (100, 200), (10, 200)])
@pytest.mark.parametrize("dt", [1e-4, 1e-3, 2e-2])
def test_step_response_matches_first_order_solution_along_force(M, D, dt):
    g = table1(M, D)
    F = 12.0
    direction = np.array([0.6, 0.8, 0.0])
    n = int(round(3.0 / dt))
    v = simulate(g, F * direction, dt, n)
    t = dt * np.arange(1, n + 1)
    analytic = F / (g.eta * D) * (1.0 - np.exp(-g.eta * D * t / M))
    along = v @ direction
    assert np.max(np.abs(along - analytic) / np.maximum(analytic, 1e-12)) <= 1e-6
    # no motion across the push
    assert np.max(np.abs(v[:, 0] * 0.8 - v[:, 1] * 0.6)) < 1e-9
    assert abs(steady_velocity(g, F * direction) @ direction - F / (g.eta * D)) < 1e-12


@pytest.mark.parametrize("dt", [1e-4, 1e-3, 2e-2])
def test_rotational_step_response(dt):
    g = table1(50, 100)
    tau = 3.0
    n = int(round(4.0 / dt))
    w = simulate(g, np.array([0.0, 0.0, tau]), dt, n)[:, 2]
    t = dt * np.arange(1, n + 1)
    analytic = tau / (g.eta * g.Dz) * (1.0 - np.exp(-g.eta * g.Dz * t / g.Jz))
    assert np.max(np.abs(w - analytic) / analytic) <= 1e-6


@pytest.mark.parametrize("g,t_ext,v0,dt", [
    (Gains(M=20, D=150, Jz=4, Dz=60, eta=0.4), [5.0, -3.0, 2.0], [0.1, 0.2, -0.3], 0.013),
    (Gains(M=90, D=45, Jz=2, Dz=80, eta=0.7), [-1.0, 30.0, -4.0], [0.5, -0.2, 0.3], 0.001),
    (Gains(M=10, D=200, Jz=30, Dz=10, eta=0.1), [0.0, 0.0, 7.0], [0.0, 0.4, 0.0], 0.02),
    (Gains(M=33, D=72.6, Jz=10.9, Dz=24.0, eta=0.7), [0.0, 0.0, 0.0], [0.3, 0.1, -0.2], 0.005),
    (Gains(M=50, D=100, Jz=5, Dz=50, eta=1.0), [3.0, 4.0, 0.5], [0.0, 0.0, 0.0], 0.1),
])
def test_zoh_equals_matrix_exponential(g, t_ext, v0, dt):
    # ratios unlike Table I, so the along-push and yaw modes couple
    t_ext, v0 = np.array(t_ext), np.array(v0)
    a = -np.diag(1 / g.mass) @ variable_damping(g, t_ext)
    b = np.diag(1 / g.mass)
    aug = np.zeros((6, 6))
    aug[:3, :3], aug[:3, 3:] = a, b
    e = expm(aug * dt)
    expected = e[:3, :3] @ v0 + e[:3, 3:] @ t_ext
    assert np.allclose(zoh_step(g, v0, t_ext, dt), expected, rtol=1e-10, atol=1e-12)


def test_damping_is_reduced_only_along_the_push():
    g = table1(30, 100, eta=0.7)
    t_ext = np.array([3.0, 4.0, 0.0])
    p = direction_projection(t_ext)
    assert np.allclose(p @ p, p) and np.isclose(np.trace(p), 1.0)
    d_star = variable_damping(g, t_ext)
    rho = t_ext / 5.0
    perp = np.array([-0.8, 0.6, 0.0])
    assert np.isclose(rho @ d_star @ rho, 0.7 * 100)
    assert np.isclose(perp @ d_star @ perp, 100)
    # a zero input has no direction: D* = D_adm, no division by zero
    assert np.allclose(variable_damping(g, np.zeros(3)), np.diag(g.damping))


M_CORNERS = (10.0, 100.0)
D_CORNERS = (40.0, 200.0)


@pytest.mark.parametrize("M,D", list(itertools.product(M_CORNERS, D_CORNERS)))
@pytest.mark.parametrize("dt", [1e-4, 1e-3, 5e-3, 2e-2])
def test_bounded_and_overshoot_free_at_every_corner(M, D, dt):
    g = table1(M, D)
    rng = np.random.default_rng(1)
    for _ in range(5):
        t_ext = rng.normal(size=3) * np.array([40, 40, 8])
        v = simulate(g, t_ext, dt, int(round(2.0 * M / D * 10 / dt / 10)) + 50)
        target = steady_velocity(g, t_ext)
        # Every component moves monotonically towards its steady value: the
        # response neither overshoots nor rings.
        for i in range(3):
            seq = np.concatenate([[0.0], v[:, i]])
            diffs = np.diff(seq) * np.sign(target[i])
            assert np.all(diffs >= -1e-12)
            assert np.all(np.abs(v[:, i]) <= abs(target[i]) + 1e-9)


def test_explicit_euler_would_diverge_where_zoh_does_not():
    # The reason for the exact discretization: at dt > 2 M / (eta D) Euler is unstable.
    g = table1(10, 200)
    dt = 0.2
    t_ext = np.array([10.0, 0.0, 0.0])
    v_euler = 0.0
    for _ in range(50):
        v_euler += dt * (t_ext[0] - g.eta * g.D * v_euler) / g.M
    assert abs(v_euler) > 1e3
    v = simulate(g, t_ext, dt, 50)
    assert math.isclose(v[-1, 0], 10.0 / (0.7 * 200), rel_tol=1e-9)
