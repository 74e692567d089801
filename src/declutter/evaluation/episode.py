"""Run one episode: sample the scene, let the agent act through the primitives, score it."""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, field

from declutter.agents.base import Action, Agent, Observation
from declutter.agents.oracle.ground_truth import GroundTruth
from declutter.evaluation.disturbances import Disturbances
from declutter.simulation.camera import CameraImage
from declutter.simulation.objects import ObjectModel
from declutter.simulation.primitives import Primitives
from declutter.simulation.world import PhysicsBlowUp, World
from declutter.tasks.metrics import (
    episode_metrics,
    is_complete,
    placements,
    planning_step_lower_bound,
    unfinished_objects,
)
from declutter.tasks.scene import Episode, SceneRejected, SceneSampler
from declutter.tasks.settings import TaskSetting

ACTIONS_PER_STEP = 4  # an episode may take at most this many primitives per planning step of budget


@dataclass
class EpisodeRecorder:
    """Collects the pictures of one episode for demos: goal image and a frame per decision."""

    goal: object = None
    frames: list = field(default_factory=list)


@dataclass
class EpisodeJob:
    setting: TaskSetting
    seed: int
    index: int
    agent: str
    objects: str
    sequencer: str | None = None  # parts to swap into the agent (see agents.registry)
    segmenter: str | None = None
    matcher: str | None = None
    grasper: str | None = None
    placer: str | None = None


def observe(
    world: World, ep: Episode, prim: Primitives, step: int, render: bool
) -> tuple[Observation, CameraImage | None]:
    image = world.render() if render else None
    g = ep.goal_image
    obs = Observation(
        rgb=image.rgb if image else None,
        depth=image.depth if image else None,
        goal_rgb=g.rgb,
        goal_depth=g.depth,
        intrinsics=g.intrinsics,
        extrinsics=g.extrinsics,
        holding=prim.holding(),
        step=step,
        last_outcome=prim.last_reason,
    )
    return obs, image


def execute(prim: Primitives, action: Action):
    if action.primitive == "grasp":
        if action.z is None:
            return prim.grasp(action.x, action.y, action.yaw)
        return prim.grasp(action.x, action.y, action.yaw, action.z)
    if action.primitive == "push":
        return prim.push(action.x, action.y, action.yaw)
    if action.primitive == "place":
        return prim.place(action.x, action.y, action.yaw, lift=action.z or 0.0)
    if action.primitive == "place_in_bin":
        return prim.place_in_bin()
    raise ValueError(f"cannot execute {action.primitive!r}")


def run_episode(
    world: World,
    agent: Agent,
    setting: TaskSetting,
    pool: list[ObjectModel],
    seed: int,
    index: int,
    recorder: EpisodeRecorder | None = None,
) -> dict:
    """Play one episode and return its JSON record; ``recorder`` collects images if given."""
    t0, sim0 = time.time(), world.sim_steps
    record: dict = {"setting": setting.name, "seed": seed, "episode": index, "agent": agent.name}
    try:
        ep = SceneSampler(world, setting, pool).sample(seed, index)
    except SceneRejected as exc:
        record.update(failure="scene_rejected", detail=str(exc), completed=False, wall_time_s=time.time() - t0)
        return record
    prim = Primitives(world)
    if recorder is not None:
        recorder.goal = ep.goal_image.rgb
    ground_truth = GroundTruth(world, ep) if agent.uses_ground_truth else None
    agent.reset(ground_truth)
    lower_bound = planning_step_lower_bound(world, ep)
    counts = {"grasp": 0, "push": 0, "place": 0, "place_in_bin": 0}
    disturbances = Disturbances()
    grasp_ok, steps, failure, decide_s = 0, 0, None, 0.0
    render = agent.needs_images or recorder is not None
    try:
        while True:
            if not prim.holding() and is_complete(world, ep):
                break
            if steps >= setting.max_steps:
                failure = "step_budget"
                break
            if sum(counts.values()) >= ACTIONS_PER_STEP * setting.max_steps:
                failure = "action_budget"  # places and bin drops are not planning steps; bound them too
                break
            obs, image = observe(world, ep, prim, steps, render)
            if ground_truth is not None:
                ground_truth.image = image  # oracle perception reads this frame's mask
            if recorder is not None and image is not None:
                recorder.frames.append(image.rgb)
            t = time.time()
            action = agent.act(obs)
            decide_s += time.time() - t
            if action.primitive == "done":
                failure = action.info.get("why", "agent_done")
                break
            acts_at = (action.x, action.y) if action.primitive in ("grasp", "push") else None
            disturbances.before(world, ep, acts_at)
            result = execute(prim, action)
            disturbances.after(world, ep, action.primitive, result.reason, action.info.get("why"))
            counts[action.primitive] += 1
            if action.primitive in ("grasp", "push"):
                steps += 1
            if action.primitive == "grasp" and result.success:
                grasp_ok += 1
    except PhysicsBlowUp as exc:
        failure, record["detail"] = "physics_blow_up", str(exc)
    m = episode_metrics(world, ep)
    if failure is None and not m.completed:
        failure = "incomplete"
    if m.completed:
        failure = None
    record.update(
        asdict(m),
        failure=failure,
        planning_steps=steps,
        lower_bound=lower_bound,
        primitives=counts,
        grasp_attempts=counts["grasp"],
        grasp_successes=grasp_ok,
        grasp_success_rate=grasp_ok / counts["grasp"] if counts["grasp"] else math.nan,
        objects=len(ep.bodies),
        clutter=ep.clutter,
        density=ep.density,
        swaps=len(ep.swap_pairs),
        unfinished=unfinished_objects(world, ep),
        placements=placements(world, ep),
        decision_s=decide_s,
        sim_steps=world.sim_steps - sim0,
        wall_time_s=time.time() - t0,
        **disturbances.to_dict(),
    )
    if recorder is not None:
        recorder.frames.append(world.render().rgb)
    return record
