"""Training PlaceNet by cross-entropy against the goal cell and rotation (Transporter-style).

Data are the perception scenes of ``declutter data segmentation`` (train objects only): both
images, instance masks and the start and goal poses. Each example takes one object of one
scene, projects both images (with fresh D415 depth noise) onto heightmaps, picks a grasp
point on the object's start mask, and labels where that point lands when the object sits at
its goal (the rigid motion from start to goal pose), at the rotation bins its symmetry allows.
A non-target's label is the none logit. Resumable exactly: the example at iteration ``i``
draws from ``default_rng([seed, i])``.
"""

from __future__ import annotations

import csv
import math
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from declutter.perception.data import SceneRecord, load_scene, scene_files, split_held_out
from declutter.perception.depth_noise import add_depth_noise
from declutter.policies.place.configuration import PlaceConfig
from declutter.policies.place.modeling import PlaceNet
from declutter.policies.place.policy import carry, current_input, goal_input, grasp_point
from declutter.policies.pretrained import JsonConfig
from declutter.simulation.heightmap import WorkspaceConfig, project_heightmap
from declutter.tasks.metrics import yaw_error_deg
from declutter.training.checkpoint import load_training_state, save_training_state
from declutter.training.loop import finish_training, resume_point, set_cosine_lr


@dataclass(frozen=True)
class PlaceTrainConfig(JsonConfig):
    iterations: int = 4000
    objects_per_step: int = 4  # objects of one scene per step (its goal encoded once)
    cache: bool = True  # project every scene once (clean) and augment the heightmaps instead
    lr: float = 1e-3
    weight_decay: float = 1e-5
    seed: int = 0
    target_fraction: float = 0.8  # examples that are targets, where the scene has both kinds
    grasp_jitter: float = 0.01  # m: grasp points spread around the mask centroid
    noise: bool = True
    checkpoint_every: int = 100
    validate_every: int = 250
    val_examples: int = 60
    threads: int = 2


@dataclass
class PlaceExample:
    goal: torch.Tensor  # (1, 4, G, G)
    current: torch.Tensor  # (1, 5, G, G)
    row: int  # grasp cell
    col: int
    target: bool
    label_row: int = -1  # where the grasp cell lands at the goal
    label_col: int = -1
    turn: float = 0.0  # goal yaw - start yaw
    order: int = 1  # symmetry order (0: continuous)


