"""Subject profiles: the personalised parameters each session ends with, and
a population prior fitted to them.

One JSON file per subject (the latest session's result, and the history of
every finished session's result with its date and session id), so a lab can
read, copy and back them up by hand. A new result never replaces an old one
silently: the old one moves into the history, and ``save`` returns it.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from wander.names import check_subject
from wander.bus.messages import Profile, ProfileResult

# Fewer stored optima than this make no prior: a line through two points
# would be a guess, not a fit.
MIN_PROFILES_FOR_PRIOR = 3


def fit_prior(masses, m_opts, d_opts, body_mass_kg: float, bounds) -> list[float] | None:
    """(M, D) for a new subject from stored optima: M from a least-squares
    line against body mass, D the median; clipped to the bounds."""
    masses, m_opts = np.asarray(masses, dtype=float), np.asarray(m_opts, dtype=float)
    if len(masses) < MIN_PROFILES_FOR_PRIOR:
        return None
    if np.ptp(masses) == 0:
        m_guess = float(np.median(m_opts))
    else:
        slope, intercept = np.polyfit(masses, m_opts, 1)
        m_guess = float(slope * body_mass_kg + intercept)
    lo, hi = np.asarray(bounds, dtype=float).T
    return np.clip([m_guess, float(np.median(d_opts))], lo, hi).tolist()


class ProfileStore:
    def __init__(self, folder: Path):
        self.folder = Path(folder)

    def _path(self, subject: str) -> Path:
        return self.folder / f"{check_subject(subject)}.json"

    def save(self, profile: Profile) -> Profile | None:
        """Store ``profile`` as the subject's current result, with the stored
        history and this result appended to it; returns the profile it
        replaced (None for a new subject)."""
        self.folder.mkdir(parents=True, exist_ok=True)
        previous = self.get(profile.subject)
        history = list(previous.history) if previous is not None else []
        if previous is not None and not any(h.session_id == previous.session_id for h in history):
            history.append(ProfileResult(date=previous.date, session_id=previous.session_id, params=previous.params))
        history.append(ProfileResult(date=profile.date, session_id=profile.session_id, params=profile.params))
        profile = profile.model_copy(update={"history": history})
        tmp = self._path(profile.subject).with_suffix(".tmp")
        tmp.write_text(json.dumps(profile.model_dump(), indent=2))
        os.replace(tmp, self._path(profile.subject))  # atomic: never a half-written profile
        return previous

    def get(self, subject: str) -> Profile | None:
        path = self._path(subject)
        return Profile.model_validate_json(path.read_text()) if path.exists() else None

    def all(self) -> list[Profile]:
        if not self.folder.exists():
            return []
        out = []
        for path in sorted(self.folder.glob("*.json")):
            try:
                out.append(Profile.model_validate_json(path.read_text()))
            except ValueError:
                continue  # a foreign or damaged file is not a profile
        return out

    def prior_point(self, body_mass_kg: float, bounds, exclude: str | None = None) -> list[float] | None:
        """(M, D) for a new subject: M from a least-squares line of stored
        optimal M against body mass (the paper found r = 0.59), D the stored
        median; clipped to the bounds. None without enough profiles."""
        profiles = [p for p in self.all() if p.subject != exclude]
        return fit_prior([p.body_mass_kg for p in profiles], [p.params.M for p in profiles],
                         [p.params.D for p in profiles], body_mass_kg, bounds)
