"""Deep Q-learning of PUSH and GRASP in simulated piles (paper §3.1, VPG's training loop).

Each iteration: observe the pile (camera RGB-D to heightmap, the target's mask), pick an
action epsilon-greedily from the masked Q-maps, execute it physically, reward it (1.0 when the
fingers hold the target, 0.5 for a push that changes the heightmap), and take one Adam step of
Huber loss on the executed pixel only, for this experience and a few replayed ones chosen by
prioritised replay. The Q-target is ``r + gamma * max Q(next)``; a pick ends its chain.

Training reads the simulator for rewards and target masks, as every simulated RL setup does;
the policy it produces sees heightmaps and masks only.

Resume is exact: checkpoints are taken between piles (pile ``i`` is rebuilt from its index),
and hold the network, the optimiser, the replay buffer and the random generator's state.
"""

from __future__ import annotations

import csv
import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from torch.nn import functional as F

from declutter.policies.pretrained import JsonConfig
from declutter.policies.push_grasp.configuration import PushGraspConfig
from declutter.policies.push_grasp.inputs import network_input
from declutter.policies.push_grasp.modeling import PushGraspNet
from declutter.policies.push_grasp.policy import FailedGraspMemory, PushGraspPolicy, action_masks
from declutter.simulation.objects import resolve_objects
from declutter.simulation.primitives import Primitives
from declutter.simulation.world import PhysicsBlowUp, World
from declutter.tasks.picking import PickTask, get_pile
from declutter.tasks.scene import SceneRejected
from declutter.training.checkpoint import load_optimizer, optimizer_tensors, save_checkpoint
from declutter.training.loop import finish_training, resume_point
from declutter.training.replay import PrioritizedReplay

# Running records behind the logged rates: grasps that held something, grasps that held the
# target, push (1) or grasp (0), pushes that changed the scene, losses, executed Q-values.
HISTORY = ("grasps", "picks", "pushes", "changes", "losses", "qs")
LOG_FIELDS = (
    "iteration",
    "grasp_success",
    "target_picks_per_grasp",
    "push_fraction",
    "push_change",
    "loss",
    "q_mean",
    "epsilon",
    "seconds",
)


@dataclass(frozen=True)
class PushGraspTrainConfig(JsonConfig):
    iterations: int = 6000
    seed: int = 0
    objects: str = "train"
    dense_fraction: float = 0.6  # the rest of the piles are sparse
    actions_per_pile: int = 15
    lr: float = 1e-4
    weight_decay: float = 2e-5
    # VPG's future discount is 0.5. With 0.2 the greedy policy got worse after ~800 iterations
    # (max over 0.5 M noisy cells inflates the bootstrapped targets); 0 learns the immediate
    # reward: a grasp's chance of holding the target, and whether a push moves things.
    gamma: float = 0.0
    epsilon_start: float = 0.5
    epsilon_end: float = 0.1
    epsilon_decay: int = 2000  # iterations of linear decay
    replay_capacity: int = 2500
    replay_samples: int = 4  # replayed experiences per iteration
    priority_alpha: float = 0.6
    grasp_reward: float = 1.0
    push_reward: float = 0.5
    change_height: float = 0.01  # m: a heightmap cell changed by more than this moved
    change_cells: int = 300  # that many changed 2 mm cells make a push count (VPG's threshold)
    checkpoint_every: int = 100  # iterations; taken at the next pile boundary
    snapshot_every: int = 500  # the policy at every this many iterations, kept in snapshots/
    log_every: int = 25
    window: int = 100  # grasps in the running success rate
    threads: int = 1

    def epsilon(self, iteration: int) -> float:
        f = min(1.0, iteration / max(1, self.epsilon_decay))
        return self.epsilon_start + f * (self.epsilon_end - self.epsilon_start)


