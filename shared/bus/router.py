"""A Zenoh router as a service (the eclipse-zenoh package runs in router
mode), so a machine without ``zenohd`` can host the stack's meeting point."""

from __future__ import annotations

from wander.bus.runtime import Service


class RouterNode(Service):
    name = "router"

    def setup(self) -> None:
        if self.cfg.zenoh.mode != "router":
            raise ValueError("the router service needs zenoh.mode = router")
