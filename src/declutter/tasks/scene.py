"""Episode generation: goal arrangement, goal image, then a start scene with the non-targets.

Episode ``i`` of seed ``s`` draws everything from ``numpy.random.default_rng([s, i])``, so it
is the same scene on every machine and for every worker count.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from declutter.simulation.camera import CameraImage
from declutter.simulation.objects import ObjectModel
from declutter.simulation.world import PlanarPose, World
from declutter.tasks import footprint as fp
from declutter.tasks.clutter import clutter_coefficient, neighbour_density
from declutter.tasks.settings import TaskSetting

MIN_BLOCK_CELLS = 3  # shared footprint cells that make one object block another's goal


class SceneRejected(RuntimeError):
    """The sampled scene broke a rule (overlap, fell, unreachable); draw another."""


@dataclass
class Episode:
    """Privileged ground truth of one episode. Only tasks, metrics and oracles read it."""

    setting: str
    seed: int
    index: int
    bodies: list[int]
    models: list[ObjectModel]
    is_target: list[bool]
    goal_poses: dict[int, PlanarPose]
    goal_cells: dict[int, np.ndarray]
    goal_image: CameraImage
    swap_pairs: list[tuple[int, int]] = field(default_factory=list)
    # Target body -> its settled orientation at the goal (quaternion, x y z w); without it, upright at its yaw.
    goal_orientations: dict[int, tuple[float, float, float, float]] = field(default_factory=dict)
    clutter: float = math.nan
    density: float = 0.0
    attempts: int = 1

    @property
    def targets(self) -> list[int]:
        return [b for b, t in zip(self.bodies, self.is_target) if t]

    @property
    def non_targets(self) -> list[int]:
        return [b for b, t in zip(self.bodies, self.is_target) if not t]

    def model_of(self, body: int) -> ObjectModel:
        return self.models[self.bodies.index(body)]

    def goal_orientation(self, body: int) -> tuple[float, float, float, float]:
        """Target ``body``'s orientation at its goal (quaternion, x y z w)."""
        if body in self.goal_orientations:
            return self.goal_orientations[body]
        yaw = self.goal_poses[body].yaw
        return (0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2))


def episode_rng(seed: int, index: int) -> np.random.Generator:
    return np.random.default_rng([int(seed), int(index)])


def _draw_models(pool: list[ObjectModel], n: int, rng: np.random.Generator) -> list[ObjectModel]:
    """Distinct objects while the pool lasts, then repeats."""
    picks: list[ObjectModel] = []
    while len(picks) < n:
        order = rng.permutation(len(pool))
        picks += [pool[i] for i in order[: n - len(picks)]]
    return picks


