"""Train MatchNet contrastively on start/goal scene pairs (``declutter train matcher``).

From every scene: the crops of all objects in the start image and of the targets in the goal
image (ground-truth masks, train objects). A batch takes ``scenes_per_batch`` scenes; each
goal crop must pick its own start crop among all start crops of its scene (InfoNCE), and
each start target its goal crop. Repeated models in one scene are not counted as negatives.
Crops get random extra turns. Batches come from ``default_rng([seed, iteration])``: resume
is exact. Scenes whose index is a multiple of 10 are held out.
"""

from __future__ import annotations

import csv
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch
from scipy.optimize import linear_sum_assignment
from torch.nn import functional as F
from tqdm import tqdm

from declutter.evaluation.perception import copy_aware_correct
from declutter.perception.data import load_scene, scene_files, split_held_out
from declutter.perception.matching import MatchNet, MatchNetConfig
from declutter.perception.matching.crops import object_crop, rotate_crop, top_down
from declutter.training.checkpoint import load_training_state, save_training_state
from declutter.training.loop import finish_training, resume_point, set_cosine_lr


@dataclass(frozen=True)
class MatchTrainConfig:
    iterations: int = 1500
    scenes_per_batch: int = 8
    lr: float = 1e-3
    weight_decay: float = 1e-4
    checkpoint_every: int = 100
    validate_every: int = 250
    seed: int = 0
    threads: int = 2


@dataclass
class _Scene:
    start: np.ndarray  # (n, 5, s, s) float16 crops, every object
    goal: np.ndarray  # (m, 5, s, s) crops of the targets
    goal_of: np.ndarray  # (m,) index into start of each goal crop
    names: list[str]


def scene_crops(path: Path, cfg: MatchNetConfig) -> _Scene | None:
    r = load_scene(path)
    views = {}
    for which in ("start", "goal"):
        views[which] = top_down(
            getattr(r, f"{which}_rgb"),
            getattr(r, f"{which}_depth"),
            getattr(r, f"{which}_seg").astype(np.int32),
            r.intrinsics,
            r.extrinsics,
        )
    s_ids = views["start"].ids
    g_ids = [g for g in views["goal"].ids if g in s_ids]
    if len(s_ids) < 2 or not g_ids:
        return None
    crop = lambda v, i: object_crop(v, i, cfg.crop_cells, cfg.crop_stride)  # noqa: E731
    return _Scene(
        start=np.stack([crop(views["start"], i) for i in s_ids]).astype(np.float16),
        goal=np.stack([crop(views["goal"], g) for g in g_ids]).astype(np.float16),
        goal_of=np.array([s_ids.index(g) for g in g_ids]),
        names=[r.names[i] for i in s_ids],
    )


def load_crops(files: list[Path], cfg: MatchNetConfig, progress: bool = True) -> list[_Scene]:
    out = []
    for f in tqdm(files, desc="cropping scenes", disable=not progress, leave=False):
        s = scene_crops(f, cfg)
        if s is not None:
            out.append(s)
    return out


