"""Configuration of the base bridge and of its mock driver (the simulated base)."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from wander.config.section import Section, fitted


# Simulated failures of the base (issue 29): its controller ignores zero
# commands, or sticks to the velocity it had, or its drives fault and it
# coasts; its odometry stops, jumps 0.5 m, runs its stamps back, or comes at
# 10 Hz instead of the base's rate.
BaseFault = Literal["none", "ignores_zero", "keeps_last", "coasts", "odometry_freezes", "odometry_jumps",
                    "odometry_backwards", "odometry_10hz"]


class BaseModelConfig(Section):
    # SUMMIT-XL STEEL-like: velocity tracking with a ~50 ms first-order lag.
    lag_s: float = Field(0.05, gt=0.0, le=1.0, description="s; the time constant of each stage of the base's "
                                                         "velocity loop")
    loop_order: Literal[1, 2] = Field(1, description="1: a first-order lag; 2: two in series (a critically damped "
                                                     "second-order velocity loop)")
    roller_ripple: float = Field(
        0.0, ge=0.0, le=0.1,
        description="the chassis' speed dip at each roller pass of its mecanum wheels, as a fraction of the speed",
        json_schema_extra=fitted(0.0, 0.03, "a mecanum wheel's speed dip at a roller pass: a few per cent of the "
                                            "speed (our statement, not a measurement)"))
    odom_speed_noise_m_s: float = Field(
        5e-5 / 3, ge=0.0, le=1e-3,  # far below the standstill check's still_xy and its velocity-step bound
        description="the odometry's measured speed: the standard deviation of its noise per reading (m/s), the "
                    "accelerations then the differences of consecutive readings (what the ROS 2 driver reports); "
                    "the chassis itself moves as commanded",
        json_schema_extra=fitted(0.0, 5e-5, "wheel encoders quantize the speed: a count of a few tenths of a "
                                            "micrometre of travel in a 10 ms reading (the ROS 2 base's 100 Hz) is "
                                            "tens of micrometres per second (our statement, not a measurement)"))
    seed: int = Field(0, description="the odometry noise's seed")
    roller_passes_per_m: float = Field(12.0, gt=0.0, le=100.0,
                                       description="roller passes per metre travelled: rollers per wheel over the "
                                                   "wheel's circumference")
    a_xy_max: float = Field(2.0, gt=0.0, le=10.0)
    alpha_max: float = Field(4.0, gt=0.0, le=20.0)
    v_xy_max: float = Field(3.0, gt=0.0, le=10.0, description="hardware speed; faster commands are invalid")
    w_max: float = Field(3.0, gt=0.0, le=10.0)
    # The base's own hard stop (BaseDriver.hard_stop): brakes that act
    # whatever its velocity controller does, faster than the bridge's ramp.
    brake_xy: float = Field(2.5, gt=0.0, le=20.0, description="m/s^2; the simulated base's braking on a hard stop")
    brake_w: float = Field(5.0, gt=0.0, le=40.0, description="rad/s^2; the same for the yaw rate")
    fault: BaseFault = Field("none", description="a simulated failure of the base, for the fault bench and tests "
                                                 "(src/wander/base_bridge/base_faults.py)")
    fault_after_s: float = Field(3.0, ge=0.0, le=3600.0,
                                 description="s of commanded motion before the fault begins")
    coast_decel: float = Field(0.1, gt=0.0, le=5.0,
                               description="m/s^2, rad/s^2; how a coasting base (fault coasts) slows by friction alone")


class Ros2Config(Section):
    """A ROS 2 base through Zenoh. Defaults: Robotnik SUMMIT-XL STEEL, ROS 2 stack."""

    mapping: Literal["bridge", "rmw_zenoh"] = Field("bridge", description="zenoh-bridge-ros2dds or rmw_zenoh keys")
    distro: Literal["humble", "jazzy", "kilted", "rolling"] = Field(
        "jazzy", description="the robot's ROS 2 distribution (rmw_zenoh: Humble keys carry no type hash)")
    domain_id: int = Field(0, ge=0, le=232)
    cmd_topic: str = "robot/robotnik_base_controller/cmd_vel"
    odom_topic: str = "robot/robotnik_base_controller/odom"
    rate_hz: float = Field(100.0, ge=10.0, le=1000.0, description="commands are decimated to the base's rate")
    hard_stop_topic: str | None = Field(
        "robot/wander/hard_stop",
        description="std_msgs/Bool the base bridge publishes true on when a standstill check fails (and false on "
                    "its release), for the integrator to wire to the drives' stop; None: no hard-stop output")


class StandstillConfig(Section):
    """What the base bridge checks of the base's odometry: that a stop is
    obeyed, that a stopped base stays put, and that the odometry is fresh,
    possible and follows the command (src/wander/base_bridge/standstill.py).
    The stop profile itself is the bridge's own ramp (accel_xy_max,
    accel_w_max): these are the tolerances around it."""

    still_xy: float = Field(0.02, gt=0.0, le=0.5,
                            description="m/s; slower than this the base counts as standing (odometry noise is below)")
    still_w: float = Field(0.05, gt=0.0, le=1.0, description="rad/s; the same for the yaw rate")
    lag_s: float = Field(0.15, ge=0.0, le=2.0,
                         description="s; how far the measured speed may trail the ramp (the base's own velocity "
                                     "loop and the odometry's delay); the allowed excess is the ramp's rate times it")
    stop_margin_s: float = Field(0.3, ge=0.0, le=5.0,
                                 description="s; beyond the ramp's time to zero (and lag_s) before standstill is due")
    drift_xy_m: float = Field(0.02, gt=0.0, le=1.0,
                              description="m; a stopped base further than this from where it stopped has moved")
    drift_yaw_rad: float = Field(0.035, gt=0.0, le=1.0, description="rad (2 degrees); the same for the heading")
    max_odom_age_ms: float = Field(80.0, ge=5.0, le=2000.0,
                                   description="ms; while the base moves or is commanded to, odometry older than "
                                               "this is stale (200 Hz odometry comes every 5 ms)")
    follow_xy: float = Field(0.15, gt=0.0, le=2.0,
                             description="m/s; a moving base further than this from the command is not following it")
    follow_w: float = Field(0.3, gt=0.0, le=5.0, description="rad/s; the same for the yaw rate")
    follow_s: float = Field(0.5, gt=0.0, le=10.0, description="s; for longer than this")
    jump_margin_m: float = Field(0.05, ge=0.0, le=1.0,
                                 description="m; a pose step beyond the base's top speed times the interval plus "
                                             "this is impossible")
    jump_margin_rad: float = Field(0.05, ge=0.0, le=1.0,
                                   description="rad; the same for the heading, beyond the top yaw rate")
    accel_margin: float = Field(2.0, ge=1.0, le=20.0,
                                description="a velocity step beyond the base's hardware acceleration (model) times "
                                            "the interval, times this, plus still_xy, is impossible")
    release_rest_s: float = Field(1.0, ge=0.0, le=60.0,
                                  description="s; the base at standstill for this long before a standstill fault "
                                              "may be released")


class BaseBridgeConfig(Section):
    driver: Literal["mock", "ros2"] = Field("mock", description="mock: the simulated base; ros2: a ROS 2 base")
    ros2: Ros2Config = Field(default_factory=Ros2Config)
    rate_hz: float = Field(200.0, ge=100.0, le=2000.0, description="base step and odometry rate")
    # 80 ms, so that the ramp has begun by 100 ms after the last command, jitter included
    cmd_timeout_ms: float = Field(80.0, ge=10.0, le=2000.0)
    # The base bridge's own acceleration limit, applied in its own (wall-clock)
    # time: commands are followed and silence ramps to zero no faster, whatever
    # the controller sends (a backlog, a burst, a frozen controller resuming).
    accel_xy_max: float = Field(1.0, gt=0.0, le=10.0, description="m/s^2; no higher than admittance.limits.a_xy_max")
    accel_w_max: float = Field(2.0, gt=0.0, le=20.0, description="rad/s^2; no higher than admittance.limits.alpha_max")
    max_cmd_age_ms: float = Field(80.0, ge=1.0, le=1000.0, description="older commands are dropped (stale)")
    max_clock_skew_s: float = Field(0.05, gt=0.0, le=60.0, description="commands stamped further ahead are invalid")
    max_stamp_jump_ms: float = Field(
        120.0, ge=1.0, le=10_000.0,
        description="a stamp may run ahead of the last one by the receiver's elapsed time plus this (above the "
                    "age bound)")
    model: BaseModelConfig = Field(default_factory=BaseModelConfig)
    standstill: StandstillConfig = Field(default_factory=StandstillConfig)
    latency_log: str | None = Field(None, description="write command latencies here at exit (benchmarks)")
