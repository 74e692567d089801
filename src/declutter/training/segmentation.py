"""Train SegNet from scratch on rendered scenes (``declutter train segmentation``).

Every batch is drawn from ``default_rng([seed, iteration])``: random image, fresh D415 depth
noise, random crop and flip, colour jitter. So a resumed run (model, optimiser and iteration
from the checkpoint) continues exactly as an uninterrupted one would. Scenes whose index is a
multiple of 10 are held out for validation.
"""

from __future__ import annotations

import csv
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch
from torch.nn import functional as F
from tqdm import tqdm

from declutter.perception.data import load_scene, scene_files, split_held_out
from declutter.perception.depth_noise import DepthNoiseConfig, add_depth_noise
from declutter.perception.inputs import downsample_rgbd, network_input
from declutter.perception.metrics import pool_scores, segmentation_scores
from declutter.perception.segmentation import SegNet, SegNetConfig
from declutter.perception.segmentation.cluster import cluster_instances
from declutter.training.checkpoint import load_checkpoint, load_training_state, save_training_state
from declutter.training.loop import finish_training, resume_point, set_cosine_lr


@dataclass(frozen=True)
class SegTrainConfig:
    iterations: int = 3000
    batch_size: int = 8
    crop: tuple[int, int] = (160, 192)  # at network resolution
    lr: float = 2e-3
    weight_decay: float = 1e-5
    centre_weight: float = 4.0
    offset_weight: float = 1.0
    boundary_weight: float = 1.0
    init_from: str | None = None  # start from these SegNet weights (heads that do not fit start fresh)
    noise: bool = True
    checkpoint_every: int = 100
    validate_every: int = 500
    val_images: int = 40
    seed: int = 0
    threads: int = 2


@dataclass
class _Image:
    rgb: np.ndarray  # network resolution, uint8
    depth: np.ndarray
    intrinsics: np.ndarray
    extrinsics: np.ndarray
    seg: np.ndarray  # int16, -1 background
    targets: np.ndarray  # (4, h, w) float16: foreground, centre, offset dy, dx (in offset units)


def make_targets(seg: np.ndarray, cfg: SegNetConfig) -> np.ndarray:
    """Training targets of one label map at network resolution."""
    h, w = seg.shape
    out = np.zeros((5, h, w), dtype=np.float32)
    out[0] = seg >= 0
    # Boundary: an object pixel with a pixel of another object within one pixel.
    padded = np.pad(seg, 1, constant_values=-1)
    for dr in (0, 1, 2):
        for dc in (0, 1, 2):
            nb = padded[dr : dr + h, dc : dc + w]
            out[4] = np.maximum(out[4], (seg >= 0) & (nb >= 0) & (nb != seg))
    rr, cc = np.mgrid[0:h, 0:w].astype(np.float32)
    for i in np.unique(seg):
        if i < 0:
            continue
        m = seg == i
        r0, c0 = rr[m].mean(), cc[m].mean()
        # The Gaussian is drawn in a window around the centre only: cheap for 20 objects.
        s = cfg.centre_sigma
        lo_r, hi_r = max(0, int(r0 - 4 * s)), min(h, int(r0 + 4 * s) + 1)
        lo_c, hi_c = max(0, int(c0 - 4 * s)), min(w, int(c0 + 4 * s) + 1)
        g = np.exp(-((rr[lo_r:hi_r, lo_c:hi_c] - r0) ** 2 + (cc[lo_r:hi_r, lo_c:hi_c] - c0) ** 2) / (2 * s * s))
        out[1, lo_r:hi_r, lo_c:hi_c] = np.maximum(out[1, lo_r:hi_r, lo_c:hi_c], g)
        out[2][m] = (r0 - rr[m]) / cfg.offset_scale
        out[3][m] = (c0 - cc[m]) / cfg.offset_scale
    return out.astype(np.float16)


def load_images(files: list[Path], cfg: SegNetConfig, progress: bool = True) -> list[_Image]:
    images = []
    for f in tqdm(files, desc="loading scenes", disable=not progress, leave=False):
        r = load_scene(f)
        for which in ("start", "goal"):
            rgb, depth, seg = getattr(r, f"{which}_rgb"), getattr(r, f"{which}_depth"), getattr(r, f"{which}_seg")
            rgb_s, depth_s, k_s = downsample_rgbd(rgb, depth, r.intrinsics, cfg.downsample)
            seg_s = seg[:: cfg.downsample, :: cfg.downsample]
            images.append(_Image(rgb_s, depth_s.copy(), k_s, r.extrinsics, seg_s.copy(), make_targets(seg_s, cfg)))
    return images


