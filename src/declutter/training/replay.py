"""Prioritised experience replay for the push/grasp Q-learner, saved as safetensors + JSON.

Experiences are stored compactly on the network grid (colour as bytes, height as float16,
mask as bytes), so a few thousand of them fit in memory and in a resumable checkpoint.
Sampling is proportional to ``(|TD error| + eps) ** alpha`` (Schaul et al.; VPG replays the
experiences its network got most wrong).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch


@dataclass
class Batch:
    inputs: torch.Tensor  # (B, 5, grid, grid)
    actions: torch.Tensor  # (B, 4) head, rotation, row, col
    labels: torch.Tensor  # (B,)
    index: np.ndarray  # replay slots, for priority updates


class PrioritizedReplay:
    def __init__(self, capacity: int, grid: int, alpha: float = 0.6, eps: float = 0.05):
        self.capacity, self.grid, self.alpha, self.eps = capacity, grid, alpha, eps
        self.color = torch.zeros((capacity, 3, grid, grid), dtype=torch.uint8)
        self.height = torch.zeros((capacity, grid, grid), dtype=torch.float16)
        self.mask = torch.zeros((capacity, grid, grid), dtype=torch.uint8)
        self.actions = torch.zeros((capacity, 4), dtype=torch.int64)
        self.labels = torch.zeros(capacity, dtype=torch.float32)
        self.priority = torch.zeros(capacity, dtype=torch.float32)
        self.size = 0
        self.next = 0

    def __len__(self) -> int:
        return self.size

    def add(self, x: torch.Tensor, action: tuple[int, int, int, int], label: float, error: float) -> int:
        """Store network input ``x`` (1, 5, grid, grid), its action and Q-target; returns the slot."""
        i = self.next
        self.color[i] = ((x[0, :3] + 0.5) * 255.0).round().clamp(0, 255).to(torch.uint8)
        self.height[i] = x[0, 3].to(torch.float16)
        self.mask[i] = (x[0, 4] > 0.5).to(torch.uint8)
        self.actions[i] = torch.tensor(action)
        self.labels[i] = float(label)
        self.priority[i] = (abs(float(error)) + self.eps) ** self.alpha
        self.next = (i + 1) % self.capacity
        self.size = min(self.size + 1, self.capacity)
        return i

    def inputs(self, index: np.ndarray) -> torch.Tensor:
        idx = torch.as_tensor(index)
        color = self.color[idx].float() / 255.0 - 0.5
        return torch.cat([color, self.height[idx, None].float(), self.mask[idx, None].float()], dim=1)

    def sample(self, n: int, rng: np.random.Generator) -> Batch | None:
        if self.size == 0 or n <= 0:
            return None
        p = self.priority[: self.size].double().numpy()
        index = rng.choice(self.size, size=min(n, self.size), replace=False, p=p / p.sum())
        return Batch(self.inputs(index), self.actions[index].clone(), self.labels[index].clone(), index)

    def update(self, index: np.ndarray, errors: np.ndarray) -> None:
        self.priority[torch.as_tensor(index)] = torch.as_tensor(
            (np.abs(errors) + self.eps) ** self.alpha, dtype=torch.float32
        )

    # ------------------------------------------------------------- persistence
    FIELDS = ("color", "height", "mask", "actions", "labels", "priority")

    def state(self) -> tuple[dict[str, torch.Tensor], dict]:
        """Tensors (``replay.*``) and JSON numbers that :meth:`from_state` restores exactly."""
        n = max(self.size, 1)  # safetensors holds no empty tensors: keep a zero row, size says 0
        tensors = {f"replay.{k}": getattr(self, k)[:n].clone() for k in self.FIELDS}
        meta = {"capacity": self.capacity, "grid": self.grid, "size": self.size, "next": self.next}
        return tensors, meta

    @classmethod
    def from_state(cls, tensors: dict, meta: dict, alpha: float = 0.6, eps: float = 0.05) -> PrioritizedReplay:
        buf = cls(int(meta["capacity"]), int(meta["grid"]), alpha, eps)
        n = int(meta["size"])
        for name in cls.FIELDS:
            getattr(buf, name)[:n] = tensors[f"replay.{name}"][:n]
        buf.size, buf.next = n, int(meta["next"])
        return buf
