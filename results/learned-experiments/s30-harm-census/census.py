"""Per-primitive census of harm: which action knocked which object off the workspace or tipped it."""
import json, sys
import numpy as np
from declutter.agents.registry import make_agent
from declutter.evaluation import episode as em
from declutter.simulation.objects import resolve_objects
from declutter.simulation.world import World
from declutter.tasks import scene as sm
from declutter.tasks.settings import get_setting

setting, episodes, out = sys.argv[1], [int(e) for e in sys.argv[2].split(",")], sys.argv[3]
world = World()
agent = make_agent("learned", None, None, None, None, None)
state = {}
def snap():
    ep = state["ep"]
    d = {}
    for b in ep.bodies:
        p = np.array(world.pose(b)[0])
        g = ep.goal_poses.get(b)
        d[b] = dict(name=ep.model_of(b).name, p=p, tilt=world.tilt_deg(b), ws=world.in_workspace(b),
                    bin=bool(world.in_bin(b)), target=g is not None,
                    at_goal=g is not None and np.hypot(p[0]-g.x, p[1]-g.y) < 0.05)
    return d
sample, execute = sm.SceneSampler.sample, em.execute
def s(self, seed, index):
    ep = sample(self, seed, index); state["ep"] = ep; return ep
def ex(prim, action):
    before = snap()
    held_before = [b for b, v in before.items() if v["p"][2] > 0.15 and not v["bin"]]
    r = execute(prim, action)
    after = snap()
    held_after = [b for b, v in after.items() if v["p"][2] > 0.15 and not v["bin"]]
    ev = []
    for b in before:
        o, n = before[b], after[b]
        actor = b in held_before or b in held_after
        if o["ws"] and not n["ws"] and not n["bin"] and not (action.primitive == "place_in_bin" and actor):
            ev.append(("off", n["name"], n["target"], o["at_goal"], actor, round(float(np.linalg.norm(n["p"][:2]-o["p"][:2]))*100,1)))
        if abs(n["tilt"] - o["tilt"]) > 45 and not n["bin"]:
            ev.append(("tip", n["name"], n["target"], o["at_goal"], actor, round(o["tilt"]), round(n["tilt"])))
        if o["at_goal"] and not n["at_goal"] and not actor:
            ev.append(("unplaced", n["name"], n["target"], True, actor, round(float(np.linalg.norm(n["p"][:2]-o["p"][:2]))*100,1)))
        if o["bin"] and not n["bin"]:
            ev.append(("out_of_bin", n["name"], n["target"], False, actor, 0))
    state["log"].append(dict(prim=action.primitive, outcome=getattr(r, "reason", ""), to=action.info.get("to"),
                             x=round(action.x, 3), y=round(action.y, 3), events=ev))
    return r
sm.SceneSampler.sample = s; em.SceneSampler = sm.SceneSampler; em.execute = ex
with open(out, "a") as f:
    for e in episodes:
        state["log"] = []
        rec = em.run_episode(world, agent, get_setting(setting), resolve_objects("test"), 0, e)
        f.write(json.dumps(dict(episode=e, completed=rec["completed"], failure=rec.get("failure"), steps=rec["planning_steps"], log=state["log"]), default=str) + "\n")
        f.flush()
