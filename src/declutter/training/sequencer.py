"""Train SimGNN on exact-GED graph pairs (``declutter train sequencer``).

Loss: binary cross-entropy between the predicted and the true similarity
exp(-GED / ((|G1| + |G2|) / 2)), the paper's cross-entropy. Resumable: the model, the Adam
state and the epoch counter are checkpointed (safetensors + JSON) after every epoch, and each
epoch's shuffle and slot permutations are drawn from ``Generator([seed, epoch])``, so a
killed run continues exactly where it stopped.
"""

from __future__ import annotations

import csv
import math
import time
from collections import defaultdict
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from declutter.agents.sequencers.graph import ged_similarity
from declutter.policies.simgnn import SimGNN, SimGNNConfig, encode_pair
from declutter.policies.simgnn.alignment import align
from declutter.policies.simgnn.modeling import batch_graphs, batch_mappings, graph_features
from declutter.training.checkpoint import load_training_state, save_training_state
from declutter.training.graph_pairs import GraphPair, load_pairs
from declutter.training.loop import finish_training, resume_point, set_cosine_lr

RANK_LOSSES = ("difference", "logistic", "listwise")


@dataclass
class SequencerTrainConfig:
    epochs: int = 150
    batch_size: int = 64
    lr: float = 2e-3
    weight_decay: float = 5e-4
    seed: int = 0
    # Besides the paper's cross-entropy, a term on the candidates of one sequencing decision:
    # the sequencer only uses which candidate scores highest, and their similarities often
    # differ by less than the regression error. "difference" (the squared error of candidate
    # differences) keeps the regression calibrated; "logistic" ranking, used before, pulled the
    # held-out MSE from 5e-4 to 7e-3 (README, SimGNN).
    rank_weight: float = 100.0
    rank_loss: str = "difference"
    # "listwise": a softmax over one decision's candidates of their predicted distances, against
    # the exact-GED best ones (``listwise_loss``); ``rank_temperature`` is in GED units.
    rank_temperature: float = 0.5
    # Start from these SimGNN weights (a fine-tune) instead of a fresh initialisation; their
    # config replaces ``train_sequencer``'s ``model_cfg``.
    init_from: str | None = None

    def __post_init__(self):
        if self.rank_loss not in RANK_LOSSES:
            raise ValueError(f"unknown rank_loss {self.rank_loss!r}; choose {', '.join(RANK_LOSSES)}")
        if self.rank_temperature <= 0:
            raise ValueError(f"rank_temperature must be > 0, not {self.rank_temperature}")


def _batch(pairs: list[GraphPair], cfg: SimGNNConfig, rng: np.random.Generator | None, aligned: dict | None = None):
    """``aligned``: a cache of each pair's :func:`align` (the same every epoch), by ``id``."""
    g1s, g2s, x1, x2, y, extra, alignments = [], [], [], [], [], [], []
    for p in pairs:
        g1, g2 = p.graphs()
        al = None
        if cfg.alignment_features:
            al = aligned.get(id(p)) if aligned is not None else None
            if al is None:
                al = align(g1, g2)
                if aligned is not None:
                    aligned[id(p)] = al
        a, b = encode_pair(g1, g2, cfg, rng, alignment=al)
        extra.append(graph_features(g1, g2, cfg, al))
        alignments.append(al)
        g1s.append(g1.adjacency)
        g2s.append(g2.adjacency)
        x1.append(a)
        x2.append(b)
        y.append(ged_similarity(p.ged, len(g1), len(g2)))
    b1, b2 = batch_graphs(x1, g1s), batch_graphs(x2, g2s)
    mapping = batch_mappings(alignments, b1[0].shape[1], b2[0].shape[1]) if cfg.cross_messages else None
    return b1, b2, torch.from_numpy(np.stack(extra)), torch.tensor(y, dtype=torch.float32), mapping


