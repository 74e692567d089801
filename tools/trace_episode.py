"""Print one evaluation episode step by step, for failure analysis.

Every executed primitive with its outcome and the agent's note, every object it moved (pose,
workspace, bin, tilt), and for graph sequencers what was perceived before each grasp or push
(pairs with each instance's centre and grid cells, placed set, unfilled goals). The
simulator's poses are read for the printout only; the agent sees what it always sees.

    python tools/trace_episode.py --setting rot --episode 8 [--agent learned] [--grasper learned]
"""

from __future__ import annotations

import argparse

import numpy as np

from declutter.agents.registry import make_agent
from declutter.evaluation import episode as episode_module
from declutter.simulation.objects import resolve_objects
from declutter.simulation.world import World
from declutter.tasks import scene as scene_module
from declutter.tasks.settings import get_setting


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--setting", required=True)
    ap.add_argument("--episode", type=int, required=True)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--agent", default="learned")
    for part in ("sequencer", "segmenter", "matcher", "grasper", "placer"):
        ap.add_argument(f"--{part}")
    ap.add_argument("--objects", default="test")
    args = ap.parse_args()
    world = World()
    agent = make_agent(args.agent, args.sequencer, args.segmenter, args.matcher, args.grasper, args.placer)
    state: dict = {}

    def poses():
        ep = state["episode"]
        return {
            b: (ep.model_of(b).name, np.array(world.pose(b)[0]), world.tilt_deg(b), world.planar_pose(b).yaw)
            for b in ep.bodies
        }

    sample, execute, act = scene_module.SceneSampler.sample, episode_module.execute, agent.act

    def traced_sample(self, seed, index):
        ep = sample(self, seed, index)
        state["episode"] = ep
        for b in ep.bodies:
            g = ep.goal_poses.get(b)
            goal = "non-target" if g is None else f"goal ({g.x:.2f}, {g.y:.2f}) yaw {np.degrees(g.yaw):.0f}"
            yaw = np.degrees(world.planar_pose(b).yaw)
            print(f"  body {b} {ep.model_of(b).name}: {goal}, now {np.round(world.pose(b)[0][:2], 2)} yaw {yaw:.0f}")
        return ep

    def traced_execute(prim, action):
        before = poses()
        result = execute(prim, action)
        note = {
            k: (round(v, 3) if isinstance(v, float) else v) for k, v in action.info.items() if not hasattr(v, "shape")
        }
        print(
            f"[{action.primitive}] x={action.x:.3f} y={action.y:.3f} yaw={np.degrees(action.yaw or 0):.0f} "
            f"-> {getattr(result, 'reason', '')} {note}"
        )
        for b, (name, p, tilt, yaw) in poses().items():
            moved = np.linalg.norm(p[:2] - before[b][1][:2])
            if moved > 0.01 or abs(tilt - before[b][2]) > 20:
                print(
                    f"    {name} moved {moved * 100:.1f} cm to ({p[0]:.2f}, {p[1]:.2f}, {p[2]:.2f}) "
                    f"yaw={np.degrees(yaw):.0f} workspace={world.in_workspace(b)} bin={world.in_bin(b)} tilt={tilt:.0f}"
                )
        return result

    def traced_act(obs):
        action = act(obs)
        scene = getattr(agent.sequencer, "last_scene", None)
        if scene is not None and action.primitive in ("grasp", "push"):
            ws = agent.sequencer.cfg.workspace

            def at(labels, i):
                cells = np.argwhere(labels == i)
                r, c = cells.mean(0)
                return "({:.2f}, {:.2f}) {}".format(*ws.to_world(r, c), len(cells))

            pairs = {i: (g, at(scene.current, i)) for i, g in scene.match.items()}
            unfilled = [(g, at(scene.goal, g)) for g in scene.unfilled]
            print(f"  perceived {pairs} placed={sorted(scene.done)} unfilled={unfilled} endgame={scene.endgame}")
        return action

    scene_module.SceneSampler.sample = traced_sample
    episode_module.SceneSampler = scene_module.SceneSampler
    episode_module.execute = traced_execute
    agent.act = traced_act
    record = episode_module.run_episode(
        world, agent, get_setting(args.setting), resolve_objects(args.objects), args.seed, args.episode
    )
    print({k: record.get(k) for k in ("completed", "failure", "planning_steps", "lower_bound", "unfinished")})


if __name__ == "__main__":
    main()
