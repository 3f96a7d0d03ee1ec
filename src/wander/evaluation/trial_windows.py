"""The windows a tuning session's trials can be judged on, by name, apart
from the study's machinery: the command line offers them without importing it."""

from __future__ import annotations

WINDOWS: dict[str, str] = {
    "live": "trial_s of the clock after settle_s, as make run's simulated subject judges a trial",
    "lap": "one whole lap of the path, however slowly walked (the study's rule)",
}
DEFAULT_WINDOWS = "live"  # wander bench demo judges make run's session as make run's subject does
