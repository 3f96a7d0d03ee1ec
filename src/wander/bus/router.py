"""A Zenoh router as a service (the eclipse-zenoh package runs in router
mode), so a machine without ``zenohd`` can host the stack's meeting point."""

from __future__ import annotations

from wander.bus.runtime import Service
from wander.bus.session import listening_endpoints
from wander.ready import ephemeral


class RouterNode(Service):
    name = "router"
    routes_traffic = True  # under the robot's real-time settings, SCHED_FIFO just below the loop

    def setup(self) -> None:
        if self.cfg.zenoh.mode != "router":
            raise ValueError("the router service needs zenoh.mode = router")

    def ready_facts(self) -> dict:
        listen = self.cfg.zenoh.listen
        # Only an ephemeral router opens its admin space; a configured one listens where it was told.
        return {"listen": listening_endpoints(self.session) if any(map(ephemeral, listen)) else list(listen)}