def _augment(crops: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    out = np.stack([rotate_crop(c.astype(np.float32), rng.uniform(-np.pi, np.pi)) for c in crops])
    gain = rng.uniform(0.85, 1.15, size=(len(out), 3, 1, 1)).astype(np.float32)
    out[:, :3] *= gain
    return out


def contrastive_loss(model: MatchNet, scenes: list[_Scene], rng: np.random.Generator) -> torch.Tensor:
    starts = [_augment(s.start, rng) for s in scenes]
    goals = [_augment(s.goal, rng) for s in scenes]
    emb = model(torch.from_numpy(np.concatenate(starts + goals)))
    n_start = sum(len(s) for s in starts)
    e_start, e_goal = emb[:n_start], emb[n_start:]
    loss, terms, i0, j0 = 0.0, 0, 0, 0
    tau = model.config.temperature
    for s in scenes:
        n, m = len(s.start), len(s.goal)
        es, eg = e_start[i0 : i0 + n], e_goal[j0 : j0 + m]
        i0, j0 = i0 + n, j0 + m
        sim = eg @ es.T / tau  # (m, n)
        same = torch.tensor([[s.names[k] == s.names[s.goal_of[r]] for k in range(n)] for r in range(m)])
        target = torch.from_numpy(s.goal_of)
        # Another copy of the same model is no negative.
        sim = sim.masked_fill(same & ~F.one_hot(target, n).bool(), -1e4)
        loss = (
            loss
            + F.cross_entropy(sim, target, reduction="sum")
            + F.cross_entropy(sim.T[s.goal_of], torch.arange(m), reduction="sum")
        )
        terms += 2 * m
    return loss / max(1, terms)


@torch.no_grad()
def matching_accuracy(model: MatchNet, scenes: list[_Scene]) -> dict:
    """Hungarian matching of goal to start crops (ground-truth masks): fraction of goal objects
    given the right partner (or another copy of the same model), and target/non-target accuracy
    (copies interchangeable)."""
    model.eval()
    right = total = cls_right = cls_total = 0
    for s in scenes:
        es = model(torch.from_numpy(s.start.astype(np.float32))).numpy()
        eg = model(torch.from_numpy(s.goal.astype(np.float32))).numpy()
        sim = eg @ es.T
        rows, cols = linear_sum_assignment(-sim)
        ok = sim[rows, cols] >= model.config.min_similarity
        picked = {int(r): int(c) for r, c, k in zip(rows, cols, ok) if k}
        for r in range(len(s.goal)):
            total += 1
            c = picked.get(r)
            right += c is not None and s.names[c] == s.names[s.goal_of[r]]
        is_target = np.zeros(len(s.start), dtype=bool)
        is_target[s.goal_of] = True
        pred = np.zeros(len(s.start), dtype=bool)
        pred[list(picked.values())] = True
        cls_right += copy_aware_correct(s.names, is_target.tolist(), pred.tolist())
        cls_total += len(s.start)
    model.train()
    return {"matching_accuracy": right / max(1, total), "classification_accuracy": cls_right / max(1, cls_total)}


def train_matcher(
    data: str | Path,
    out: Path,
    train_cfg: MatchTrainConfig | None = None,
    model_cfg: MatchNetConfig | None = None,
    resume: bool = True,
    progress: bool = True,
    stop_after: int | None = None,
) -> dict:
    tc, mc = train_cfg or MatchTrainConfig(), model_cfg or MatchNetConfig()
    torch.set_num_threads(tc.threads)
    train_files, val_files = split_held_out(scene_files(data))
    torch.manual_seed(tc.seed)
    ckpt = out / "checkpoint"
    tensors, meta, start = resume_point(ckpt, resume, "iteration")
    if meta is not None:
        mc = MatchNetConfig.from_dict(meta["config"])
    model = MatchNet(mc)
    opt = torch.optim.AdamW(model.parameters(), lr=tc.lr, weight_decay=tc.weight_decay)
    if meta is not None:
        load_training_state(ckpt, model, opt, tensors, meta)
    train = load_crops(train_files, mc, progress)
    val = load_crops(val_files, mc, progress) if val_files else []
    if not train:
        raise ValueError(f"{data}: no scene with at least two objects and a target")
    out.mkdir(parents=True, exist_ok=True)
    log_path = out / "log.csv"
    if start == 0 or not log_path.exists():
        log_path.write_text("iteration,loss,val_matching_accuracy,val_classification_accuracy,seconds\n")
    last = tc.iterations if stop_after is None else min(tc.iterations, start + stop_after)
    scores: dict = meta.get("val", {}) if meta else {}
    t0 = time.time()
    model.train()
    bar = tqdm(range(start, last), desc="train matcher", disable=not progress, initial=start, total=tc.iterations)
    for it in bar:
        set_cosine_lr(opt, tc.lr, it, tc.iterations)
        rng = np.random.default_rng([tc.seed, it])
        batch = [
            train[int(k)] for k in rng.choice(len(train), size=min(tc.scenes_per_batch, len(train)), replace=False)
        ]
        loss = contrastive_loss(model, batch, rng)
        opt.zero_grad()
        loss.backward()
        opt.step()
        bar.set_postfix(loss=f"{loss.item():.3f}")
        done = it + 1
        row = None
        if done % tc.validate_every == 0 or done == tc.iterations:
            scores = matching_accuracy(model, val) if val else {}
            row = [done, loss.item(), scores.get("matching_accuracy"), scores.get("classification_accuracy")]
        elif done % 20 == 0:
            row = [done, loss.item(), "", ""]
        if row is not None:
            with log_path.open("a", newline="") as f:
                csv.writer(f).writerow(row + [round(time.time() - t0, 1)])
        if done % tc.checkpoint_every == 0 or done == last:
            meta_out = {"model": "matchnet", "config": mc.to_dict(), "train": asdict(tc), "iteration": done}
            save_training_state(ckpt, model, opt, {**meta_out, "val": scores})
    if last < tc.iterations:
        return scores
    extra = {"train": asdict(tc), "val": scores, "data": str(data)}
    finish_training(out, model, extra, scores, log_path, "MatchNet training")
    return scores
