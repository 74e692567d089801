"""Training curves: ``log.csv`` (written as training runs) drawn as a PNG."""

from __future__ import annotations

import csv
from pathlib import Path


def plot_log(log: Path, png: Path, title: str) -> Path:
    """One panel per logged column, against the first column (iteration or epoch)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = list(csv.DictReader(log.open()))
    if not rows:
        raise ValueError(f"{log} has no rows to plot")
    x_name, *columns = [c for c in rows[0] if c != "seconds"]
    fig, axes = plt.subplots(1, len(columns), figsize=(3.2 * len(columns), 2.8))
    for ax, col in zip(axes if len(columns) > 1 else [axes], columns):
        pts = [(float(r[x_name]), float(r[col])) for r in rows if r[col] not in ("", None)]
        if pts:
            ax.plot(*zip(*pts), marker="." if len(pts) < 30 else None)
        ax.set_title(col, fontsize=9)
        ax.set_xlabel(x_name, fontsize=8)
        ax.tick_params(labelsize=7)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    tmp = png.with_name(f".{png.name}.tmp.png")
    fig.savefig(tmp, dpi=90)
    plt.close(fig)
    tmp.replace(png)
    return png
