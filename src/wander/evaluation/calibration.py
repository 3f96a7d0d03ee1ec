"""The person, sensor and base the study's subjects walk with, and the live
stack's simulated ones: the same models with the same values (issue 31).
The values are the configuration's defaults (``PersonConfig``,
``BaseModelConfig``); the free ones among them were fitted to Section V by
``wander study --calibrate`` (``wander.evaluation.study_calibration``,
``docs/study/calibration.md``), within the ranges stated here.

What decides the relations between LT1, LT2 and Table II's sets:

* E_L is the force per metre walked. On steady segments it is mostly the
  damping along the motion, eta D v (eq. 4); starts, stops and turns add the
  virtual mass's M a. A walker does not keep the path's pace whatever the
  robot takes: against a robot that needs more than a comfortable push the
  person slows (``comfortable_push_n``), so LT1's heavy damping (D = 120)
  costs less per metre than eta D v at the path's pace says, and E_L orders
  Table II < LT2 < LT1 by the paper's sizes rather than by D's.
* A walker plans with what they have felt of the support (an internal
  model, ``wander.sensor_bridge.felt``): into a stop, they let a support
  that rolls on for seconds (M / (eta D) of a heavy, lightly damped set) roll
  there on its own damping instead of braking it along the path's ramp
  (``roll_out``), so the force spent per metre falls with the set's mass, as
  in Section V's means; and a push sideways is felt as the harder one
  (``lateral_push_ratio``), so a heavily damped set slows the side-steps too.
* The gait pushes on the interface whatever the robot's parameters, sideways
  at the stride frequency (``sway_force_n``) and fore-aft at the step
  frequency (``step_force_n``): a force that does not vanish with D.
* J_mean has sources of opposite trend: the sensor's noise, passed to the
  base as noise / M (LT1's M = 10 the jerkiest); the start and stop
  transients, which ring longer with low D; the gait, filtered by the
  robot's impedance D + i w M (high M the smoothest); the rollers' ripple
  (``roller_ripple``), the same for every set at the same speed.
* J_mean is computed from the base's odometry, and odometry is measured: its
  speed carries the encoders' noise (``odom_speed_noise_m_s``), and its
  accelerations are the differences of consecutive readings, as the ROS 2
  driver's. Differentiated once more for the jerk, that noise is a floor
  every condition shares (about 0.5 m/s^3 at 100 Hz), which the study's
  person does not feel (its tuning trials measure the chassis' own motion),
  nor the live simulated subject (``comfort.FELT_BELOW_HZ``).
* The sensor's noise is stated per sample at the live rate (1 kHz); a study
  that simulates at ``rate_hz`` samples the same sensor averaged over
  1 kHz / rate_hz readings, so its per-sample noise is sqrt(rate_hz / 1 kHz)
  as large.
"""

from __future__ import annotations

import math

from wander.config import WanderConfig
from wander.config.base_bridge import BaseModelConfig
from wander.config.sensor_bridge import PersonConfig

LIVE_SENSOR_RATE_HZ = 1000.0

# The free parameters ``wander study --calibrate`` fits: the configuration's
# fields marked ``fitted`` (``wander.config.section.fitted``), each with the
# range stated there as plausible and why; (section, field) by name.
_SECTIONS = {"person": PersonConfig, "base": BaseModelConfig}
WHERE: dict[str, tuple[str, str]] = {
    name: (part, name) for part, model in _SECTIONS.items() for name, f in model.model_fields.items()
    if isinstance(f.json_schema_extra, dict) and "fitted" in f.json_schema_extra}
PLAUSIBLE: dict[str, tuple[float, float, str]] = {
    name: (*_SECTIONS[part].model_fields[name].json_schema_extra["fitted"]["plausible"],
           _SECTIONS[part].model_fields[name].json_schema_extra["fitted"]["why"])
    for name, (part, _field) in WHERE.items()}
# The fitted values: the configuration's defaults, which the live stack uses too.
CALIBRATED: dict[str, float] = {name: float(_SECTIONS[part].model_fields[name].default)
                                for name, (part, _field) in WHERE.items()}


# The model before issue 31: no gait push, no rollers, a walker who keeps the
# path's pace whatever the push (0: off). For the calibration's "before" column.
BEFORE: dict[str, float] = {"sway_force_n": 0.0, "step_force_n": 0.0, "comfortable_push_n": 0.0, "roller_ripple": 0.0,
                             "roll_out": 0.0, "lateral_push_ratio": 1.0,
                             "odom_speed_noise_m_s": 0.0}


def apply_physics(cfg: WanderConfig, values: dict[str, float], strict: bool = True) -> None:
    """Set the free parameters ``values`` in ``cfg`` (in place); ``strict``:
    within their plausible ranges."""
    for name, value in values.items():
        if name not in PLAUSIBLE:
            raise ValueError(f"{name} is not a calibrated parameter (one of {', '.join(PLAUSIBLE)})")
        lo, hi, _why = PLAUSIBLE[name]
        if strict and not lo <= value <= hi:
            raise ValueError(f"{name} = {value:g} is outside its plausible range {lo:g} - {hi:g}")
        part, field = WHERE[name]
        setattr(cfg.sensor_bridge.person if part == "person" else cfg.base_bridge.model, field, float(value))


def calibrate(cfg: WanderConfig, rate_hz: float, gait_scale: float = 1.0, noise_scale: float | None = None,
              physics: dict[str, float] | None = None) -> None:
    """The study's sensor at the study's rate, in ``cfg`` (in place); and,
    for the calibration's candidates and the sensitivity sweep, other values
    of the free parameters (``physics``) or of the gait's amplitude."""
    if physics is not None:
        apply_physics(cfg, physics, strict=physics != BEFORE)
    person = cfg.sensor_bridge.person
    person.gait_fore_aft_m *= gait_scale
    person.gait_lateral_m *= gait_scale
    sensor = cfg.sensor_bridge.sensor
    k = math.sqrt(min(rate_hz, LIVE_SENSOR_RATE_HZ) / LIVE_SENSOR_RATE_HZ) if noise_scale is None else noise_scale
    sensor.noise_n = tuple(k * v for v in sensor.noise_n)
    sensor.noise_nm = tuple(k * v for v in sensor.noise_nm)
