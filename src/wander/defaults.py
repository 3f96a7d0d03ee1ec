"""Defaults the command line shows before it reads any configuration.

They are defined here, in a module that imports nothing, so that
``wander --help`` and a mistyped flag answer at once. The configuration's
models take their defaults from here.
"""

from __future__ import annotations

# Zenoh's port for a router (ours listens on loopback unless configured).
DEFAULT_ROUTER_PORT = 7447

# One lap of the tuning walk (sensor_bridge/paths/tuning.json; a test checks
# the two agree): a trial of this length walks the whole lap whatever the
# phase it starts at, so sets A and B are judged on the same walk.
TUNING_LAP_S = 16.8
