"""Pictures of scene graphs over the camera images (``declutter graph``)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from declutter.graphs.scene_graph import NON_TARGET, ROBOT, SceneGraph

VERTEX_Z = 0.02  # m: vertices are drawn a little above the table


def project(points_xy: np.ndarray, intrinsics: np.ndarray, extrinsics: np.ndarray) -> np.ndarray:
    """World (x, y) at table height to pixel (u, v) of the camera."""
    pts = np.c_[points_xy, np.full(len(points_xy), VERTEX_Z)]
    cam = (pts - extrinsics[:3, 3]) @ extrinsics[:3, :3]  # world -> camera (inverse rotation)
    uv = cam[:, :2] / cam[:, 2:3] * [intrinsics[0, 0], intrinsics[1, 1]] + [intrinsics[0, 2], intrinsics[1, 2]]
    return uv


def _draw(ax, rgb, graph: SceneGraph, intrinsics, extrinsics, title: str) -> None:
    h, w = rgb.shape[:2]
    ax.imshow(rgb)
    uv = project(graph.positions, intrinsics, extrinsics)
    uv[0] = np.clip(uv[0], 8, [w - 8, h - 8])  # the robot base sits outside the frame: pin it to the edge
    for i, j in graph.edges:
        ax.plot(*uv[[i, j]].T, color="yellow", lw=1.2, alpha=0.8)
    for k, label in enumerate(graph.labels):
        color = "tab:blue" if label == ROBOT else ("tab:red" if label == NON_TARGET else "lime")
        ax.scatter(*uv[k], s=60 if label == ROBOT else 30, color=color, edgecolors="black", zorder=3)
        if label not in (ROBOT, NON_TARGET):
            ax.annotate(str(label), uv[k], color="white", fontsize=7, xytext=(3, 3), textcoords="offset points")
    ax.set_title(title, fontsize=9)
    ax.set_xlim(0, w)
    ax.set_ylim(h, 0)
    ax.axis("off")


def draw_graphs(
    path: Path,
    current_rgb,
    goal_rgb,
    current: dict[str, SceneGraph],
    goal: dict[str, SceneGraph],
    intrinsics,
    extrinsics,
) -> Path:
    """One row per graph kind: the current scene with its graph, the goal scene with its graph.
    Lime: targets (labelled with their goal id), red: non-targets, blue: the robot vertex."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    kinds = list(current)
    fig, axes = plt.subplots(len(kinds), 2, figsize=(10, 3.9 * len(kinds)), squeeze=False)
    for row, kind in enumerate(kinds):
        g, gg = current[kind], goal[kind]
        _draw(axes[row, 0], current_rgb, g, intrinsics, extrinsics, f"current, {kind} graph ({len(g.edges)} edges)")
        _draw(axes[row, 1], goal_rgb, gg, intrinsics, extrinsics, f"goal, {kind} graph ({len(gg.edges)} edges)")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp.png")
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    tmp.replace(path)
    return path
