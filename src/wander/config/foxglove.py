"""Configuration of the Foxglove live bridge (``wander run foxglove``)."""

from __future__ import annotations

from pydantic import Field

from wander.config.section import Section


class FoxgloveConfig(Section):
    host: str = Field("127.0.0.1", description="the WebSocket server's address: loopback unless a lab says otherwise")
    port: int = Field(8765, ge=0, le=65535, description="the WebSocket server's port (Foxglove's default 8765)")
    keys: list[str] = Field(default_factory=lambda: ["**"], description="key expressions under wander/<robot_id>/, "
                            "as the recorder's")
    max_hz: dict[str, float] = Field(
        default_factory=lambda: {"sensor/wrench": 50.0, "admittance/cmd_vel": 50.0, "base/odom": 50.0},
        description="per key suffix, at most this many messages a second to a viewer (a 1 kHz wrench would flood "
                    "a remote one); by the messages' stamps")
    default_max_hz: float | None = Field(100.0, gt=0.0, description="the same for every other key; None: all")
    allow_params_set: bool = Field(False, description="a Foxglove Parameters panel may change M, D, Jz, Dz, eta "
                                   "(through the controller's validated params/set queryable; the router refuses "
                                   "it unless this workstation's identity is an operator)")
    queue: int = Field(20_000, ge=100, le=1_000_000, description="samples buffered; beyond, the oldest drop")
