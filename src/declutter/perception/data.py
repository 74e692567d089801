"""Synthetic perception data: rendered start/goal RGB-D pairs with instance masks.

``declutter data segmentation --scenes N --out DIR`` writes one ``scene_XXXXX.npz`` per
episode (atomically, so a killed run resumes by skipping finished files). Each holds both
images of an episode sampled like the benchmark's, with train objects only:

* ``{start,goal}_rgb`` (H, W, 3) uint8, ``{start,goal}_depth`` uint16 in 0.1 mm (clean:
  the D415 noise model is applied when training, so every epoch sees fresh noise);
* ``{start,goal}_seg`` int16 instance index, -1 for background (table, bin, robot);
* per instance index: ``names``, ``is_target``, ``symmetry_order``, planar ``start_yaw`` and
  ``goal_yaw`` (NaN where an object is not in the goal), ``start_xy``, ``goal_xy``;
* ``intrinsics``, ``extrinsics``;
* ``start_tilt`` (degrees from upright) per instance index.

With ``topple`` > 0 (``--topple``), each start object is laid on its side with that chance
(``tasks.scene.knock_over``, from ``default_rng([s, i, 1])``); the goal stays upright. Such
scenes teach the matcher objects knocked over during an episode.

Scene ``i`` of seed ``s`` draws from ``default_rng([s, i])`` through the task sampler, so the
data are the same for any worker count. Sparse (3–7), medium (8–14) and dense (16–20) piles
alternate.
"""

from __future__ import annotations

import os
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from declutter.tasks.settings import SETTINGS, TaskSetting

DEPTH_SCALE = 1e4  # stored depth units per metre (0.1 mm)
DATA_SETTINGS: tuple[TaskSetting, ...] = (
    SETTINGS["rot-sel"],
    SETTINGS["rot-clutter-sel"],
    TaskSetting("medium-sel", (8, 14), (2, 7), clutter=True, min_clutter=0.0),
    SETTINGS["rot-swap"],
    SETTINGS["rot-swap-clutter-sel"],
    SETTINGS["rot"],
)


@dataclass(frozen=True)
class SceneJob:
    index: int
    seed: int
    objects: str
    out: str
    topple: float = 0.0


_WORKER: dict = {}


def body_index_labels(seg: np.ndarray, bodies: list[int], dtype=np.int32) -> np.ndarray:
    """The simulator's body-id mask as indices into ``bodies`` (-1 for table, bin, robot)."""
    out = np.full(seg.shape, -1, dtype=dtype)
    for k, b in enumerate(bodies):
        out[seg == b] = k
    return out


def _depth_u16(depth: np.ndarray) -> np.ndarray:
    return np.clip(np.round(depth * DEPTH_SCALE), 0, 65535).astype(np.uint16)


def make_scene(job: SceneJob) -> str:
    """Render scene ``job.index`` to ``out/scene_XXXXX.npz``; returns 'done', 'skipped' or 'rejected'."""
    from declutter.simulation.objects import resolve_objects
    from declutter.simulation.world import PhysicsBlowUp, World
    from declutter.tasks.scene import SceneRejected, SceneSampler, knock_over

    path = Path(job.out) / f"scene_{job.index:05d}.npz"
    if path.is_file():
        return "skipped"
    if "world" not in _WORKER:
        _WORKER["world"] = World()
        _WORKER["pool"] = resolve_objects(job.objects)
    world, pool = _WORKER["world"], _WORKER["pool"]
    setting = DATA_SETTINGS[job.index % len(DATA_SETTINGS)]
    try:
        ep = SceneSampler(world, setting, pool).sample(job.seed, job.index)
        if job.topple:
            knock_over(world, list(ep.bodies), np.random.default_rng([job.seed, job.index, 1]), job.topple)
            if any(world.lost(b) or not world.in_workspace(b) for b in ep.bodies):
                raise SceneRejected("an object knocked over left the workspace")
    except (SceneRejected, PhysicsBlowUp):
        return "rejected"
    start = world.render()
    bodies = list(ep.bodies)
    start_pose = [world.planar_pose(b) for b in bodies]
    goal_pose = [ep.goal_poses.get(b) for b in bodies]
    nan = float("nan")
    arrays = {
        "start_rgb": start.rgb,
        "start_depth": _depth_u16(start.depth),
        "start_seg": body_index_labels(start.segmentation, bodies, np.int16),
        "goal_rgb": ep.goal_image.rgb,
        "goal_depth": _depth_u16(ep.goal_image.depth),
        "goal_seg": body_index_labels(ep.goal_image.segmentation, bodies, np.int16),
        "names": np.array([m.name for m in ep.models]),
        "is_target": np.array(ep.is_target),
        "symmetry_order": np.array([m.symmetry_order for m in ep.models], dtype=np.int16),
        "start_yaw": np.array([p.yaw for p in start_pose], dtype=np.float32),
        "goal_yaw": np.array([p.yaw if p else nan for p in goal_pose], dtype=np.float32),
        "start_xy": np.array([(p.x, p.y) for p in start_pose], dtype=np.float32),
        "goal_xy": np.array([(p.x, p.y) if p else (nan, nan) for p in goal_pose], dtype=np.float32),
        "intrinsics": start.intrinsics,
        "extrinsics": start.extrinsics,
        "start_tilt": np.array([world.tilt_deg(b) for b in bodies], dtype=np.float32),
    }
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.stem}.", suffix=".npz")
    os.close(fd)
    try:
        np.savez_compressed(tmp, **arrays)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return "done"


