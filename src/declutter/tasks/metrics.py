"""Success check and episode metrics, read from ground truth after (or during) an episode."""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import linear_sum_assignment

from declutter.simulation.world import World
from declutter.tasks.scene import Episode, blocks

COMPLETION_RADIUS = 0.05  # metres: a target counts as placed within this of its goal
TIPPED_DEG = 45.0  # an object tilted past this from how it started lies tipped over (for the records)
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


def quaternion_matrix(quat) -> np.ndarray:
    """3x3 rotation of a unit quaternion in PyBullet's (x, y, z, w) order."""
    x, y, z, w = np.asarray(quat, dtype=float) / np.linalg.norm(quat)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def planar_rotation_error_deg(points: np.ndarray, now, goal, symmetry_order: int) -> float:
    """Planar rotation between an object's pose now and at its goal, modulo its symmetry, in degrees:
    the turn about the vertical that best carries the table-plane shadow of its body points
    ``points`` (n, 3) as it lies now onto their shadow at the goal (2D Procrustes with known
    correspondences; ``now``, ``goal``: quaternions). For an object resting as at its goal it is
    :func:`yaw_error_deg` of the yaws, exactly for a pure turn. For one that landed upside down
    the yaw of its x axis says nothing (a flip about any level axis is a mirror of that yaw):
    a spoon that landed upside down, its footprint within 1 degree of its goal's, had an x-axis
    yaw 38 degrees off (rot episode 0, session 25; a mesh's x axis need not lie along its handle). Symmetry turns are about the
    body's own vertical (z) axis, as ``ObjectModel.symmetry`` states them."""
    if symmetry_order == 0:
        return math.nan
    pts = np.asarray(points, dtype=float)
    a = (pts @ quaternion_matrix(now).T)[:, :2]
    a = a - a.mean(axis=0)
    g = quaternion_matrix(goal)
    best = math.inf
    for k in range(symmetry_order):
        t = 2 * math.pi * k / symmetry_order
        turn = np.array([[math.cos(t), -math.sin(t), 0.0], [math.sin(t), math.cos(t), 0.0], [0.0, 0.0, 1.0]])
        b = (pts @ (g @ turn).T)[:, :2]
        b = b - b.mean(axis=0)
        cross = float(np.sum(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]))
        dot = float(np.sum(a * b))
        best = min(best, abs(math.atan2(cross, dot)))
    return math.degrees(best)


def target_errors(world: World, ep: Episode, body: int) -> tuple[float, float]:
    """(position error in metres, x-axis yaw error in degrees or nan): the oracle's "needs no move"
    and the lower bound's. Scores use :func:`filled_errors`."""
    pose, goal = world.planar_pose(body), ep.goal_poses[body]
    dist = math.hypot(pose.x - goal.x, pose.y - goal.y)
    return dist, yaw_error_deg(pose.yaw, goal.yaw, ep.model_of(body).symmetry_order)


def goal_fillers(world: World, ep: Episode) -> dict[int, int]:
    """Target body -> the body that fills its goal. Copies of one model are interchangeable (no
    image tells which copy the goal shows), so each model's goals go to its copies: most goals
    within the completion radius first, then the least total distance. Without copies every
    target fills its own goal."""
    out: dict[int, int] = {}
    by_model: dict[str, list[int]] = {}
    for body, model in zip(ep.bodies, ep.models):
        by_model.setdefault(model.name, []).append(body)
    for copies in by_model.values():
        owners = [b for b in copies if b in ep.goal_poses]
        if len(copies) == 1 or not owners:
            out.update({b: b for b in owners})
            continue
        poses = [world.planar_pose(b) for b in copies]
        cost = np.empty((len(owners), len(copies)))
        for i, o in enumerate(owners):
            g = ep.goal_poses[o]
            for j, q in enumerate(poses):
                d = math.hypot(q.x - g.x, q.y - g.y)
                cost[i, j] = d + (100.0 if d >= COMPLETION_RADIUS else 0.0)
        rows, cols = linear_sum_assignment(cost)
        out.update({owners[i]: copies[j] for i, j in zip(rows, cols)})
    return out


