"""The paper's quantitative metrics (Section IV-B), from arrays, a live
stream's samples or a recording.

    E_L = (integral of |F| ds) / s        linear energy per unit distance [N]
    E_A = (integral of |tau_z| dtheta) / theta    angular energy per unit angle [N m]
    J_mean = mean over samples of sqrt(Jx^2 + Jy^2),  J = d(acceleration)/dt   [m/s^3]

Numerical choices:
- ds and dtheta are the increments of the odometry's position and (unwrapped)
  yaw between consecutive samples; |F| and |tau_z| are interpolated to the
  odometry stamps and integrated by the trapezoid rule. Pauses (ds = 0) add
  nothing to either integral; a trial with no distance (no angle) has no E_L
  (no E_A): None, not a division by zero.
- F is the planar force (Fx, Fy) the person exerts, tau_z the yaw torque,
  after removing the sensor's bias. A recording holds the raw sensor
  samples, so the bias is estimated from the recording itself: the mean wrench
  while the robot stands still at its start (``bias_from_rest``).
- J is the first difference of the base's acceleration samples over their
  stamps' differences. Differentiation amplifies noise, so a zero-phase
  low-pass (``jerk_filter_hz``, 4th-order Butterworth, forward-backward) may
  be applied to the accelerations first; it is off by default.
- Each stream is taken in stamp order, the first sample of each stamp
  (``one_per_stamp``): a recording with two publishers of a key, or a
  replayed stretch, would otherwise differentiate across stamps that go
  back, interpolate the force over unsorted stamps and give the filter a
  rate of zero. On stamps that only increase this changes nothing.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

MIN_DISTANCE_M = 1e-3
MIN_ANGLE_RAD = 1e-3
# The fewest acceleration samples the jerk's low-pass is applied to: the
# forward-backward filter pads 15 samples at each end (three times its five
# coefficients); fewer than twice that are differenced as they are.
FILTER_MIN_SAMPLES = 30


@dataclass
class Metrics:
    E_L: float | None
    E_A: float | None
    J_mean: float | None
    distance_m: float
    angle_rad: float
    duration_s: float
    samples: int

    def as_dict(self) -> dict:
        return asdict(self)


def _trapezoid_weighted(values_at_odom: np.ndarray, increments: np.ndarray) -> float:
    mid = 0.5 * (values_at_odom[1:] + values_at_odom[:-1])
    return float(np.sum(mid * increments))


def one_per_stamp(t: np.ndarray) -> np.ndarray:
    """The indices of samples in stamp order, the first of each stamp, none
    of a stamp that is not a number: the differences, the interpolation and
    the filter's rate (its median step) all need stamps that increase."""
    t = np.asarray(t, dtype=float)
    _, first = np.unique(t, return_index=True)
    return first[np.isfinite(t[first])]


def jerk_magnitudes(t: np.ndarray, acc_xy: np.ndarray, filter_hz: float | None = None) -> np.ndarray:
    t = np.asarray(t, dtype=float)
    keep = one_per_stamp(t)
    return _ordered_jerk(t[keep], np.asarray(acc_xy, dtype=float)[keep], filter_hz)


def _ordered_jerk(t: np.ndarray, acc: np.ndarray, filter_hz: float | None) -> np.ndarray:
    """``jerk_magnitudes`` of samples already one per stamp, in order."""
    if filter_hz is not None and len(t) > FILTER_MIN_SAMPLES:
        from scipy.signal import butter, filtfilt

        fs = 1.0 / float(np.median(np.diff(t)))
        b, a = butter(4, min(filter_hz / (0.5 * fs), 0.99))
        acc = filtfilt(b, a, acc, axis=0)
    jerk = np.diff(acc, axis=0) / np.diff(t)[:, None]  # the steps are > 0: one sample per stamp, in order
    return np.hypot(jerk[:, 0], jerk[:, 1])


