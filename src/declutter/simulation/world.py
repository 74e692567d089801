"""The tabletop world: table, side bin, Panda, static camera and the objects of one scene.

Every World owns its own ``BulletClient`` in DIRECT mode, so many worlds can live in one
process (one per evaluation worker) without sharing any PyBullet state.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pybullet as pb
from pybullet_utils.bullet_client import BulletClient

from declutter.simulation.camera import Camera, CameraConfig, CameraImage
from declutter.simulation.heightmap import WorkspaceConfig, project_heightmap
from declutter.simulation.objects import ObjectModel
from declutter.simulation.robot import Panda, RobotConfig


@dataclass(frozen=True)
class BinConfig:
    # Holds the up to 15 non-targets of a cluttered episode. 15 test objects dropped in one
    # after another (tools/bin_fill_trials.py, 10 trials): a 32 x 26 cm tray with 7 cm walls
    # let 9 of 150 over its walls, in 7 of the 10 trials (the oracle agent's clutter failures);
    # this one let 2 of 150, in 2 trials (both just past the wall, within the camera's view of
    # the workspace). Moved 2 cm away from the workspace, it let 6 over, 3 out of reach.
    # Over a grasp across the workspace's +y edge the hand stops 5.2 cm up over a 9 cm wall,
    # 3.2 cm up over a 7 cm one; the learned grasper keeps its hand off the walls (``wall_points``).
    center: tuple[float, float] = (0.44, 0.45)
    inner_size: tuple[float, float] = (0.40, 0.30)
    wall_height: float = 0.09
    wall_thickness: float = 0.01

    @property
    def outer_bounds(self) -> np.ndarray:
        """[[x0, x1], [y0, y1]] of the tray with its walls, in world metres."""
        half = np.asarray(self.inner_size) / 2 + self.wall_thickness
        return np.stack([np.asarray(self.center) - half, np.asarray(self.center) + half], axis=1)

    def wall_points(self, spacing: float = 0.005) -> np.ndarray:
        """(N, 3) world points on the tops of the four walls, ``spacing`` apart: the tray is part
        of the robot's fixed setup, as the table is, so a gripper check may know where it stands
        (it lies off the workspace's heightmap, which cannot show it)."""
        (x0, x1), (y0, y1) = self.outer_bounds
        xs, ys = np.arange(x0, x1 + 1e-9, spacing), np.arange(y0, y1 + 1e-9, spacing)
        out = []
        for off in (spacing / 2, self.wall_thickness - spacing / 2):  # both faces of each wall
            out += [np.stack([xs, np.full_like(xs, y)], 1) for y in (y0 + off, y1 - off)]
            out += [np.stack([np.full_like(ys, x), ys], 1) for x in (x0 + off, x1 - off)]
        xy = np.concatenate(out)
        return np.concatenate([xy, np.full((len(xy), 1), self.wall_height)], axis=1)


@dataclass(frozen=True)
class WorldConfig:
    workspace: WorkspaceConfig = field(default_factory=WorkspaceConfig)
    camera: CameraConfig = field(default_factory=CameraConfig)
    robot: RobotConfig = field(default_factory=RobotConfig)
    bin: BinConfig = field(default_factory=BinConfig)
    time_step: float = 1.0 / 240.0
    table_half_extents: tuple[float, float, float] = (0.55, 0.75, 0.025)
    table_center: tuple[float, float] = (0.45, 0.05)
    max_speed: float = 5.0  # m/s: anything faster is a physics blow-up
    # Rolling and spinning resistance of objects (m). PyBullet's default of 0 lets a plum or a
    # tennis ball nudged by a finger roll on forever, off the workspace and out of reach; real
    # fruit on a table stops within centimetres.
    object_rolling_friction: float = 0.002
    object_spinning_friction: float = 0.002


TUNNEL_MARGIN = 0.03  # m inside the table's edges where nothing below the surface fell off it


class PhysicsBlowUp(RuntimeError):
    """An object moved faster than any real object on a table could."""


@dataclass(frozen=True)
class PlanarPose:
    x: float
    y: float
    yaw: float


class World:
    def __init__(self, config: WorldConfig | None = None):
        self.cfg = config or WorldConfig()
        self.p = BulletClient(connection_mode=pb.DIRECT)
        self.camera = Camera(self.p, self.cfg.camera)
        self.sim_steps = 0
        self.reset_scene()

    def reset_scene(self) -> None:
        """Rebuild the simulation from nothing, so an episode never depends on earlier ones."""
        self.p.resetSimulation()
        self.p.setGravity(0, 0, -9.81)
        self.p.setTimeStep(self.cfg.time_step)
        self.table = self._make_table()
        self.bin_bodies = self._make_bin()
        self.robot = Panda(self.p, self.cfg.robot, step_fn=self.step)
        self.objects: dict[int, ObjectModel] = {}

    # ----------------------------------------------------------------- building
    def _box(self, half, pos, rgba, mass=0.0):
        col = self.p.createCollisionShape(pb.GEOM_BOX, halfExtents=half)
        vis = self.p.createVisualShape(pb.GEOM_BOX, halfExtents=half, rgbaColor=rgba)
        return self.p.createMultiBody(mass, col, vis, basePosition=pos)

    def _make_table(self) -> int:
        hx, hy, hz = self.cfg.table_half_extents
        cx, cy = self.cfg.table_center
        body = self._box([hx, hy, hz], [cx, cy, -hz], [0.78, 0.72, 0.64, 1.0])
        self.p.changeDynamics(body, -1, lateralFriction=0.6)
        return body

    def _make_bin(self) -> list[int]:
        b = self.cfg.bin
        (cx, cy), (sx, sy), h, t = b.center, b.inner_size, b.wall_height, b.wall_thickness
        color = [0.25, 0.35, 0.55, 1.0]
        parts = [self._box([sx / 2 + t, sy / 2 + t, t / 2], [cx, cy, t / 2], color)]
        for sign in (-1, 1):
            parts.append(self._box([t / 2, sy / 2 + t, h / 2], [cx + sign * (sx / 2 + t / 2), cy, h / 2], color))
            parts.append(self._box([sx / 2, t / 2, h / 2], [cx, cy + sign * (sy / 2 + t / 2), h / 2], color))
        return parts

    def add_object(self, model: ObjectModel, x: float, y: float, yaw: float, z: float | None = None) -> int:
        z = model.origin_height + 0.002 if z is None else z
        body = self.p.loadURDF(
            str(model.urdf),
            basePosition=[x, y, z],
            baseOrientation=self.p.getQuaternionFromEuler([0, 0, yaw]),
            flags=pb.URDF_USE_INERTIA_FROM_FILE | pb.URDF_ENABLE_CACHED_GRAPHICS_SHAPES,
        )
        # Resting objects may sleep (woken by any contact): halves a step in a 20-object pile.
        self.p.changeDynamics(
            body,
            -1,
            activationState=pb.ACTIVATION_STATE_ENABLE_SLEEPING,
            rollingFriction=self.cfg.object_rolling_friction,
            spinningFriction=self.cfg.object_spinning_friction,
        )
        self.objects[body] = model
        return body

    def remove_object(self, body: int) -> None:
        self.p.removeBody(body)
        del self.objects[body]

    def close(self) -> None:
        try:
            self.p.disconnect()
        except pb.error:
            pass

    # ----------------------------------------------------------------- stepping
    def step(self) -> None:
        self.p.stepSimulation()
        self.sim_steps += 1
        if self.sim_steps % 48 == 0:
            self.check_blow_up()

    def check_blow_up(self) -> None:
        """An object moving impossibly fast, or below the table well inside its edges: pressed
        into the table, it went through it (a soup can under a place nearby, rot-clutter-sel
        episode 73, fell on for the rest of the episode, which could not end well). One that
        fell off the table's edge is in free fall, not that."""
        for body in self.objects:
            if self.lost(body):
                if self.within_table_footprint(body):
                    x, y = self.pose(body)[0][:2]
                    raise PhysicsBlowUp(f"body {body} went through the table at ({x:.2f}, {y:.2f})")
                continue
            v, _ = self.p.getBaseVelocity(body)
            if not all(math.isfinite(c) for c in v) or np.linalg.norm(v) > self.cfg.max_speed:
                raise PhysicsBlowUp(f"body {body} moved at {np.linalg.norm(v):.1f} m/s")

    def settle(self, max_steps: int = 480, min_steps: int = 24) -> bool:
        """Step until every object is at rest; True if they came to rest in time."""
        for i in range(max_steps):
            self.step()
            if i >= min_steps and i % 12 == 0 and self.at_rest():
                return True
        return self.at_rest()

    def at_rest(self, lin: float = 0.005, ang: float = 0.05) -> bool:
        for body in self.objects:
            v, w = self.p.getBaseVelocity(body)
            if np.linalg.norm(v) > lin or np.linalg.norm(w) > ang:
                return False
        return True

    # ----------------------------------------------------------------- state
    def pose(self, body: int) -> tuple[np.ndarray, np.ndarray]:
        pos, quat = self.p.getBasePositionAndOrientation(body)
        return np.array(pos), np.array(quat)

    def planar_pose(self, body: int) -> PlanarPose:
        """(x, y, yaw) with yaw of the object's x axis projected on the table plane."""
        pos, quat = self.pose(body)
        rot = np.array(self.p.getMatrixFromQuaternion(quat)).reshape(3, 3)
        return PlanarPose(float(pos[0]), float(pos[1]), math.atan2(rot[1, 0], rot[0, 0]))

    def tilt_deg(self, body: int) -> float:
        """Angle between the object's up axis and the world's: objects start upright (0)."""
        _, quat = self.pose(body)
        rot = np.array(self.p.getMatrixFromQuaternion(quat)).reshape(3, 3)
        return math.degrees(math.acos(float(np.clip(rot[2, 2], -1.0, 1.0))))

    def surface_points(self, body: int) -> np.ndarray:
        """World coordinates of the object's collision-surface samples (privileged)."""
        pos, quat = self.pose(body)
        rot = np.array(self.p.getMatrixFromQuaternion(quat)).reshape(3, 3)
        return self.objects[body].collision_points() @ rot.T + pos

    def tilt(self, body: int) -> float:
        """Angle in radians between the object's z axis and the world's."""
        _, quat = self.pose(body)
        rot = np.array(self.p.getMatrixFromQuaternion(quat)).reshape(3, 3)
        return float(math.acos(np.clip(rot[2, 2], -1.0, 1.0)))

    def in_bin(self, body: int) -> bool:
        b = self.cfg.bin
        pos, _ = self.pose(body)
        dx, dy = abs(pos[0] - b.center[0]), abs(pos[1] - b.center[1])
        return (
            dx < b.inner_size[0] / 2 and dy < b.inner_size[1] / 2 and pos[2] < b.wall_height + 0.15
        )  # a pile may stand taller than the walls

    def in_workspace(self, body: int, margin: float = 0.0) -> bool:
        pos, _ = self.pose(body)
        bnd = self.cfg.workspace.bounds
        return bool(
            bnd[0, 0] - margin <= pos[0] <= bnd[0, 1] + margin and bnd[1, 0] - margin <= pos[1] <= bnd[1, 1] + margin
        )

    def lost(self, body: int) -> bool:
        """Fell off the table (below its surface)."""
        pos, _ = self.pose(body)
        return bool(pos[2] < -0.05)

    def within_table_footprint(self, body: int, margin: float = TUNNEL_MARGIN) -> bool:
        """Its centre lies over the table, ``margin`` inside its edges (an object falling off
        an edge is past it)."""
        x, y = self.pose(body)[0][:2]
        (hx, hy, _), (cx, cy) = self.cfg.table_half_extents, self.cfg.table_center
        return abs(x - cx) <= hx - margin and abs(y - cy) <= hy - margin

    def contacts_with_arm(self) -> list[int]:
        """Bodies touching the arm links other than the hand and fingers (a collision)."""
        hits = set()
        for c in self.p.getContactPoints(bodyA=self.robot.body):
            if c[3] < 8 and c[2] != self.robot.body:
                hits.add(c[2])
        return sorted(hits)

    # ----------------------------------------------------------------- sensing
    def render(self) -> CameraImage:
        return self.camera.render()

    def heightmap(self, image: CameraImage) -> tuple[np.ndarray, np.ndarray]:
        return project_heightmap(image.rgb, image.depth, image.intrinsics, image.extrinsics, self.cfg.workspace)