def _cell(ws: WorkspaceConfig, cfg: PlaceConfig, x: float, y: float) -> tuple[int, int] | None:
    b, step = ws.bounds, ws.pixel_size * cfg.input_stride
    r, c = int((x - b[0, 0]) // step), int((y - b[1, 0]) // step)
    return (r, c) if 0 <= r < cfg.grid and 0 <= c < cfg.grid else None


@dataclass
class ProjectedScene:
    """A perception scene on the workspace grid (2 mm): both heightmaps, the start's instances."""

    color: np.ndarray
    height: np.ndarray
    labels: np.ndarray
    goal_color: np.ndarray
    goal_height: np.ndarray
    is_target: np.ndarray
    symmetry_order: np.ndarray
    start_xy: np.ndarray
    start_yaw: np.ndarray
    goal_xy: np.ndarray
    goal_yaw: np.ndarray
    names: list[str]


def project_scene(
    path: Path | SceneRecord, noise: bool, rng: np.random.Generator | None = None, compact: bool = True
) -> ProjectedScene:
    """Both images of a scene file (or of one already loaded) on the heightmap grid; ``compact``
    stores heights as float16 and labels as int8 (the training cache holds a thousand scenes)."""
    ws = WorkspaceConfig()
    r = path if isinstance(path, SceneRecord) else load_scene(path)
    start_depth = add_depth_noise(r.start_depth, rng) if noise else r.start_depth
    goal_depth = add_depth_noise(r.goal_depth, rng) if noise else r.goal_depth
    color, height, labels = project_heightmap(
        r.start_rgb, start_depth, r.intrinsics, r.extrinsics, ws, labels=r.start_seg.astype(np.int32)
    )
    g_color, g_height = project_heightmap(r.goal_rgb, goal_depth, r.intrinsics, r.extrinsics, ws)
    if compact:
        height, labels, g_height = height.astype(np.float16), labels.astype(np.int8), g_height.astype(np.float16)
    return ProjectedScene(
        color,
        height,
        labels,
        g_color,
        g_height,
        r.is_target,
        r.symmetry_order,
        r.start_xy,
        r.start_yaw,
        r.goal_xy,
        r.goal_yaw,
        r.names,
    )


def _augment(height: np.ndarray, color: np.ndarray, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Cheap stand-ins for fresh depth noise on a cached clean heightmap: height jitter on
    objects, a colour gain."""
    h = height.astype(np.float32)
    on = h > 0.005
    h = np.where(on, h + rng.normal(0.0, 0.002, size=h.shape).astype(np.float32), h)
    gain = rng.uniform(0.85, 1.15) * rng.uniform(0.93, 1.07, size=3)
    return np.clip(h, 0.0, None), np.clip(color * gain, 0, 255).astype(np.uint8)


def scene_examples(
    scene: ProjectedScene,
    cfg: PlaceConfig,
    tc: PlaceTrainConfig,
    rng: np.random.Generator,
    n: int = 1,
    augment: bool = False,
) -> list[PlaceExample]:
    """Up to ``n`` labelled examples (objects) of one projected scene, sharing its goal input."""
    ws = WorkspaceConfig()
    labels = scene.labels.astype(np.int32)
    height, color = scene.height.astype(np.float32), scene.color
    g_height, g_color = scene.goal_height.astype(np.float32), scene.goal_color
    if augment:
        height, color = _augment(height, color, rng)
        g_height, g_color = _augment(g_height, g_color, rng)
    seen = set(np.unique(labels)) - {-1}
    targets = [k for k in sorted(seen) if scene.is_target[k]]
    others = [k for k in sorted(seen) if not scene.is_target[k]]
    goal = goal_input(g_color, g_height, cfg)
    out = []
    for _ in range(n):
        pick_target = bool(targets) and (not others or rng.random() < tc.target_fraction)
        pool = targets if pick_target else others
        if not pool:
            break
        k = pool[int(rng.integers(len(pool)))]
        mask = labels == k
        g = grasp_point(mask, ws, rng.normal(0.0, tc.grasp_jitter, size=2))
        ex = PlaceExample(goal, current_input(color, height, mask, cfg), *_cell(ws, cfg, *g), pick_target)
        if pick_target:
            turn = float(scene.goal_yaw[k] - scene.start_yaw[k])
            cell = _cell(ws, cfg, *carry(g, scene.start_xy[k], scene.goal_xy[k], turn))
            if cell is None:
                continue
            ex.label_row, ex.label_col, ex.turn, ex.order = *cell, turn, int(scene.symmetry_order[k])
        out.append(ex)
    return out


def make_example(path: Path, cfg: PlaceConfig, tc: PlaceTrainConfig, rng: np.random.Generator) -> PlaceExample | None:
    """One labelled example from one scene file, with fresh depth noise (None if none fits)."""
    ex = scene_examples(project_scene(path, tc.noise, rng), cfg, tc, rng)
    return ex[0] if ex else None


def rotation_target(turn: float, order: int, rotations: int) -> torch.Tensor:
    """Probability over the rotation bins of a turn, spread over the turns symmetry makes equal
    (order 0: any turn), each shared linearly between its two nearest bins."""
    p = torch.zeros(rotations)
    if order == 0:
        return p + 1.0 / rotations
    step = 2 * math.pi / rotations
    for m in range(order):
        a = ((turn + 2 * math.pi * m / order) % (2 * math.pi)) / step
        lo = int(math.floor(a)) % rotations
        f = a - math.floor(a)
        p[lo] += (1 - f) / order
        p[(lo + 1) % rotations] += f / order
    return p


def place_loss(net: PlaceNet, ex: PlaceExample) -> torch.Tensor:
    cfg = net.config
    angles = torch.tensor(cfg.angles(), dtype=torch.float32)
    logits, none = net(ex.goal, ex.current, ex.row, ex.col, angles)
    flat = torch.cat([logits.flatten(), none[None]])
    logp = torch.log_softmax(flat, dim=0)
    if not ex.target:
        return -logp[-1]
    p = rotation_target(ex.turn, ex.order, cfg.rotations)
    g = cfg.grid
    idx = torch.arange(cfg.rotations) * g * g + ex.label_row * g + ex.label_col
    return -(p * logp[idx]).sum()


@torch.no_grad()
def validate(net: PlaceNet, examples: list[PlaceExample]) -> dict:
    """Classification accuracy; for targets, landing error (cm) and rotation error (deg) of the
    best match at the inference rotations."""
    net.eval()
    cfg = net.config
    angles = torch.tensor(cfg.angles(cfg.inference_rotations), dtype=torch.float32)
    step = WorkspaceConfig().pixel_size * cfg.input_stride
    correct, pos, rot = 0, [], []
    for ex in examples:
        logits, none = net(ex.goal, ex.current, ex.row, ex.col, angles)
        is_target = bool(logits.max() >= none)
        correct += is_target == ex.target
        if ex.target:
            r, i, j = np.unravel_index(int(logits.argmax()), logits.shape)
            pos.append(100 * step * math.hypot(i - ex.label_row, j - ex.label_col))
            if ex.order != 0:
                rot.append(yaw_error_deg(float(angles[r]), ex.turn, ex.order))
    net.train()
    return {
        "val_classification": correct / max(len(examples), 1),
        "val_position_cm": float(np.mean(pos)) if pos else math.nan,
        "val_within_2cm": float(np.mean(np.array(pos) < 2.0)) if pos else math.nan,
        "val_rotation_deg": float(np.mean(rot)) if rot else math.nan,
    }


def _examples(files, cfg, tc, seed, n) -> list[PlaceExample]:
    out, i = [], 0
    while len(out) < n and i < 4 * n:
        rng = np.random.default_rng([seed, i])
        ex = make_example(files[int(rng.integers(len(files)))], cfg, tc, rng)
        if ex is not None:
            out.append(ex)
        i += 1
    return out


def train_place(
    data: Path,
    out: Path,
    tc: PlaceTrainConfig | None = None,
    model_cfg: PlaceConfig | None = None,
    resume: bool = True,
    progress: bool = True,
    stop_after: int | None = None,
) -> dict:
    """Train (or resume) PlaceNet; checkpoint in ``out/checkpoint``, weights in ``out/model``."""
    tc, mc = tc or PlaceTrainConfig(), model_cfg or PlaceConfig()
    torch.set_num_threads(tc.threads)
    train_files, val_files = split_held_out(scene_files(data))
    ckpt = out / "checkpoint"
    tensors, meta, start = resume_point(ckpt, resume, "iteration")
    if meta is not None:
        mc = PlaceConfig.from_dict(meta["config"])
    torch.manual_seed(tc.seed)  # initialisation only
    net = PlaceNet(mc)
    opt = torch.optim.AdamW(net.parameters(), lr=tc.lr, weight_decay=tc.weight_decay)
    if meta is not None:
        load_training_state(ckpt, net, opt, tensors, meta)
    val_set = _examples(val_files or train_files, mc, tc, tc.seed + 10_000, tc.val_examples)
    cached = None
    if tc.cache:
        files = tqdm(train_files, desc="projecting scenes", disable=not progress)
        cached = [project_scene(f, noise=False) for f in files]
    out.mkdir(parents=True, exist_ok=True)
    log_path = out / "log.csv"
    fields = [
        "iteration",
        "loss",
        "val_classification",
        "val_position_cm",
        "val_within_2cm",
        "val_rotation_deg",
        "seconds",
    ]
    if start == 0 or not log_path.exists():
        log_path.write_text(",".join(fields) + "\n")
    last = tc.iterations if stop_after is None else min(tc.iterations, start + stop_after)
    val: dict = meta.get("val", {}) if meta else {}
    losses: list[float] = []
    t0 = time.time()
    net.train()
    bar = tqdm(range(start, last), desc="train place", disable=not progress, initial=start, total=tc.iterations)
    for it in bar:
        set_cosine_lr(opt, tc.lr, it, tc.iterations)
        rng = np.random.default_rng([tc.seed, it])
        k = int(rng.integers(len(train_files)))
        scene = cached[k] if cached is not None else project_scene(train_files[k], tc.noise, rng)
        examples = scene_examples(scene, mc, tc, rng, tc.objects_per_step, augment=cached is not None)
        if examples:
            loss = torch.stack([place_loss(net, ex) for ex in examples]).mean()
            opt.zero_grad()
            loss.backward()
            opt.step()
            losses.append(float(loss.detach()))
        done = it + 1
        validating = done % tc.validate_every == 0 or done == tc.iterations
        if validating:
            val = validate(net, val_set)
        if validating or done % 25 == 0:
            row = {"iteration": done, "loss": round(float(np.mean(losses[-25:])), 4) if losses else ""}
            row.update({k: (round(val[k], 4) if validating else "") for k in fields[2:-1]})
            row["seconds"] = round(time.time() - t0, 1)
            with log_path.open("a", newline="") as f:
                csv.DictWriter(f, fieldnames=fields).writerow(row)
            bar.set_postfix(loss=row["loss"])
        if done % tc.checkpoint_every == 0 or done == last:
            save_training_state(
                ckpt,
                net,
                opt,
                {"model": "place", "config": mc.to_dict(), "train": asdict(tc), "iteration": done, "val": val},
            )
    if last < tc.iterations:
        return val
    finish_training(out, net, {"train": asdict(tc), "val": val, "data": str(data)}, val, log_path, "PlaceNet training")
    return val