def q_at(net: PushGraspNet, inputs: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
    """Q of each executed action (B, 4: head, rotation, row, col) under the current network."""
    out = net(inputs, actions[:, 1])
    b = torch.arange(len(actions))
    return out[b, actions[:, 0], actions[:, 2], actions[:, 3]]


def with_grasp_twins(inputs: torch.Tensor, actions: torch.Tensor, labels: torch.Tensor, rotations: int):
    """Add, for every grasp, the same grasp with the fingers swapped (rotation + half a turn)."""
    grasp = actions[:, 0] == 1
    if not grasp.any():
        return inputs, actions, labels
    twin = actions[grasp].clone()
    twin[:, 1] = (twin[:, 1] + rotations // 2) % rotations
    return torch.cat([inputs, inputs[grasp]]), torch.cat([actions, twin]), torch.cat([labels, labels[grasp]])


class _Observation:
    """One look at the pile: heightmap, target mask, network input and Q-maps."""

    def __init__(self, world: World, task: PickTask, policy: PushGraspPolicy):
        image = world.render()
        self.color, self.height = world.heightmap(image)
        self.mask = task.target_mask(image)
        self.ok = bool(self.mask.any())
        if self.ok:
            self.x = network_input(self.color, self.height, self.mask, policy.cfg)
            self.q = policy.net.eval().q_maps(self.x)

    def best_q(self, policy: PushGraspPolicy) -> float:
        push_ok, grasp_ok = action_masks(self.height, self.mask, policy.cfg, policy.workspace)
        valid = np.stack([np.broadcast_to(m, self.q.shape[1:]) for m in (push_ok, grasp_ok)])
        return float(np.where(valid, self.q.numpy(), -np.inf).max())


class PushGraspTrainer:
    def __init__(self, out: Path, cfg: PushGraspTrainConfig, model_cfg: PushGraspConfig, resume: bool):
        self.out, self.cfg = Path(out), cfg
        self.ckpt = self.out / "checkpoint"
        tensors, meta, self.iteration = resume_point(self.ckpt, resume, "iteration")
        if meta is not None:
            model_cfg = PushGraspConfig.from_dict(meta["model_config"])
        torch.manual_seed(cfg.seed)  # the initial weights; nothing else draws from torch
        self.net = PushGraspNet(model_cfg)
        self.policy = PushGraspPolicy(self.net)
        self.opt = torch.optim.Adam(self.net.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
        self.rng = np.random.default_rng(cfg.seed)
        self.history: dict[str, list] = {k: [] for k in HISTORY}
        self.pile_index, self.log_rows, self.elapsed = 0, [], 0.0
        self._t0: float | None = None  # start of this run, set by ``run``
        self.replay = PrioritizedReplay(cfg.replay_capacity, model_cfg.grid, cfg.priority_alpha)
        if meta is not None:
            self.net.load_state_dict({k[6:]: v for k, v in tensors.items() if k.startswith("model.")})
            load_optimizer(self.opt, {k: v for k, v in tensors.items() if k.startswith("optim.")}, meta["optimizer"])
            self.replay = PrioritizedReplay.from_state(tensors, meta["replay"], cfg.priority_alpha)
            self.rng.bit_generator.state = meta["rng"]
            self.pile_index, self.log_rows, self.history = meta["pile_index"], meta["log_rows"], meta["history"]
            self.elapsed = float(meta.get("elapsed_s", 0.0))
        self.world = World()
        self.pool = resolve_objects(cfg.objects)

    # ------------------------------------------------------------------ checkpoint
    def save(self) -> None:
        opt_tensors, opt_meta = optimizer_tensors(self.opt)
        replay_tensors, replay_meta = self.replay.state()
        tensors = {**{f"model.{k}": v for k, v in self.net.state_dict().items()}, **opt_tensors, **replay_tensors}
        meta = {
            "model": "push-grasp-training",
            "iteration": self.iteration,
            "pile_index": self.pile_index,
            "rng": self.rng.bit_generator.state,
            "history": {k: v[-self.cfg.window :] for k, v in self.history.items()},
            "log_rows": self.log_rows,
            "elapsed_s": self._seconds(),
            "model_config": self.net.config.to_dict(),
            "train_config": self.cfg.to_dict(),
            "optimizer": opt_meta,
            "replay": replay_meta,
        }
        save_checkpoint(self.ckpt, tensors, meta)
        # The policy so far, loadable with ``from_pretrained`` (eval-grasp --weights) mid-run.
        self.net.save_pretrained(
            self.out / "model", extra={"trained_by": "declutter train push-grasp", "iterations": self.iteration}
        )
        self._write_log()

    def _write_log(self) -> None:
        path = self.out / "log.csv"
        tmp = path.with_name(".log.csv.tmp")
        with tmp.open("w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=LOG_FIELDS)
            w.writeheader()
            w.writerows(self.log_rows)
        tmp.replace(path)

    # ------------------------------------------------------------------ learning
    def learn(self, x: torch.Tensor, action: tuple, label: float) -> float:
        """One Adam step on this experience and ``replay_samples`` replayed ones; returns its loss."""
        k = self.net.config.rotations
        act = torch.tensor([action])
        lab = torch.tensor([label], dtype=torch.float32)
        batch = self.replay.sample(self.cfg.replay_samples, self.rng)
        inputs, actions, labels = x, act, lab
        if batch is not None:
            inputs = torch.cat([x, batch.inputs])
            actions, labels = torch.cat([act, batch.actions]), torch.cat([lab, batch.labels])
        n = len(actions)
        inputs, actions, labels = with_grasp_twins(inputs, actions, labels, k)
        self.net.train()
        pred = q_at(self.net, inputs, actions)
        loss = F.smooth_l1_loss(pred, labels)
        self.opt.zero_grad()
        loss.backward()
        self.opt.step()
        errors = (pred[:n] - labels[:n]).detach().numpy()
        if batch is not None:
            self.replay.update(batch.index, errors[1:])
        self.replay.add(x, action, label, float(errors[0]))
        return float(loss.detach())

    # ------------------------------------------------------------------ the loop
    def run(self, progress: bool = True, stop_after: int | None = None) -> dict | None:
        """Train to ``cfg.iterations``; ``stop_after`` (tests) stops like a kill after that many
        iterations of this run, with no final save, and returns None."""
        from tqdm import tqdm

        cfg = self.cfg
        torch.set_num_threads(cfg.threads)
        writer = _tensorboard(self.out / "tensorboard")
        bar = tqdm(total=cfg.iterations, initial=self.iteration, desc="push-grasp", disable=not progress)
        last_ckpt, t0 = self.iteration, time.time()
        self._t0 = t0
        self._stop_at = None if stop_after is None else self.iteration + stop_after
        while self.iteration < cfg.iterations:
            if self.iteration - last_ckpt >= cfg.checkpoint_every:
                self.save()
                last_ckpt = self.iteration
            done = self._pile(bar, writer, t0)
            self.pile_index += 1
            if done:
                break
        bar.close()
        if self._stop_at is not None and self.iteration >= self._stop_at:
            return None
        if not self.log_rows or self.log_rows[-1]["iteration"] != self.iteration:
            self._log(writer, t0)
        self.save()
        if writer is not None:
            writer.close()
        metrics = {
            "iterations": self.iteration,
            "piles": self.pile_index,
            **(self.log_rows[-1] if self.log_rows else {}),
        }
        extra = {
            "trained_by": "declutter train push-grasp",
            "iterations": self.iteration,
            "train_config": cfg.to_dict(),
        }
        finish_training(self.out, self.net, extra, metrics, self.out / "log.csv", "push-grasp Q-learning")
        return metrics

    def _pile(self, bar, writer, t0) -> bool:
        """Play one pile until it is used up; True when the iteration budget is spent."""
        cfg = self.cfg
        pile = get_pile("dense" if self.rng.random() < cfg.dense_fraction else "sparse")
        task = PickTask(self.world, pile, self.pool)
        try:
            task.reset(cfg.seed, self.pile_index)
        except SceneRejected:
            return False
        prim = Primitives(self.world)
        self.memory = FailedGraspMemory(self.net.config)
        obs = _Observation(self.world, task, self.policy)
        try:
            for _ in range(cfg.actions_per_pile):
                if not obs.ok or self.iteration >= cfg.iterations or self.iteration == self._stop_at:
                    break
                obs = self._step(task, prim, obs)
                bar.update(1)
                if self.iteration % cfg.log_every == 0:
                    self._log(writer, t0)
        except PhysicsBlowUp:
            pass
        return self.iteration >= cfg.iterations or (self._stop_at is not None and self.iteration >= self._stop_at)

    def _step(self, task: PickTask, prim: Primitives, obs: _Observation) -> _Observation:
        cfg = self.cfg
        d = self.policy.decide(
            obs.color,
            obs.height,
            obs.mask,
            cfg.epsilon(self.iteration),
            self.rng,
            self.memory.excluded(task.target),
            obs.q,
        )
        self.memory.grasped(task.target, d, obs.height)
        reward, terminal = 0.0, False
        if d.primitive == "grasp":
            result = prim.grasp(d.x, d.y, d.yaw, d.z)
            held = task.held_body() if result.success else None
            picked = held is not None and held == task.target
            reward = cfg.grasp_reward if picked else 0.0
            self._record(grasps=int(held is not None), picks=int(picked), pushes=0)
            if held is not None:  # bookkeeping, not an action: the held object leaves the scene
                self.world.remove_object(held)
                prim.grasp_z = None
                self.world.robot.open_gripper(steps=10)
                prim.park()
            if picked:
                terminal = True
                task.retarget(self.rng)
        else:
            result = prim.push(d.x, d.y, d.yaw)
            self._record(pushes=1)
        self.world.settle(max_steps=240)
        nxt = _Observation(self.world, task, self.policy) if task.target is not None else None
        if nxt is not None:
            self.memory.update(nxt.height, holding=False)  # a held object has left the scene
        if d.primitive == "push" and nxt is not None:
            changed = np.abs(nxt.height - obs.height) > cfg.change_height
            # A push that shoves the target off the workspace earns nothing, however much it moved.
            moved = int(changed.sum()) > cfg.change_cells and task.target_available()
            reward = cfg.push_reward if moved else 0.0
            self._record(changes=int(reward > 0))
        if not terminal and nxt is not None and nxt.ok:
            label = reward + (cfg.gamma * nxt.best_q(self.policy) if cfg.gamma else 0.0)
        else:
            label = reward
        head = 1 if d.primitive == "grasp" else 0
        loss = self.learn(obs.x, (head, d.rotation, d.row, d.col), label)
        self._record(losses=loss, qs=d.q)
        self.iteration += 1
        if self.iteration % cfg.snapshot_every == 0:
            self.net.save_pretrained(
                self.out / "snapshots" / f"it{self.iteration:05d}", extra={"iterations": self.iteration}
            )
        if nxt is None:
            nxt = obs
            nxt.ok = False
        return nxt

    def _seconds(self) -> float:
        """Training wall time over every run so far (up to the checkpoint this run resumed from)."""
        return self.elapsed + (time.time() - self._t0 if self._t0 is not None else 0.0)

    def _record(self, **values) -> None:
        for k, v in values.items():
            self.history[k] = (self.history[k] + [v])[-self.cfg.window :]

    def _log(self, writer, t0) -> None:
        h, n = self.history, self.cfg.log_every

        def mean(values):
            return round(float(np.mean(values)), 4) if values else ""

        row = {
            "iteration": self.iteration,
            "grasp_success": mean(h["grasps"]),
            "target_picks_per_grasp": mean(h["picks"]),
            "push_fraction": mean(h["pushes"]),
            "push_change": mean(h["changes"]),
            "loss": mean(h["losses"][-n:]),
            "q_mean": mean(h["qs"][-n:]),
            "epsilon": round(self.cfg.epsilon(self.iteration), 4),
            "seconds": round(self._seconds(), 1),
        }
        self.log_rows.append(row)
        if writer is not None:
            for k, v in row.items():
                if k != "iteration" and v != "":
                    writer.add_scalar(k, float(v), self.iteration)


def _tensorboard(folder: Path):
    """A TensorBoard writer if the ``tensorboard`` package is installed, else None."""
    try:
        from torch.utils.tensorboard import SummaryWriter
    except ImportError:
        return None
    return SummaryWriter(str(folder))


def train_push_grasp(
    out: str | Path,
    cfg: PushGraspTrainConfig,
    model_cfg: PushGraspConfig | None = None,
    resume: bool = False,
    progress: bool = True,
    stop_after: int | None = None,
) -> dict | None:
    """Train (or resume) into ``out``: checkpoint/, log.csv, curves.png, model/ and metrics.json."""
    if cfg.iterations < 0:
        raise ValueError(f"iterations must be >= 0, got {cfg.iterations}")
    if not math.isfinite(cfg.lr) or cfg.lr <= 0:
        raise ValueError(f"learning rate must be positive, got {cfg.lr}")
    trainer = PushGraspTrainer(Path(out), cfg, model_cfg or PushGraspConfig(), resume)
    return trainer.run(progress, stop_after)
