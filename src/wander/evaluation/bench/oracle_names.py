"""The benchmark's answer models by name, apart from their maths: the command
line lists them in its help without importing numpy or the optimizer."""

from __future__ import annotations

# Calibrated oracles: name -> (share of wrong answers on random pairs, ties?, graded?).
WRONG_RATES = (10, 20, 30)
CALIBRATED = {f"wrong{p}{t}{g}": (p / 100, bool(t), bool(g))
              for p in WRONG_RATES for t in ("", "-ties") for g in ("", "-graded")}
ORACLES = ("exact", "noisy", *CALIBRATED)