def mean_jerk(t: np.ndarray, acc_xy: np.ndarray, filter_hz: float | None = None) -> float | None:
    """J_mean of eq. 13: the mean jerk magnitude over the acceleration
    samples; None where there are fewer than two."""
    return _mean(jerk_magnitudes(t, acc_xy, filter_hz))


def _mean(values: np.ndarray) -> float | None:
    return float(values.mean()) if len(values) else None


def compute(
    wrench_t: np.ndarray,
    force_xy: np.ndarray,
    torque_z: np.ndarray,
    odom_t: np.ndarray,
    pose: np.ndarray,
    acc_xy: np.ndarray,
    jerk_filter_hz: float | None = None,
) -> Metrics:
    """Metrics of one trial. wrench_t (N), force_xy (N x 2), torque_z (N):
    the person's wrench (bias removed); odom_t (K), pose (K x 3: x, y, yaw),
    acc_xy (K x 2): the base."""
    wrench_t, odom_t = np.asarray(wrench_t, dtype=float), np.asarray(odom_t, dtype=float)
    w, o = one_per_stamp(wrench_t), one_per_stamp(odom_t)
    wrench_t, force_xy, torque_z = wrench_t[w], np.asarray(force_xy, dtype=float)[w], np.asarray(torque_z, dtype=float)[w]
    odom_t, pose, acc_xy = odom_t[o], np.asarray(pose, dtype=float)[o], np.asarray(acc_xy, dtype=float)[o]
    f_mag = np.hypot(force_xy[:, 0], force_xy[:, 1])
    f_at = np.interp(odom_t, wrench_t, f_mag)
    tau_at = np.interp(odom_t, wrench_t, np.abs(torque_z))
    ds = np.hypot(np.diff(pose[:, 0]), np.diff(pose[:, 1]))
    dtheta = np.abs(np.diff(np.unwrap(pose[:, 2])))
    s, theta = float(ds.sum()), float(dtheta.sum())
    e_l = _trapezoid_weighted(f_at, ds) / s if s > MIN_DISTANCE_M else None
    e_a = _trapezoid_weighted(tau_at, dtheta) / theta if theta > MIN_ANGLE_RAD else None
    jerk = _ordered_jerk(odom_t, acc_xy, jerk_filter_hz)
    return Metrics(
        E_L=e_l, E_A=e_a, J_mean=_mean(jerk),
        distance_m=s, angle_rad=theta, duration_s=float(odom_t[-1] - odom_t[0]) if len(odom_t) else 0.0,
        samples=len(jerk),
    )


def empty_because(m: Metrics) -> str:
    """Why a metric is empty, in words ("" when none is): what a table says
    beside its dashes."""
    if m.samples == 0 and m.duration_s == 0.0:
        return "too short: under 2 wrench or 3 odometry samples in the span"
    why = []
    if m.E_L is None:
        why.append(f"E_L: no translation (moved {m.distance_m:.3f} m)")
    if m.E_A is None:
        why.append(f"E_A: no rotation (turned {m.angle_rad:.3f} rad)")
    if m.J_mean is None:
        why.append("J_mean: too few odometry samples")
    return "; ".join(why)


def bias_from_rest(wrench_t, wrench6, odom_t, speed, rest_speed: float = 1e-4) -> np.ndarray:
    """The mean raw wrench while the robot stood still at the recording's
    start (before it first moved); zeros if it never stood still."""
    wrench_t, odom_t, speed = np.asarray(wrench_t), np.asarray(odom_t), np.asarray(speed)
    moving = np.nonzero(speed > rest_speed)[0]
    t_move = odom_t[moving[0]] if len(moving) else (odom_t[-1] if len(odom_t) else np.inf)
    still = wrench_t < t_move - 0.2  # leave out the push that started the motion
    if not np.any(still):
        return np.zeros(6)
    return np.asarray(wrench6)[still].mean(axis=0)