class SceneSampler:
    def __init__(self, world: World, setting: TaskSetting, pool: list[ObjectModel], max_attempts: int = 40):
        self.world = world
        self.setting = setting
        self.pool = pool
        self.max_attempts = max_attempts

    # --------------------------------------------------------------- poses
    def _inset_bounds(self, model: ObjectModel) -> np.ndarray:
        b = self.world.cfg.workspace.bounds.copy()
        r = min(model.footprint_radius, 0.03)
        return b + np.array([[r, -r], [r, -r]])

    def _free_pose(self, model, rng, occupied: np.ndarray, margin: int, near=None, tries=60):
        """A planar pose whose footprint (dilated by ``margin`` cells) misses ``occupied``."""
        pts = model.collision_points()
        b = self._inset_bounds(model)
        for _ in range(tries):
            yaw = float(rng.uniform(-math.pi, math.pi))
            if near is not None:
                (nx, ny), dist = near
                ang = rng.uniform(-math.pi, math.pi)
                d = dist * rng.uniform(0.55, 1.0)
                x, y = nx + d * math.cos(ang), ny + d * math.sin(ang)
                if not (b[0, 0] <= x <= b[0, 1] and b[1, 0] <= y <= b[1, 1]):
                    continue
            else:
                x, y = float(rng.uniform(*b[0])), float(rng.uniform(*b[1]))
            cells = fp.model_cells(pts, x, y, yaw, dilate=margin)
            if fp.overlap(cells, occupied) == 0:
                return PlanarPose(float(x), float(y), yaw), fp.model_cells(pts, x, y, yaw)
        return None, None

    # --------------------------------------------------------------- sampling
    def sample(self, seed: int, index: int) -> Episode:
        rng = episode_rng(seed, index)
        last = None
        for attempt in range(1, self.max_attempts + 1):
            try:
                ep = self._sample_once(rng, seed, index)
                ep.attempts = attempt
                return ep
            except SceneRejected as exc:
                last = exc
        raise SceneRejected(f"no valid scene after {self.max_attempts} attempts: {last}")

    def _sample_once(self, rng, seed, index) -> Episode:
        s, world = self.setting, self.world
        world.reset_scene()
        n = int(rng.integers(s.objects[0], s.objects[1] + 1))
        if s.targets is None:
            n_t = n
        else:
            n_t = int(rng.integers(s.targets[0], min(s.targets[1], n - 1) + 1))
        models = _draw_models(self.pool, n, rng)
        is_target = [i < n_t for i in range(n)]

        # Goal arrangement: targets only, well apart.
        occupied = np.zeros(0, dtype=np.int64)
        goal_plan = []
        for m in models[:n_t]:
            pose, cells = self._free_pose(m, rng, occupied, margin=3)
            if pose is None:
                raise SceneRejected("no room for a goal pose")
            occupied = np.union1d(occupied, cells)
            goal_plan.append(pose)
        bodies = [world.add_object(m, p.x, p.y, p.yaw) for m, p in zip(models[:n_t], goal_plan)]
        world.settle()
        self._check_resting(bodies)
        goal_poses = {b: world.planar_pose(b) for b in bodies}
        goal_orientations = {b: tuple(world.pose(b)[1]) for b in bodies}
        goal_cells = {b: fp.cells_of_points(world.surface_points(b)) for b in bodies}
        goal_image = world.render()

        # Start: targets displaced (swaps first), then the non-targets.
        start_plan: dict[int, PlanarPose] = {}
        occupied = np.zeros(0, dtype=np.int64)
        swap_pairs = []
        if s.swap:
            n_pairs = 1 if n_t < 4 else int(rng.integers(1, 3))
            order = rng.permutation(n_t)
            for k in range(n_pairs):
                a, b = bodies[order[2 * k]], bodies[order[2 * k + 1]]
                for mover, host in ((a, b), (b, a)):
                    g = goal_poses[host]
                    jitter = rng.uniform(-0.01, 0.01, size=2)
                    pose = PlanarPose(g.x + jitter[0], g.y + jitter[1], float(rng.uniform(-math.pi, math.pi)))
                    cells = fp.model_cells(world.objects[mover].collision_points(), pose.x, pose.y, pose.yaw)
                    if fp.overlap(cells, occupied):
                        raise SceneRejected("swap poses collide")
                    occupied = np.union1d(occupied, cells)
                    start_plan[mover] = pose
                swap_pairs.append((a, b))
        centres: list[tuple[float, float, float]] = [(p.x, p.y, 0.06) for p in start_plan.values()]
        for i, m in enumerate(models):
            body = bodies[i] if i < n_t else None
            if body is not None and body in start_plan:
                continue
            near = None
            if s.clutter and centres and rng.random() < 0.85:
                cx, cy, cr = centres[int(rng.integers(len(centres)))]
                near = ((cx, cy), cr + min(m.footprint_radius, 0.06) + 0.01)
            own_goal = goal_cells.get(body) if body is not None else None
            pose = None
            for _ in range(10):
                pose, cells = self._free_pose(m, rng, occupied, margin=0 if s.clutter else 2, near=near)
                if pose is None:
                    near = None
                    continue
                if own_goal is not None and fp.overlap(cells, own_goal) > 0:
                    continue  # a target must not start on its own goal
                break
            else:
                pose = None
            if pose is None:
                raise SceneRejected("no room for a start pose")
            occupied = np.union1d(occupied, cells)
            centres.append((pose.x, pose.y, min(m.footprint_radius, 0.06)))
            if body is None:
                bodies.append(world.add_object(m, pose.x, pose.y, pose.yaw))
            else:
                start_plan[body] = pose
        for body, pose in start_plan.items():
            z = world.objects[body].origin_height + 0.002
            world.p.resetBasePositionAndOrientation(
                body, [pose.x, pose.y, z], world.p.getQuaternionFromEuler([0, 0, pose.yaw])
            )
            world.p.resetBaseVelocity(body, [0, 0, 0], [0, 0, 0])
        world.settle()
        self._check_resting(bodies)
        ep = Episode(
            setting=s.name,
            seed=seed,
            index=index,
            bodies=bodies,
            models=models,
            is_target=is_target,
            goal_poses=goal_poses,
            goal_orientations=goal_orientations,
            goal_cells=goal_cells,
            goal_image=goal_image,
            swap_pairs=swap_pairs,
        )
        xy = np.array([[world.planar_pose(b).x, world.planar_pose(b).y] for b in bodies])
        ep.clutter = clutter_coefficient(xy)
        ep.density = neighbour_density(xy)
        if s.clutter and not ep.clutter >= s.min_clutter:
            raise SceneRejected(f"clutter coefficient {ep.clutter:.2f} below {s.min_clutter}")
        if s.swap and not any(is_swap(world, ep, a, b) for a, b in swap_pairs):
            raise SceneRejected("swap pair does not block both goals after settling")
        return ep

    def _check_resting(self, bodies: list[int]) -> None:
        w = self.world
        for b in bodies:
            pos, _ = w.pose(b)
            if w.lost(b) or not w.in_workspace(b):
                raise SceneRejected("object left the workspace while settling")
            if pos[2] - w.objects[b].origin_height > 0.02:
                raise SceneRejected("object rests on another object")
            if not w.robot.reachable([pos[0], pos[1], 0.03], math.pi / 2):
                raise SceneRejected("object out of the arm's reach")


def current_cells(world: World, body: int) -> np.ndarray:
    return fp.cells_of_points(world.surface_points(body))


def blocks(world: World, ep: Episode, blocker: int, target: int) -> bool:
    """Whether ``blocker`` now lies on ``target``'s goal."""
    return fp.overlap(current_cells(world, blocker), ep.goal_cells[target]) >= MIN_BLOCK_CELLS


def is_swap(world: World, ep: Episode, a: int, b: int) -> bool:
    return blocks(world, ep, a, b) and blocks(world, ep, b, a)


def knock_over(world: World, bodies: list[int], rng: np.random.Generator, chance: float) -> list[int]:
    """Lay each of ``bodies`` on its side with probability ``chance`` (a random heading, 5 cm
    up) and let the scene settle; returns the bodies knocked over. In episodes objects end up
    lying (a missed grasp, a placement beside them), and a matcher that has only seen them
    upright no longer knows them; data and measurements use this to show it such scenes."""
    if not 0.0 <= chance <= 1.0:
        raise ValueError(f"topple chance must be in [0, 1], got {chance}")
    knocked = []
    for body in bodies:
        if rng.random() < chance:
            pos, _ = world.pose(body)
            q = world.p.getQuaternionFromEuler([math.pi / 2, 0.0, rng.uniform(-math.pi, math.pi)])
            world.p.resetBasePositionAndOrientation(body, [pos[0], pos[1], pos[2] + 0.05], q)
            knocked.append(body)
    world.settle()
    return knocked