def _decision_batches(pairs: list[GraphPair], batch_size: int, rng: np.random.Generator) -> list[list[int]]:
    """Batches of whole decisions (all pairs of one scene state), in random order."""
    groups: dict = defaultdict(list)
    for k, p in enumerate(pairs):
        groups[(p.scene, p.state)].append(k)
    keys = list(groups)
    batches, cur = [], []
    for g in rng.permutation(len(keys)):
        cur += groups[keys[g]]
        if len(cur) >= batch_size:
            batches.append(cur)
            cur = []
    if cur:
        batches.append(cur)
    return batches


def difference_loss(logits: torch.Tensor, y: torch.Tensor, group: torch.Tensor) -> torch.Tensor:
    """Mean squared error of the similarity differences between candidates of one group: the
    sequencer compares candidates, and unlike a logistic ranking term this one is zero at the
    true similarities, so it does not pull the regression off them."""
    same = (group[:, None] == group[None, :]) & ~torch.eye(len(y), dtype=torch.bool)
    if not same.any():
        return logits.sum() * 0.0
    p = torch.sigmoid(logits)
    err = (p[:, None] - p[None, :]) - (y[:, None] - y[None, :])
    return err[same].pow(2).mean()


def ranking_loss(logits: torch.Tensor, y: torch.Tensor, group: torch.Tensor) -> torch.Tensor:
    """Mean softplus(-(s_i - s_j)) over pairs of one group where candidate i is truly better."""
    better = (group[:, None] == group[None, :]) & (y[:, None] > y[None, :] + 1e-6)
    if not better.any():
        return logits.sum() * 0.0
    diff = logits[:, None] - logits[None, :]
    return torch.nn.functional.softplus(-diff[better]).mean()


def listwise_loss(
    logits: torch.Tensor, ged: torch.Tensor, mean_size: torch.Tensor, group: torch.Tensor, temperature: float
) -> torch.Tensor:
    """Cross-entropy of a softmax over each group's predicted distances (read off the predicted
    similarity, -mean_size * log p) against the uniform distribution over its exact-GED best
    candidates: what the sequencer does with the scores is pick the best one, and a distance
    gap of one edit among twenty vertices is a similarity gap the regression alone blurs."""
    distance = -mean_size * torch.nn.functional.logsigmoid(logits)
    losses = []
    for g in torch.unique(group):
        members = group == g
        if int(members.sum()) < 2:
            continue
        d, true = distance[members], ged[members]
        best = (true == true.min()).float()
        losses.append(-(best / best.sum() * torch.log_softmax(-d / temperature, 0)).sum())
    if not losses:
        return logits.sum() * 0.0
    return torch.stack(losses).mean()


def _rank_term(
    tc: SequencerTrainConfig, logits: torch.Tensor, y: torch.Tensor, group: torch.Tensor, chunk: list[GraphPair]
) -> torch.Tensor:
    """``tc.rank_loss`` over the candidates of each decision in the batch."""
    if tc.rank_loss == "listwise":
        ged = torch.tensor([float(p.ged) for p in chunk])
        size = torch.tensor([(len(p.labels1) + len(p.labels2)) / 2 for p in chunk])
        return listwise_loss(logits, ged, size, group, tc.rank_temperature)
    return {"difference": difference_loss, "logistic": ranking_loss}[tc.rank_loss](logits, y, group)


def evaluate_pairs(model: SimGNN, pairs: list[GraphPair], batch_size: int = 256, aligned: dict | None = None) -> dict:
    """Similarity MSE and how often the model's pick is an exact-GED pick, per decision."""
    model.eval()
    preds, truth = [], []
    with torch.no_grad():
        for i in range(0, len(pairs), batch_size):
            g1, g2, extra, y, mapping = _batch(pairs[i : i + batch_size], model.config, None, aligned)
            preds.append(torch.sigmoid(model(g1, g2, extra, mapping)))
            truth.append(y)
    pred = torch.cat(preds).numpy() if preds else np.zeros(0)
    true = torch.cat(truth).numpy() if truth else np.zeros(0)
    decisions = defaultdict(list)
    for k, p in enumerate(pairs):
        if p.removed is not None:
            decisions[(p.scene, p.state)].append(k)
    agree = [true[ks][int(np.argmax(pred[ks]))] >= true[ks].max() - 1e-9 for ks in decisions.values() if len(ks) > 1]
    return {
        "mse": float(np.mean((pred - true) ** 2)) if len(pred) else math.nan,
        "pick_agreement": float(np.mean(agree)) if agree else math.nan,
        "decisions": len(agree),
        "pairs": len(pairs),
    }