def _noise_config(cfg: SegNetConfig) -> DepthNoiseConfig:
    base = DepthNoiseConfig()  # the noise model lives at full resolution: scale it to the network's
    return DepthNoiseConfig(
        focal_px=base.focal_px / cfg.downsample,
        jitter_smooth_px=base.jitter_smooth_px / cfg.downsample,
        edge_width_px=1,
    )


def make_batch(images: list[_Image], tc: SegTrainConfig, cfg: SegNetConfig, rng: np.random.Generator):
    xs, ys = [], []
    ch, cw = tc.crop
    noise = _noise_config(cfg)
    for _ in range(tc.batch_size):
        im = images[int(rng.integers(len(images)))]
        depth = add_depth_noise(im.depth, rng, noise) if tc.noise else im.depth
        x = network_input(im.rgb, depth, im.intrinsics, im.extrinsics)
        h, w = im.depth.shape
        fg = np.argwhere(im.seg >= 0)
        if len(fg) and rng.random() < 0.85:  # mostly crops around objects
            r, c = fg[int(rng.integers(len(fg)))]
            r0 = int(np.clip(r - ch // 2 + rng.integers(-ch // 4, ch // 4 + 1), 0, h - ch))
            c0 = int(np.clip(c - cw // 2 + rng.integers(-cw // 4, cw // 4 + 1), 0, w - cw))
        else:
            r0, c0 = int(rng.integers(0, h - ch + 1)), int(rng.integers(0, w - cw + 1))
        x = x[:, r0 : r0 + ch, c0 : c0 + cw].copy()
        y = im.targets[:, r0 : r0 + ch, c0 : c0 + cw].astype(np.float32)
        if rng.random() < 0.5:
            x, y = x[:, :, ::-1].copy(), y[:, :, ::-1].copy()
            y[3] = -y[3]
        gain = rng.uniform(0.75, 1.25) * rng.uniform(0.9, 1.1, size=3)
        x[:3] = np.clip((x[:3] + 0.5) * gain[:, None, None] + rng.normal(0, 0.02, size=x[:3].shape), 0, 1) - 0.5
        xs.append(x)
        ys.append(y)
    return torch.from_numpy(np.stack(xs)), torch.from_numpy(np.stack(ys))


def segnet_loss(out: dict, y: torch.Tensor, tc: SegTrainConfig) -> tuple[torch.Tensor, dict]:
    fg_t, centre_t, off_t = y[:, 0], y[:, 1], y[:, 2:4]
    fg_loss = F.binary_cross_entropy_with_logits(out["foreground"], fg_t)
    w = 1.0 + 20.0 * centre_t  # the peaks are a few pixels among thousands
    centre_loss = (F.binary_cross_entropy_with_logits(out["centre"], centre_t, reduction="none") * w).mean()
    m = fg_t[:, None].expand_as(off_t)
    off_loss = (F.smooth_l1_loss(out["offset"], off_t, reduction="none", beta=0.05) * m).sum() / m.sum().clamp(min=1)
    total = fg_loss + tc.centre_weight * centre_loss + tc.offset_weight * off_loss
    parts = {"fg": fg_loss.item(), "centre": centre_loss.item(), "offset": off_loss.item()}
    if "boundary" in out:
        b_t = y[:, 4]
        wb = 1.0 + 9.0 * b_t  # boundaries are a thin minority
        b_loss = (F.binary_cross_entropy_with_logits(out["boundary"], b_t, reduction="none") * wb).mean()
        total = total + tc.boundary_weight * b_loss
        parts["boundary"] = b_loss.item()
    return total, parts


@torch.no_grad()
def validate(model: SegNet, images: list[_Image], noise: bool, seed: int = 0) -> dict:
    """Object F@0.5 and overlap F at network resolution on held-out images."""
    model.eval()
    rng = np.random.default_rng(seed)
    scores = []
    cfg = model.config
    for im in images:
        depth = add_depth_noise(im.depth, rng, _noise_config(cfg)) if noise else im.depth
        x = torch.from_numpy(network_input(im.rgb, depth, im.intrinsics, im.extrinsics))[None]
        labels = cluster_instances(model(x), cfg)
        scores.append(segmentation_scores(labels, im.seg.astype(np.int32)))
    model.train()
    pooled = pool_scores(scores)
    return {k: pooled[k] for k in ("object_f", "overlap_f", "boundary_f")}


def _init_from(model: SegNet, folder: str) -> None:
    """Copy every weight of a trained SegNet that fits; a grown head keeps its old rows."""
    state, meta = load_checkpoint(folder)
    own = model.state_dict()
    for k, v in state.items():
        if k in own and own[k].shape == v.shape:
            own[k] = v
        elif k in own and own[k].shape[1:] == v.shape[1:] and own[k].shape[0] > v.shape[0]:
            own[k][: v.shape[0]] = v
    model.load_state_dict(own)


def train_segmentation(
    data: str | Path,
    out: Path,
    train_cfg: SegTrainConfig | None = None,
    model_cfg: SegNetConfig | None = None,
    resume: bool = True,
    progress: bool = True,
    stop_after: int | None = None,
) -> dict:
    """Train (or resume) SegNet on the scenes in ``data``; checkpoint in ``out/checkpoint``,
    final weights in ``out/model``. ``stop_after`` ends this run after that many iterations."""
    tc, mc = train_cfg or SegTrainConfig(), model_cfg or SegNetConfig()
    torch.set_num_threads(tc.threads)
    train_files, val_files = split_held_out(scene_files(data))
    torch.manual_seed(tc.seed)  # initialisation only
    ckpt = out / "checkpoint"
    tensors, meta, start = resume_point(ckpt, resume, "iteration")
    if meta is not None:
        mc = SegNetConfig.from_dict(meta["config"])
    model = SegNet(mc)
    if meta is None and tc.init_from:
        _init_from(model, tc.init_from)
    opt = torch.optim.AdamW(model.parameters(), lr=tc.lr, weight_decay=tc.weight_decay)
    if meta is not None:
        load_training_state(ckpt, model, opt, tensors, meta)
    train_images = load_images(train_files, mc, progress)
    val_images = load_images(val_files[: max(1, tc.val_images // 2)], mc, progress) if val_files else []
    out.mkdir(parents=True, exist_ok=True)
    log_path = out / "log.csv"
    if start == 0 or not log_path.exists():
        log_path.write_text(
            "iteration,loss,fg,centre,offset,boundary,val_object_f,val_overlap_f,val_boundary_f,seconds\n"
        )
    last = tc.iterations if stop_after is None else min(tc.iterations, start + stop_after)
    model.train()
    val: dict = meta.get("val", {}) if meta else {}
    t0 = time.time()
    bar = tqdm(range(start, last), desc="train segmentation", disable=not progress, initial=start, total=tc.iterations)
    for it in bar:
        set_cosine_lr(opt, tc.lr, it, tc.iterations)
        x, y = make_batch(train_images, tc, mc, np.random.default_rng([tc.seed, it]))
        loss, parts = segnet_loss(model(x), y, tc)
        opt.zero_grad()
        loss.backward()
        opt.step()
        bar.set_postfix(loss=f"{loss.item():.3f}")
        done = it + 1
        validating = done % tc.validate_every == 0 or done == tc.iterations
        if validating:
            val = validate(model, val_images, tc.noise) if val_images else {}
        if validating or done % 20 == 0:
            row = [done, loss.item(), parts["fg"], parts["centre"], parts["offset"], parts.get("boundary", "")]
            row += [val.get(k) for k in ("object_f", "overlap_f", "boundary_f")] if validating else ["", "", ""]
            with log_path.open("a", newline="") as f:
                csv.writer(f).writerow(row + [round(time.time() - t0, 1)])
        if done % tc.checkpoint_every == 0 or done == last:
            meta_out = {"model": "segnet", "config": mc.to_dict(), "train": asdict(tc), "iteration": done}
            save_training_state(ckpt, model, opt, {**meta_out, "val": val})
    if last < tc.iterations:
        return val
    finish_training(out, model, {"train": asdict(tc), "val": val, "data": str(data)}, val, log_path, "SegNet training")
    return val
