"""``declutter report DIR``: Table 2, a failure census and plots regenerated from the JSON an
evaluation wrote.

``DIR`` holds one folder per setting, each with ``summary.json`` and ``episodes.jsonl`` (the
layout ``declutter eval --all-settings`` writes). Nothing is re-run: the figures come from the
records alone, so anyone can check them against the raw episodes.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

from declutter.evaluation.disturbances import disturbance_markdown
from declutter.evaluation.failures import census, census_markdown
from declutter.evaluation.intervals import completion_interval
from declutter.evaluation.runner import PAPER_TABLE2, atomic_write, read_episodes, table2_markdown
from declutter.tasks.settings import SETTINGS


class ReportError(ValueError):
    """The folder holds no evaluation results."""


def load_results(root: Path) -> list[tuple[dict, list[dict]]]:
    """(summary, episode records) per setting found under ``root``, in the paper's order."""
    if not root.is_dir():
        raise ReportError(f"results folder does not exist: {root}")
    found = []
    for name in SETTINGS:
        summary = root / name / "summary.json"
        if summary.is_file():
            found.append((json.loads(summary.read_text()), read_episodes(root / name / "episodes.jsonl")))
    if not found:
        raise ReportError(f"no <setting>/summary.json under {root}")
    return found


def _plot_completion(results, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = [s["setting"] for s, _ in results]
    ours = [100 * s["completion_rate"] for s, _ in results]
    paper = [PAPER_TABLE2.get(n, math.nan) for n in names]
    x = range(len(names))
    fig, ax = plt.subplots(figsize=(8, 3.6))
    ax.bar([i - 0.2 for i in x], paper, 0.4, label="Tang & Sukhatme 2022", color="#999999")
    bounds = [completion_interval(s) for s, _ in results]
    errors = [[v - 100 * lo for v, (lo, _) in zip(ours, bounds)], [100 * hi - v for v, (_, hi) in zip(ours, bounds)]]
    ax.bar(
        [i + 0.2 for i in x], ours, 0.4, label=f"declutter ({results[0][0]['agent']}, 95 % interval)", color="#3b6ea8"
    )
    ax.errorbar([i + 0.2 for i in x], ours, yerr=errors, fmt="none", ecolor="k", elinewidth=1, capsize=3)
    for i, v, (_, hi) in zip(x, ours, bounds):
        ax.text(i + 0.2, 100 * hi + 1, f"{v:.0f}", ha="center", fontsize=8)
    ax.set_xticks(list(x), names, rotation=20, fontsize=8)
    ax.set_ylabel("completion %")
    ax.set_ylim(0, 110)
    ax.legend(fontsize=8, loc="lower left")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _plot_clutter(results, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 3.6))
    for summary, records in results:
        values = [r["clutter"] for r in records if isinstance(r.get("clutter"), float) and math.isfinite(r["clutter"])]
        if values:
            ax.hist(values, bins=30, range=(-1.0, 2.5), histtype="step", linewidth=1.5, label=summary["setting"])
    ax.axvline(1.0, color="k", linestyle="--", linewidth=1)
    ax.text(1.02, ax.get_ylim()[1] * 0.9, "clutter threshold 1.0", fontsize=8)
    ax.set_xlabel("clutter coefficient of the start scene (k = 2, unit 0.25 m)")
    ax.set_ylabel("episodes")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _plot_steps(results, path: Path) -> None:
    """The paper's Figure 4: planning steps against the number of objects, completed episodes,
    with the planning-step lower bound of the same episodes dashed."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 3.6))
    for summary, records in results:
        done = [r for r in records if r.get("completed") and "objects" in r]
        sizes = sorted({r["objects"] for r in done})
        if not sizes:
            continue
        steps = [
            sum(r["planning_steps"] for r in done if r["objects"] == n) / sum(r["objects"] == n for r in done)
            for n in sizes
        ]
        bound = [
            sum(r["lower_bound"] for r in done if r["objects"] == n) / sum(r["objects"] == n for r in done)
            for n in sizes
        ]
        (line,) = ax.plot(sizes, steps, marker="o", markersize=3, label=summary["setting"])
        ax.plot(sizes, bound, linestyle="--", linewidth=0.8, color=line.get_color())
    ax.set_xlabel("objects in the scene")
    ax.set_ylabel("planning steps (dashed: lower bound)")
    if ax.lines:
        ax.legend(fontsize=7, ncol=2)
    else:  # a plot that says why it is empty, not a blank one
        ax.text(0.5, 0.5, "no completed episodes", ha="center", va="center", transform=ax.transAxes)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def write_report(root: Path) -> dict[str, Path]:
    results = load_results(root)
    paths = {
        "table": root / "table2.md",
        "failures": root / "failures.md",
        "completion": root / "completion.png",
        "clutter": root / "clutter.png",
        "steps": root / "steps.png",
    }
    atomic_write(paths["table"], table2_markdown([s for s, _ in results]))
    failures = census_markdown([(s["setting"], census(eps)) for s, eps in results])
    disturbed = disturbance_markdown([(s["setting"], eps) for s, eps in results])
    atomic_write(paths["failures"], failures + ("\n" + disturbed if disturbed else ""))
    for key, plot in (("completion", _plot_completion), ("clutter", _plot_clutter), ("steps", _plot_steps)):
        tmp = paths[key].with_name(f".{paths[key].name}.tmp.png")
        plot(results, tmp)
        tmp.replace(paths[key])
    return paths
