"""Configuration of the recorder."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from wander.config.section import Section


class RecorderConfig(Section):
    folder: str = Field("recordings", description="where the MCAP files go, on the host that runs the recorder")
    keys: list[str] = Field(default_factory=lambda: ["**"], description="key expressions under wander/<robot_id>/")
    compression: Literal["zstd", "lz4", "none"] = "zstd"
    chunk_size: int = Field(1 << 20, ge=1024, le=64 << 20, description="bytes")
    flush_s: float = Field(1.0, gt=0.0, le=1.0, description="at most this much data is at risk in a crash")
    rotate_mb: float | None = Field(None, gt=0.0, description="start a new file past this size")
    rotate_s: float | None = Field(None, gt=0.0, description="start a new file after this long")
    autostart: bool = Field(True, description="record from start-up, without a start request")
    queue: int = Field(200_000, ge=1000, le=10_000_000, description="samples buffered; beyond, the oldest drop (counted)")
