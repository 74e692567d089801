"""What every trainer here does the same way: a resumable step count, a cosine learning rate
that is a function of the step alone (so a resumed run follows the same schedule), and the
final weights, curves and metrics written beside the checkpoint."""

from __future__ import annotations

import json
import math
from pathlib import Path

import torch

from declutter.training.checkpoint import load_checkpoint


def set_cosine_lr(opt: torch.optim.Optimizer, base_lr: float, step: int, total: int) -> None:
    for group in opt.param_groups:
        group["lr"] = base_lr * 0.5 * (1.0 + math.cos(math.pi * step / total))


def resume_point(ckpt: Path, resume: bool, step_key: str) -> tuple[dict, dict | None, int]:
    """(tensors, meta, step reached) of the checkpoint in ``ckpt``; ({}, None, 0) to start afresh."""
    if resume and (ckpt / "config.json").exists():
        tensors, meta = load_checkpoint(ckpt)
        return tensors, meta, int(meta[step_key])
    return {}, None, 0


def finish_training(
    out: Path, model, extra: dict, metrics: dict, log_path: Path | None = None, title: str = ""
) -> None:
    """Final weights in ``out/model`` (``extra`` joins their config.json), ``out/metrics.json``,
    and, given ``log_path``, its curves as ``out/curves.png``."""
    from declutter.training.curves import plot_log

    model.eval()
    model.save_pretrained(out / "model", extra=extra)
    if log_path is not None:
        plot_log(log_path, out / "curves.png", title)
    (out / "metrics.json").write_text(json.dumps(metrics, indent=2) + "\n")
