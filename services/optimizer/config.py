"""Configuration of the optimizer service."""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator


class OptimizerConfig(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    data_dir: str = Field("wander-data", description="sessions/ and profiles/ are kept here, on the host that runs the service")
    variables: list[Literal["M", "D", "Jz", "Dz", "eta"]] = Field(
        default_factory=lambda: ["M", "D"],
        description="what is optimised; the paper tunes M and D and plans Jz, Dz and eta")
    bounds: list[tuple[float, float]] = Field(default_factory=lambda: [(10.0, 100.0), (40.0, 200.0)],
                                              description="one (low, high) per variable; Table I for M and D")
    jz_ratio: float = Field(0.33, gt=0.0, le=10.0, description="Jz = ratio M in stored profiles (Table I)")
    dz_ratio: float = Field(0.33, gt=0.0, le=10.0)
    eta: float = Field(0.7, gt=0.0, le=1.0)
    trial_s: float = Field(6.0, gt=0.5, le=600.0, description="a simulated or scripted trial on each set")
    settle_s: float = Field(0.5, ge=0.0, le=60.0, description="after a switch, not measured")
    answer_timeout_s: float = Field(20.0, gt=0.0, le=3600.0, description="scripted console: wait this long for an answer")
    console_retry_s: float = Field(60.0, ge=0.0, le=3600.0, description="consoles retry an unreachable service this long")
    apply_timeout_s: float = Field(3.0, gt=0.0, le=30.0, description="how long the controller may take to confirm")

    @model_validator(mode="after")
    def _consistent(self):
        if len(self.variables) != len(set(self.variables)):
            raise ValueError("optimizer.variables has a repeated name")
        if not {"M", "D"} <= set(self.variables):
            raise ValueError("optimizer.variables must include M and D")
        if len(self.bounds) != len(self.variables):
            raise ValueError(f"optimizer.bounds needs one (low, high) per variable ({len(self.variables)})")
        for name, (lo, hi) in zip(self.variables, self.bounds):
            if not lo < hi:
                raise ValueError(f"optimizer.bounds for {name}: {lo} is not below {hi}")
        return self
