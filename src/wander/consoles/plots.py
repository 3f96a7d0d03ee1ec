"""The picture at the end of a tuning session: the learnt surrogate over the
(M, D) box, the tested sets numbered in order, the best one starred and the
region that likely holds the optimum dashed."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from wander.bus.messages import SurrogateGrid


def surrogate_png(grid: SurrogateGrid, path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig, ax = plt.subplots(figsize=(7, 5.2), dpi=120)
    m, d, f = np.array(grid.m), np.array(grid.d), np.array(grid.f)
    cs = ax.contourf(m, d, f, levels=24, cmap="viridis")
    fig.colorbar(cs, ax=ax, label="learnt surrogate f_hat (lower is preferred)")
    pts = np.array(grid.samples)
    ax.plot(pts[:, 0], pts[:, 1], "o", color="white", markeredgecolor="black", markersize=6, label="tested sets")
    for k, (x, y) in enumerate(pts, 1):
        ax.annotate(str(k), (x, y), textcoords="offset points", xytext=(4, 4), color="white", fontsize=8)
    if grid.region is not None:
        (m_lo, m_hi), (d_lo, d_hi) = grid.region
        ax.add_patch(plt.Rectangle((m_lo, d_lo), m_hi - m_lo, d_hi - d_lo, fill=False, edgecolor="red",
                                   linestyle="--", linewidth=1.5, label="region that likely holds the optimum"))
    ax.plot(*grid.best, "*", color="red", markersize=18, markeredgecolor="black",
            label=f"best: M = {grid.best[0]:.1f} kg, D = {grid.best[1]:.1f} N s/m")
    ax.set_xlabel("virtual mass M [kg]")
    ax.set_ylabel("damping D [N s/m]")
    ax.set_title(f"subject {grid.subject}: preference-based tuning ({len(pts)} sets)")
    ax.legend(loc="upper right", fontsize=8, framealpha=0.85)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path
