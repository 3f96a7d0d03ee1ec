"""Configuration of the optimizer service."""

from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from wander import params as paper
from wander.config.section import Section
from wander.defaults import TUNING_LAP_S


class OptimizerConfig(Section):
    data_dir: str = Field("wander-data", description="sessions/ and profiles/ are kept here, on the host that runs the service")
    variables: list[Literal["M", "D", "Jz", "Dz", "eta"]] = Field(
        default_factory=lambda: ["M", "D"],
        description="what is optimised; the paper tunes M and D and plans Jz, Dz and eta")
    bounds: list[tuple[float, float]] = Field(default_factory=lambda: [tuple(r) for r in paper.MD_BOX],
                                              description="one (low, high) per variable; Table I for M and D")
    trial_s: float = Field(TUNING_LAP_S, gt=0.5, le=600.0,
                           description="a simulated or scripted trial on each set (default: one lap of the tuning walk)")
    settle_s: float = Field(0.5, ge=0.0, le=60.0, description="after a switch, not measured")
    min_trial_s: float = Field(5.0, ge=0.0, le=600.0,
                               description="an answer is taken only once both sets of the comparison ran this long")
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
