"""Checkpoints as safetensors + JSON (never pickle), written atomically.

A checkpoint folder holds ``model.safetensors`` and ``config.json``. Each file is written to a
temporary name and renamed, so a killed write leaves the previous checkpoint intact.
"""

from __future__ import annotations

import json
import os
import tempfile
from collections import defaultdict
from pathlib import Path

import torch
from safetensors import SafetensorError
from safetensors.torch import load_file, save_file

WEIGHTS, CONFIG = "model.safetensors", "config.json"


def _atomic(path: Path, write) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.close(fd)
    try:
        write(tmp)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def save_checkpoint(folder: str | Path, tensors: dict[str, torch.Tensor], meta: dict) -> None:
    folder = Path(folder)
    tensors = {k: v.detach().contiguous().cpu() for k, v in tensors.items()}
    _atomic(folder / WEIGHTS, lambda tmp: save_file(tensors, tmp))
    _atomic(folder / CONFIG, lambda tmp: Path(tmp).write_text(json.dumps(meta, indent=2) + "\n"))


def load_checkpoint(folder: str | Path) -> tuple[dict[str, torch.Tensor], dict]:
    folder = Path(folder)
    if not (folder / WEIGHTS).is_file() or not (folder / CONFIG).is_file():
        raise FileNotFoundError(f"no checkpoint in {folder}: expected {WEIGHTS} and {CONFIG}")
    try:
        meta = json.loads((folder / CONFIG).read_text())
    except json.JSONDecodeError as exc:
        raise ValueError(f"{folder / CONFIG} is not valid JSON: {exc}") from exc
    try:
        tensors = load_file(folder / WEIGHTS)
    except (SafetensorError, OSError, ValueError) as exc:
        raise ValueError(f"{folder / WEIGHTS} is corrupted or not a safetensors file: {exc}") from exc
    return tensors, meta


def optimizer_tensors(opt: torch.optim.Optimizer) -> tuple[dict, dict]:
    """Adam-style state as tensors (for safetensors) and plain numbers (for JSON)."""
    tensors, meta = {}, {}
    for k, st in opt.state_dict()["state"].items():
        for name, v in st.items():
            if torch.is_tensor(v):
                tensors[f"optim.{k}.{name}"] = v
            else:
                meta[f"{k}.{name}"] = v
    return tensors, meta


def load_optimizer(opt: torch.optim.Optimizer, tensors: dict, meta: dict) -> None:
    state = opt.state_dict()
    per: dict = defaultdict(dict)
    for key, v in tensors.items():
        _, k, name = key.split(".", 2)
        per[int(k)][name] = v
    for key, v in meta.items():
        k, name = key.split(".", 1)
        per[int(k)][name] = v
    state["state"] = dict(per)
    opt.load_state_dict(state)


def save_training_state(folder: str | Path, model: torch.nn.Module, opt: torch.optim.Optimizer, meta: dict) -> None:
    """Model and optimiser in one checkpoint (``model.*`` and ``optim.*`` tensors), so a killed
    run resumes exactly; ``meta`` (JSON) must say where training stands."""
    opt_tensors, opt_meta = optimizer_tensors(opt)
    tensors = {**{f"model.{k}": v for k, v in model.state_dict().items()}, **opt_tensors}
    save_checkpoint(folder, tensors, {**meta, "optimizer": opt_meta})


def load_training_state(
    folder: str | Path, model: torch.nn.Module, opt: torch.optim.Optimizer, tensors: dict, meta: dict
):
    """Restore what :func:`save_training_state` wrote (``tensors, meta`` from :func:`load_checkpoint`)."""
    model.load_state_dict({k[6:]: v for k, v in tensors.items() if k.startswith("model.")})
    load_optimizer(opt, {k: v for k, v in tensors.items() if k.startswith("optim.")}, meta["optimizer"])