def generate(
    out: str | Path, scenes: int, seed: int = 1000, objects: str = "train", workers: int = 1, topple: float = 0.0
) -> dict:
    """Render ``scenes`` scenes into ``out`` (resumable); returns counts by outcome."""
    from declutter.evaluation.executor import make_executor

    if scenes < 1:
        raise ValueError(f"--scenes must be at least 1, got {scenes}")
    if not 0.0 <= topple <= 1.0:
        raise ValueError(f"--topple must be in [0, 1], got {topple}")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    jobs = [SceneJob(i, seed, objects, str(out), topple) for i in range(scenes)]
    counts = {"done": 0, "skipped": 0, "rejected": 0}
    executor = make_executor(workers)
    try:
        for result in tqdm(executor.imap_unordered(make_scene, jobs), total=len(jobs), desc="scenes", unit="scene"):
            counts[result] += 1
    finally:
        executor.close()
    return counts


@dataclass
class SceneRecord:
    """One stored scene, depth back in metres."""

    start_rgb: np.ndarray
    start_depth: np.ndarray
    start_seg: np.ndarray
    goal_rgb: np.ndarray
    goal_depth: np.ndarray
    goal_seg: np.ndarray
    names: list[str]
    is_target: np.ndarray
    symmetry_order: np.ndarray
    start_yaw: np.ndarray
    goal_yaw: np.ndarray
    start_xy: np.ndarray
    goal_xy: np.ndarray
    intrinsics: np.ndarray
    extrinsics: np.ndarray
    start_tilt: np.ndarray | None = None  # files written before it was stored lack it


def load_scene(path: str | Path) -> SceneRecord:
    try:
        with np.load(path, allow_pickle=False) as z:
            d = {k: z[k] for k in z.files}
    except (OSError, ValueError, EOFError) as exc:
        raise ValueError(f"{path} is not a readable scene file: {exc}") from exc
    for k in ("start_depth", "goal_depth"):
        d[k] = d[k].astype(np.float32) / DEPTH_SCALE
    d["names"] = [str(n) for n in d["names"]]
    return SceneRecord(**d)


def split_held_out(files: list[Path]) -> tuple[list[Path], list[Path]]:
    """(train, held out): scenes whose index is a multiple of 10 are held out (all files train
    when that leaves none)."""
    held = [f for f in files if int(f.stem.split("_")[1]) % 10 == 0]
    return [f for f in files if f not in held] or files, held


def scene_files(folder: str | Path) -> list[Path]:
    """The scene files of a data folder, or of several given as one comma-separated string
    (upright and knocked-over scenes, say), folder by folder; a caller's ``Path`` of that
    string reads the same (``train place`` wraps its ``--data`` in one)."""
    if "," in str(folder):
        return [f for part in str(folder).split(",") if part.strip() for f in scene_files(Path(part.strip()))]
    folder = Path(folder)
    if not folder.is_dir():
        raise FileNotFoundError(f"no data folder at {folder} (make one with `declutter data segmentation`)")
    files = sorted(folder.glob("scene_*.npz"))
    if not files:
        raise FileNotFoundError(f"no scene_*.npz files in {folder}")
    return files
