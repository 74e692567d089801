"""``declutter demo``: one episode, animated, with goal and final images and metrics."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from PIL import Image

from declutter.agents.registry import describe_parts, make_agent
from declutter.evaluation.episode import EpisodeRecorder, run_episode
from declutter.evaluation.runner import atomic_write, dumps
from declutter.simulation.objects import resolve_objects
from declutter.simulation.world import World
from declutter.tasks.settings import get_setting


def _save_png(path: Path, rgb: np.ndarray) -> None:
    tmp = path.with_name(f".{path.stem}.tmp.png")
    Image.fromarray(rgb).save(tmp)
    tmp.replace(path)


def run_demo(out: Path, setting: str = "rot-sel", seed: int = 0, objects: str = "test", agent: str = "learned") -> dict:
    """Writes episode.gif (camera view, goal inset), goal.png, final.png and metrics.json."""
    world = World()
    rec = EpisodeRecorder()
    try:
        record = run_episode(world, make_agent(agent), get_setting(setting), resolve_objects(objects), seed, 0, rec)
    finally:
        world.close()
    paths: dict[str, Path] = {}
    if rec.goal is not None:
        _save_png(out / "goal.png", rec.goal)
        paths["goal_image"] = out / "goal.png"
    if rec.frames:
        goal_small = Image.fromarray(rec.goal).resize((160, 120)) if rec.goal is not None else None
        strip = []
        for f in rec.frames:
            im = Image.fromarray(f).resize((320, 240))
            if goal_small is not None:
                im.paste(goal_small, (160, 0))  # goal inset, top right
            strip.append(im)
        tmp = out / ".episode.tmp.gif"
        strip[0].save(tmp, save_all=True, append_images=strip[1:] + [strip[-1]] * 3, duration=700, loop=0)
        tmp.replace(out / "episode.gif")
        paths["animation"] = out / "episode.gif"
        _save_png(out / "final.png", rec.frames[-1])
        paths["final_image"] = out / "final.png"
    record["parts"] = describe_parts(agent)  # which part ran, and which read ground truth
    atomic_write(out / "metrics.json", dumps(record, indent=2) + "\n")
    paths["metrics"] = out / "metrics.json"
    return paths
