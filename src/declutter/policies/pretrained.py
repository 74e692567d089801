"""What every shipped network shares: a dataclass config that round-trips through JSON, and
``save_pretrained`` / ``from_pretrained`` over a safetensors + JSON folder (LeRobot style)."""

from __future__ import annotations

from dataclasses import asdict, fields
from pathlib import Path


class JsonConfig:
    """Mixin for frozen dataclass configs: ``to_dict`` / ``from_dict`` (tuples restored)."""

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict):
        names = {f.name: f for f in fields(cls)}
        unknown = set(d) - set(names)
        if unknown:
            raise ValueError(f"unknown {cls.__name__} keys {sorted(unknown)}")
        d = {k: tuple(v) if isinstance(v, list) else v for k, v in d.items()}
        return cls(**d)


class Pretrained:
    """Mixin for ``nn.Module`` s with a ``config``: ``model_type`` names them in config.json."""

    model_type = "model"
    config_class: type = JsonConfig

    def save_pretrained(self, folder: str | Path, extra: dict | None = None) -> None:
        from declutter.training.checkpoint import save_checkpoint

        meta = {"model": self.model_type, "config": self.config.to_dict(), **(extra or {})}
        save_checkpoint(folder, self.state_dict(), meta)

    @classmethod
    def from_pretrained(cls, folder: str | Path):
        import torch

        from declutter.training.checkpoint import load_checkpoint

        state, meta = load_checkpoint(folder)
        if meta.get("model") != cls.model_type:
            raise ValueError(f"{folder} holds a {meta.get('model')!r} checkpoint, not a {cls.__name__}")
        model = cls(cls.config_class.from_dict(meta["config"]))
        try:
            model.load_state_dict(state)
        except RuntimeError as exc:
            raise ValueError(
                f"{folder}: weights do not fit the {cls.__name__} architecture in its config.json: {exc}"
            ) from exc
        # oneDNN runs convolutions 1.3-2x faster on CPU with channels-last weights (the grasp
        # network's trunk 0.50 -> 0.36 s for 16 rotations, SegNet 0.16 -> 0.07 s; session 18);
        # outputs agree to 1e-4. It only touches 4-D weights, so other models are unchanged.
        return model.eval().to(memory_format=torch.channels_last)
