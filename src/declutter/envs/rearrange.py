"""Gymnasium view of one rearrangement episode: ``declutter/Rearrange-v0``.

Observation: current and goal RGB-D (uint8 colour, float32 metric depth) and whether the
gripper holds something. Action: a primitive id and its continuous parameters
(x, y, yaw in world metres/radians; z is chosen by the primitive). Reward: 1 when the
episode completes; ``info`` carries the primitive's result record.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from declutter.simulation.objects import resolve_objects
from declutter.simulation.primitives import Primitives
from declutter.simulation.world import PhysicsBlowUp, World, WorldConfig
from declutter.tasks.metrics import episode_metrics, is_complete
from declutter.tasks.scene import SceneSampler
from declutter.tasks.settings import get_setting

PRIMITIVE_IDS = ("grasp", "push", "place", "place_in_bin")


class RearrangeEnv(gym.Env):
    metadata = {"render_modes": ["rgb_array"], "render_fps": 2}

    def __init__(
        self,
        setting: str = "rot",
        objects: str = "train",
        render_mode: str | None = "rgb_array",
        config: WorldConfig | None = None,
    ):
        self.setting = get_setting(setting)
        self.pool = resolve_objects(objects)
        self.render_mode = render_mode
        self.world = World(config)
        cam = self.world.cfg.camera
        h, w = cam.height, cam.width
        ws = self.world.cfg.workspace.bounds
        image = spaces.Box(0, 255, (h, w, 3), np.uint8)
        depth = spaces.Box(0.0, np.float32(cam.far), (h, w), np.float32)
        self.observation_space = spaces.Dict(
            {"rgb": image, "depth": depth, "goal_rgb": image, "goal_depth": depth, "holding": spaces.Discrete(2)}
        )
        low = np.array([ws[0, 0], ws[1, 0], -np.pi], dtype=np.float32)
        high = np.array([ws[0, 1], ws[1, 1], np.pi], dtype=np.float32)
        self.action_space = spaces.Dict(
            {"primitive": spaces.Discrete(len(PRIMITIVE_IDS)), "pose": spaces.Box(low, high, dtype=np.float32)}
        )
        self.episode = None
        self._steps = 0

    def _obs(self):
        img = self.world.render()
        self._last_rgb = img.rgb
        g = self.episode.goal_image
        return {
            "rgb": img.rgb,
            "depth": np.clip(img.depth, 0.0, self.world.cfg.camera.far).astype(np.float32),
            "goal_rgb": g.rgb.copy(),
            "goal_depth": np.clip(g.depth, 0.0, self.world.cfg.camera.far).astype(np.float32),
            "holding": int(self.prim.holding()),
        }

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        index = int(self.np_random.integers(0, 2**31 - 1))  # seeded by gymnasium from ``seed``
        self.episode = SceneSampler(self.world, self.setting, self.pool).sample(0 if seed is None else seed, index)
        self.prim = Primitives(self.world)
        self._steps = 0
        return self._obs(), {"clutter": self.episode.clutter, "targets": len(self.episode.targets)}

    def step(self, action):
        name = PRIMITIVE_IDS[int(action["primitive"])]
        x, y, yaw = (float(v) for v in np.asarray(action["pose"], dtype=np.float64))
        self._steps += 1
        try:
            if name == "grasp":
                result = self.prim.grasp(x, y, yaw)
            elif name == "push":
                result = self.prim.push(x, y, yaw)
            elif name == "place":
                result = self.prim.place(x, y, yaw)
            else:
                result = self.prim.place_in_bin()
            info = {"result": result.to_dict()}
            blew_up = False
        except PhysicsBlowUp as exc:
            info, blew_up = {"result": None, "failure": f"physics_blow_up: {exc}"}, True
        done = is_complete(self.world, self.episode) and not self.prim.holding()
        info["metrics"] = vars(episode_metrics(self.world, self.episode))
        truncated = self._steps >= self.setting.max_steps and not done
        return self._obs(), float(done), bool(done or blew_up), bool(truncated), info

    def render(self):
        return getattr(self, "_last_rgb", None)

    def close(self):
        self.world.close()
