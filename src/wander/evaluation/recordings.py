"""The paper's metrics of recorded trials: each trial of an MCAP recording
(its condition marks) through ``metrics.compute``."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from wander.evaluation import metrics
from wander.recorder.reading import load, trials


def metrics_of(rec: dict, start: float, end: float, jerk_filter_hz: float | None = None) -> metrics.Metrics:
    w, o = rec["wrench"], rec["odom"]
    speed = np.hypot(o[:, 4], o[:, 5]) if len(o) else np.zeros(0)
    bias = metrics.bias_from_rest(w[:, 0], w[:, 1:], o[:, 0], speed)
    wm = (w[:, 0] >= start) & (w[:, 0] <= end)
    om = (o[:, 0] >= start) & (o[:, 0] <= end)
    if wm.sum() < 2 or om.sum() < 3:
        return metrics.Metrics(None, None, None, 0.0, 0.0, 0.0, 0)
    tared = w[wm, 1:] - bias
    return metrics.compute(w[wm, 0], tared[:, :2], tared[:, 5], o[om, 0], o[om, 1:4], o[om, 6:8], jerk_filter_hz)


def file_metrics(path: Path, by_condition: bool, jerk_filter_hz: float | None = None) -> list[dict]:
    rec = load(Path(path))
    spans = trials(rec)
    if not by_condition and spans:
        spans = [("all", min(s for _, s, _ in spans), max(e for _, _, e in spans))]
    rows = []
    for cond, start, end in spans:
        m = metrics_of(rec, start, end, jerk_filter_hz)
        rows.append({"file": str(path), "condition": cond, **m.as_dict()})
    return rows
