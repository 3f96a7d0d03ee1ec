"""Configuration of the base bridge and of its mock driver (the simulated base)."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from wander.config.section import Section



class BaseModelConfig(Section):
    # SUMMIT-XL STEEL-like: velocity tracking with a ~50 ms first-order lag.
    lag_s: float = Field(0.05, gt=0.0, le=1.0)
    a_xy_max: float = Field(2.0, gt=0.0, le=10.0)
    alpha_max: float = Field(4.0, gt=0.0, le=20.0)
    v_xy_max: float = Field(3.0, gt=0.0, le=10.0, description="hardware speed; faster commands are invalid")
    w_max: float = Field(3.0, gt=0.0, le=10.0)


class Ros2Config(Section):
    """A ROS 2 base through Zenoh. Defaults: Robotnik SUMMIT-XL STEEL, ROS 2 stack."""

    mapping: Literal["bridge", "rmw_zenoh"] = Field("bridge", description="zenoh-bridge-ros2dds or rmw_zenoh keys")
    distro: Literal["humble", "jazzy", "kilted", "rolling"] = Field(
        "jazzy", description="the robot's ROS 2 distribution (rmw_zenoh: Humble keys carry no type hash)")
    domain_id: int = Field(0, ge=0, le=232)
    cmd_topic: str = "robot/robotnik_base_controller/cmd_vel"
    odom_topic: str = "robot/robotnik_base_controller/odom"
    rate_hz: float = Field(100.0, ge=10.0, le=1000.0, description="commands are decimated to the base's rate")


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
    latency_log: str | None = Field(None, description="write command latencies here at exit (benchmarks)")
