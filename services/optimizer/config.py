"""Configuration of the optimizer service."""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field


class OptimizerConfig(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    data_dir: str = Field("wander-data", description="sessions/ and profiles/ are kept here, on the host that runs the service")
    bounds: list[tuple[float, float]] = Field(default_factory=lambda: [(10.0, 100.0), (40.0, 200.0)],
                                              description="(M, D) search box; the paper's Table I")
    jz_ratio: float = Field(0.33, gt=0.0, le=10.0, description="Jz = ratio M in stored profiles (Table I)")
    dz_ratio: float = Field(0.33, gt=0.0, le=10.0)
    eta: float = Field(0.7, gt=0.0, le=1.0)
    trial_s: float = Field(6.0, gt=0.5, le=600.0, description="a simulated or scripted trial on each set")
    settle_s: float = Field(0.5, ge=0.0, le=60.0, description="after a switch, not measured")
    answer_timeout_s: float = Field(20.0, gt=0.0, le=3600.0, description="scripted console: wait this long for an answer")
    apply_timeout_s: float = Field(3.0, gt=0.0, le=30.0, description="how long the controller may take to confirm")