def filled_errors(world: World, ep: Episode, fillers: dict[int, int] | None = None) -> dict[int, tuple[float, float]]:
    """Target body -> (position error m, planar rotation error deg or nan, see
    :func:`planar_rotation_error_deg`) of whatever fills its goal."""
    fillers = fillers if fillers is not None else goal_fillers(world, ep)
    out = {}
    for owner, body in fillers.items():
        pose, goal = world.planar_pose(body), ep.goal_poses[owner]
        dist = math.hypot(pose.x - goal.x, pose.y - goal.y)
        points = world.objects[body].collision_points()
        rot = planar_rotation_error_deg(
            points, world.pose(body)[1], ep.goal_orientation(owner), ep.model_of(body).symmetry_order
        )
        out[owner] = (dist, rot)
    return out


def target_done(world: World, ep: Episode, body: int) -> bool:
    """Close enough that a careful agent would not move it again."""
    dist, rot = target_errors(world, ep, body)
    return dist < AT_GOAL_RADIUS and not (rot > AT_GOAL_YAW_DEG)


def is_complete(world: World, ep: Episode) -> bool:
    """Every goal filled within 5 cm by its object (or a copy of it) and every other object in
    the bin."""
    fillers = goal_fillers(world, ep)
    return _complete(world, ep, fillers, filled_errors(world, ep, fillers))


def _complete(world: World, ep: Episode, fillers: dict[int, int], errs: dict[int, tuple[float, float]]) -> bool:
    used = set(fillers.values())
    return all(d < COMPLETION_RADIUS for d, _ in errs.values()) and all(
        world.in_bin(b) for b in ep.bodies if b not in used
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
    """Errors of whatever fills each goal (copies of a model are interchangeable, see
    :func:`goal_fillers`); the objects that fill no goal count as the non-targets."""
    fillers = goal_fillers(world, ep)
    by_goal = filled_errors(world, ep, fillers)
    errs = list(by_goal.values())
    rot = [r for _, r in errs if not math.isnan(r)]
    rest = [b for b in ep.bodies if b not in set(fillers.values())]
    return EpisodeMetrics(
        completed=_complete(world, ep, fillers, by_goal),
        position_error_cm=float(np.mean([d for d, _ in errs]) * 100) if errs else 0.0,
        rotation_error_deg=float(np.mean(rot)) if rot else math.nan,
        targets_placed=int(sum(d < COMPLETION_RADIUS for d, _ in errs)),
        targets=len(ep.targets),
        non_targets_in_bin=int(sum(world.in_bin(b) for b in rest)),
        non_targets=len(rest),
        objects_lost=int(sum(world.lost(b) for b in ep.bodies)),
    )


def placements(world: World, ep: Episode) -> list[dict]:
    """For error analysis: per goal, the model that should fill it and the errors of what does."""
    fillers = goal_fillers(world, ep)
    out = []
    for owner, (dist, rot) in filled_errors(world, ep, fillers).items():
        body, goal = fillers[owner], ep.goal_poses[owner]
        x_axis = yaw_error_deg(world.planar_pose(body).yaw, goal.yaw, ep.model_of(body).symmetry_order)
        out.append(
            {
                "object": ep.model_of(owner).name,
                "position_error_cm": round(dist * 100, 2),
                "rotation_error_deg": None if math.isnan(rot) else round(rot, 1),
                "x_axis_yaw_error_deg": None if math.isnan(x_axis) else round(x_axis, 1),  # sessions 1-24's measure
                "tipped": world.tilt_deg(body) > TIPPED_DEG,
            }
        )
    return out


def unfinished_objects(world: World, ep: Episode) -> list[dict]:
    """For failure analysis: each goal left unfilled (described by the object that should fill
    it) and each object that fills no goal and is out of the bin."""
    fillers = goal_fillers(world, ep)
    errs = filled_errors(world, ep, fillers)
    used = set(fillers.values())
    out = []
    for body, model in zip(ep.bodies, ep.models):
        unfilled = body in ep.goal_poses and errs[body][0] >= COMPLETION_RADIUS
        stray = body not in used and not world.in_bin(body)
        if not (unfilled or stray):
            continue
        who = fillers[body] if unfilled else body
        pos = world.pose(who)[0]
        out.append(
            {
                "object": model.name,
                "target": unfilled,
                "tipped": world.tilt_deg(who) > TIPPED_DEG,
                "lost": world.lost(who),
                "in_workspace": world.in_workspace(who),
                "in_bin": world.in_bin(who),
                "height_m": round(float(pos[2]), 3),  # high up: hanging in the open hand
                # Where it ended: off the workspace, by the bin or by the robot's base.
                "xy_m": [round(float(v), 3) for v in pos[:2]],
            }
        )
    return out
