"""Configuration of the browser console (``wander run console``)."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from wander.config.section import SECRET, Section


class ConsoleConfig(Section):
    host: str = Field("127.0.0.1", description="the page's HTTP address; 0.0.0.0 serves a tablet on the lab network")
    port: int = Field(8080, ge=0, le=65535, description="the page's HTTP port (0: any free one, said in the log)")
    role: Literal["operator", "viewer"] = Field(
        "operator", description="the console's own bus identity's role (zenoh.user); a viewer serves a read-only page")
    token: str | None = Field(
        None, min_length=8, max_length=128, pattern=r"^[A-Za-z0-9_-]+$",
        description="the operator page's access token (the URL's ?token=, then a cookie); unset: a fresh one at "
                    "each start, printed with the URL by wander up. Without it a browser gets the read-only page",
        json_schema_extra=SECRET)
    allowed_hosts: list[str] = Field(
        default_factory=list,
        description="host names and addresses a page may reach the console by (its Host header), beside "
                    "localhost, 127.0.0.1, ::1 and console.host; a tablet that uses the robot PC's name: add it "
                    "here. Any other Host (a rebound DNS name) is refused")
    frame_hz: float = Field(25.0, ge=5.0, le=50.0, description="plot frames a second sent to each page")
    window_s: float = Field(15.0, ge=5.0, le=60.0, description="seconds of history the plots show")
    queue_frames: int = Field(8, ge=1, le=256,
                              description="frames queued per page; a slower page loses the oldest (counted)")
    latch_poll_s: float = Field(1.0, ge=0.1, le=10.0, description="both e-stop latches read this often")
