"""Success check and episode metrics, read from ground truth after (or during) an episode."""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np

from declutter.simulation.world import World
from declutter.tasks.scene import Episode, blocks

COMPLETION_RADIUS = 0.05  # metres: a target counts as placed within this of its goal
AT_GOAL_RADIUS = 0.02  # for the planning-step lower bound: a target needs no move
AT_GOAL_YAW_DEG = 15.0


def yaw_error_deg(yaw: float, goal_yaw: float, symmetry_order: int) -> float:
    """Smallest planar rotation between two yaws modulo the object's symmetry, in degrees.

    ``symmetry_order`` 1 = none, n = n-fold; 0 (continuous) returns nan: no rotation error.
    """
    if symmetry_order == 0:
        return math.nan
    period = 2 * math.pi / symmetry_order
    d = (yaw - goal_yaw) % period
    return math.degrees(min(d, period - d))


def target_errors(world: World, ep: Episode, body: int) -> tuple[float, float]:
    """(position error in metres, yaw error in degrees or nan)."""
    pose, goal = world.planar_pose(body), ep.goal_poses[body]
    dist = math.hypot(pose.x - goal.x, pose.y - goal.y)
    return dist, yaw_error_deg(pose.yaw, goal.yaw, ep.model_of(body).symmetry_order)


def target_done(world: World, ep: Episode, body: int) -> bool:
    """Close enough that a careful agent would not move it again."""
    dist, rot = target_errors(world, ep, body)
    return dist < AT_GOAL_RADIUS and not (rot > AT_GOAL_YAW_DEG)


def is_complete(world: World, ep: Episode) -> bool:
    """Every target within 5 cm of its goal and every non-target in the bin."""
    return all(target_errors(world, ep, b)[0] < COMPLETION_RADIUS for b in ep.targets) and all(
        world.in_bin(b) for b in ep.non_targets
    )


def min_feedback_vertex_set(nodes: list[int], edges: set[tuple[int, int]]) -> int:
    """Size of the smallest vertex set whose removal leaves the digraph acyclic (exact)."""
    nodes = [n for n in nodes if any(n in e for e in edges)]

    def acyclic(keep: set[int]) -> bool:
        indeg = {n: 0 for n in keep}
        for a, b in edges:
            if a in keep and b in keep:
                indeg[b] += 1
        queue = [n for n, d in indeg.items() if d == 0]
        seen = 0
        while queue:
            n = queue.pop()
            seen += 1
            for a, b in edges:
                if a == n and b in keep:
                    indeg[b] -= 1
                    if indeg[b] == 0:
                        queue.append(b)
        return seen == len(keep)

    for size in range(len(nodes) + 1):
        for removed in itertools.combinations(nodes, size):
            if acyclic(set(nodes) - set(removed)):
                return size
    return len(nodes)


def blocking_edges(world: World, ep: Episode, movers: list[int]) -> set[tuple[int, int]]:
    """Edge (a, b): target ``b`` lies on target ``a``'s goal, so ``a`` waits for ``b``."""
    return {(a, b) for a in movers for b in movers if a != b and blocks(world, ep, b, a)}


def planning_step_lower_bound(world: World, ep: Episode) -> int:
    """Targets not yet at goal + non-targets not in the bin + forced buffer moves."""
    movers = [b for b in ep.targets if not target_done(world, ep, b)]
    non_targets = [b for b in ep.non_targets if not world.in_bin(b)]
    return len(movers) + len(non_targets) + min_feedback_vertex_set(movers, blocking_edges(world, ep, movers))


@dataclass
class EpisodeMetrics:
    completed: bool
    position_error_cm: float
    rotation_error_deg: float
    targets_placed: int
    targets: int
    non_targets_in_bin: int
    non_targets: int
    objects_lost: int


def episode_metrics(world: World, ep: Episode) -> EpisodeMetrics:
    errs = [target_errors(world, ep, b) for b in ep.targets]
    rot = [r for _, r in errs if not math.isnan(r)]
    return EpisodeMetrics(
        completed=is_complete(world, ep),
        position_error_cm=float(np.mean([d for d, _ in errs]) * 100) if errs else 0.0,
        rotation_error_deg=float(np.mean(rot)) if rot else math.nan,
        targets_placed=int(sum(d < COMPLETION_RADIUS for d, _ in errs)),
        targets=len(ep.targets),
        non_targets_in_bin=int(sum(world.in_bin(b) for b in ep.non_targets)),
        non_targets=len(ep.non_targets),
        objects_lost=int(sum(world.lost(b) for b in ep.bodies)),
    )


def unfinished_objects(world: World, ep: Episode) -> list[dict]:
    """For failure analysis: each target off its goal and each non-target out of the bin."""
    out = []
    for body, model in zip(ep.bodies, ep.models):
        if body in ep.goal_poses:
            dist, _ = target_errors(world, ep, body)
            if dist < COMPLETION_RADIUS:
                continue
        elif world.in_bin(body):
            continue
        out.append(
            {
                "object": model.name,
                "target": body in ep.goal_poses,
                "tipped": world.tilt_deg(body) > 45.0,
                "lost": world.lost(body),
                "in_workspace": world.in_workspace(body),
            }
        )
    return out