def train_sequencer(
    data: Path,
    out: Path,
    train_cfg: SequencerTrainConfig | None = None,
    model_cfg: SimGNNConfig | None = None,
    resume: bool = True,
    progress: bool = True,
    stop_after: int | None = None,
) -> dict:
    """Train (or continue training) SimGNN on ``data`` (pairs.jsonl); checkpoints in ``out``.

    ``stop_after`` ends this run after that many epochs (as a kill would); resuming continues
    the same schedule."""
    tc, mc = train_cfg or SequencerTrainConfig(), model_cfg or SimGNNConfig()
    pairs = load_pairs(data)
    train = [p for p in pairs if not p.test]
    test = [p for p in pairs if p.test]
    if not train:
        raise ValueError(f"{data} holds no training pairs")
    torch.manual_seed(tc.seed)  # parameter initialisation only; training draws from its generators
    model = SimGNN.from_pretrained(tc.init_from) if tc.init_from else SimGNN(mc)
    opt = torch.optim.Adam(model.parameters(), lr=tc.lr, weight_decay=tc.weight_decay)
    ckpt = out / "checkpoint"
    tensors, meta, start = resume_point(ckpt, resume, "epoch")
    if meta is not None:
        model = SimGNN(SimGNNConfig.from_dict(meta["config"]))
        opt = torch.optim.Adam(model.parameters(), lr=tc.lr, weight_decay=tc.weight_decay)
        load_training_state(ckpt, model, opt, tensors, meta)
    log_path = out / "log.csv"
    out.mkdir(parents=True, exist_ok=True)
    if start == 0:
        log_path.write_text("epoch,train_loss,test_mse,pick_agreement,seconds\n")
    loss_fn = torch.nn.BCEWithLogitsLoss()
    aligned: dict = {}  # each pair's alignment, computed in its first epoch
    result: dict = {}
    last = tc.epochs if stop_after is None else min(tc.epochs, stop_after)
    for epoch in range(start, last):
        t0 = time.time()
        model.train()
        rng = np.random.default_rng([tc.seed, epoch])
        set_cosine_lr(opt, tc.lr, epoch, tc.epochs)
        losses = []
        batches = _decision_batches(train, tc.batch_size, rng)
        for idx in tqdm(batches, desc=f"epoch {epoch + 1}/{tc.epochs}", disable=not progress, leave=False):
            chunk = [train[k] for k in idx]
            g1, g2, extra, y, mapping = _batch(chunk, model.config, rng, aligned)
            logits = model(g1, g2, extra, mapping)
            loss = loss_fn(logits, y)
            if tc.rank_weight > 0:
                # Only candidates (a removed object) compete; the state's own pair does not.
                group = torch.tensor(
                    [hash((p.scene, p.state)) if p.removed is not None else -1 - i for i, p in enumerate(chunk)]
                )
                loss = loss + tc.rank_weight * _rank_term(tc, logits, y, group, chunk)
            opt.zero_grad()
            loss.backward()
            opt.step()
            losses.append(float(loss.detach()))
        result = evaluate_pairs(model, test, aligned=aligned)
        with log_path.open("a", newline="") as f:
            csv.writer(f).writerow(
                [epoch + 1, np.mean(losses), result["mse"], result["pick_agreement"], round(time.time() - t0, 1)]
            )
        meta = {
            "model": "simgnn",
            "config": model.config.to_dict(),
            "train": asdict(tc),
            "epoch": epoch + 1,
            "test": result,
        }
        save_training_state(ckpt, model, opt, meta)
        if progress:
            print(
                f"epoch {epoch + 1}: loss {np.mean(losses):.4f} test mse {result['mse']:.2e} pick {result['pick_agreement']:.3f}"
            )
    if last < tc.epochs:
        return result
    extra = {"train": asdict(tc), "epochs": tc.epochs, "test": result, "data": str(data)}
    finish_training(out, model, extra, result)
    return result
