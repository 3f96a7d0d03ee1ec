"""Configuration of the base bridge and of its mock driver (the simulated base)."""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field


class _Section(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)


class BaseModelConfig(_Section):
    # SUMMIT-XL STEEL-like: velocity tracking with a ~50 ms first-order lag.
    lag_s: float = Field(0.05, gt=0.0, le=1.0)
    a_xy_max: float = Field(2.0, gt=0.0, le=10.0)
    alpha_max: float = Field(4.0, gt=0.0, le=20.0)
    v_xy_max: float = Field(3.0, gt=0.0, le=10.0, description="hardware speed; faster commands are invalid")
    w_max: float = Field(3.0, gt=0.0, le=10.0)


class BaseBridgeConfig(_Section):
    driver: Literal["mock"] = "mock"
    rate_hz: float = Field(200.0, ge=100.0, le=2000.0, description="base step and odometry rate")
    cmd_timeout_ms: float = Field(100.0, ge=10.0, le=2000.0)
    watchdog_decel_xy: float = Field(1.0, gt=0.0, le=10.0, description="m/s^2, ramp on a silent command stream")
    watchdog_decel_w: float = Field(2.0, gt=0.0, le=20.0)
    model: BaseModelConfig = Field(default_factory=BaseModelConfig)
    latency_log: str | None = Field(None, description="write command latencies here at exit (benchmarks)")
