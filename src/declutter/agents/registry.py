"""Agents by name, as the CLI and the evaluation workers build them.

An agent's parts can be swapped one by one: ``sequencer`` (see ``agents.sequencers.registry``),
``segmenter`` and ``matcher`` (see ``perception.registry``). Perception only matters to
sequencers that read masks, so naming a segmenter or matcher with the oracle sequencer picks
the exact-GED graph sequencer; a learned or geometric segmenter brings the learned matcher
(oracle matching needs oracle instance ids).
"""

from __future__ import annotations

from declutter.agents.base import Agent

AGENTS = ("oracle", "learned")
# ``--agent learned``: every part learned from our own data; a part flag swaps one part back.
# Since session 41 its perception is ``learned-edge`` + ``learned-claim`` (README, "Learned
# agent figures": rot-clutter-sel 51 of 100 with learned-edge, 52 with both, 38 with neither);
# since session 44 the matcher is ``learned-claim-flip`` (the half-turn check: rot's rotation
# error 11.1 -> 8.4 degrees, the sparse rows' completion the same within noise); since session
# 47 the sequencer is ``simgnn-strays-first`` (objects off the workspace come back first: 387
# of 400 sparse and 54 of 100 clutter episodes against 386 and 51 on the same episodes, 14
# gained and 10 lost, within noise; results/learned-experiments/s45-strays-first/).
LEARNED_PARTS = {
    "sequencer": "simgnn-strays-first",
    "segmenter": "learned-edge",
    "matcher": "learned-claim-flip",
    "grasper": "learned",
    "placer": "learned",
}
# What ``--agent learned`` ran before session 41. Records written then carry no ``parts``;
# ``declutter eval`` resumes one only if its label meant the parts asked for now.
LEARNED_PARTS_BEFORE_S41 = {**LEARNED_PARTS, "sequencer": "simgnn", "segmenter": "learned", "matcher": "learned"}
GRASPERS = ("oracle", "learned", "heuristic")
PLACERS = ("oracle", "learned")


def resolve_parts(sequencer: str | None, segmenter: str | None, matcher: str | None) -> tuple[str, str, str]:
    """The (sequencer, segmenter, matcher) that will run; raises on a combination that cannot."""
    perceiving = segmenter is not None or matcher is not None
    seq = sequencer or ("exact-ged" if perceiving else "oracle")
    if seq == "oracle":
        if perceiving:
            raise ValueError("the oracle sequencer reads poses, not masks: choose a graph sequencer to use perception")
        return seq, "none (reads poses)", "none (reads poses)"
    seg = segmenter or "oracle"
    match = matcher or ("oracle" if seg == "oracle" else "learned")
    if match == "oracle" and seg != "oracle":
        raise ValueError("the oracle matcher needs the oracle segmenter's instance ids; use --matcher learned")
    return seq, seg, match


def agent_label(name: str, sequencer=None, segmenter=None, matcher=None, grasper=None, placer=None) -> str:
    """The name records carry: ``oracle``, ``oracle+exact-ged``, ``oracle+exact-ged+seg-learned``..."""
    label = name
    if sequencer is not None:
        label += f"+{sequencer}"
    if segmenter is not None:
        label += f"+seg-{segmenter}"
    if matcher is not None:
        label += f"+match-{matcher}"
    if grasper not in (None, "oracle"):
        label += f"+grasp-{grasper}"
    if placer not in (None, "oracle"):
        label += f"+place-{placer}"
    return label


def _masks(sequencer):
    from declutter.agents.graspers.masks import OracleBodyMasks, SequencerInstanceMasks

    return OracleBodyMasks() if sequencer is None else SequencerInstanceMasks(sequencer)


def make_placer(name: str, sequencer=None, weights=None, arm=None):
    """A placer part; the learned one takes the grasped object's mask like a pixel grasper, and
    ``arm`` (an ``ArmModel``, default its own) to check its places' reach."""
    if name not in PLACERS:
        raise ValueError(f"unknown placer {name!r}; choose from {', '.join(PLACERS)}")
    if name == "oracle":
        from declutter.agents.oracle.placer import OraclePlacer

        return OraclePlacer()
    from declutter.agents.placers.learned import LearnedPlacer

    return LearnedPlacer.from_pretrained(_masks(sequencer), weights, arm=arm)


def make_grasper(name: str, sequencer=None, weights=None, arm=None):
    """A grasper part; pixel graspers take the chosen object's mask from ``sequencer``'s
    segmentation, or from the simulator when the sequencer is the oracle (``None``); the
    learned one checks its candidates' reach with ``arm`` (an ``ArmModel``, default its own)."""
    if name not in GRASPERS:
        raise ValueError(f"unknown grasper {name!r}; choose from {', '.join(GRASPERS)}")
    if name == "oracle":
        from declutter.agents.oracle.parts import OracleGrasper

        return OracleGrasper()
    masks = _masks(sequencer)
    if name == "heuristic":
        from declutter.agents.graspers.heuristic import HeuristicGrasper

        return HeuristicGrasper(masks)
    from declutter.agents.graspers.learned import LearnedGrasper

    return LearnedGrasper.from_pretrained(masks, weights, arm=arm)


def make_agent(
    name: str,
    sequencer: str | None = None,
    segmenter: str | None = None,
    matcher: str | None = None,
    grasper: str | None = None,
    placer: str | None = None,
) -> Agent:
    if name not in AGENTS:
        raise ValueError(f"unknown agent {name!r}; choose from {', '.join(AGENTS)}")
    from declutter.agents.base import ModularAgent
    from declutter.agents.oracle.parts import make_oracle_agent

    label = agent_label(name, sequencer, segmenter, matcher, grasper, placer)
    sequencer, segmenter, matcher, grasper, placer = _with_defaults(
        name, sequencer, segmenter, matcher, grasper, placer
    )
    agent = make_oracle_agent()
    seq, seg, match = resolve_parts(sequencer, segmenter, matcher)
    pixel_grasper = grasper not in (None, "oracle")
    pixel_placer = placer not in (None, "oracle")
    arm = None
    if grasper == "learned" and placer == "learned":  # one model of the arm for both (0.5 s to load)
        from declutter.agents.arm_model import ArmModel

        arm = ArmModel()
    if seq == "oracle":
        if not (pixel_grasper or pixel_placer):
            return agent
        part = agent.sequencer
        grasp_part = make_grasper(grasper, arm=arm) if pixel_grasper else agent.grasper
        place_part = make_placer(placer, arm=arm) if pixel_placer else agent.placer
    else:
        from declutter.agents.oracle.instance_bridge import OracleBodyOfInstance
        from declutter.agents.sequencers.registry import make_sequencer

        part = make_sequencer(seq, segmenter=seg, matcher=match)
        grasp_part = make_grasper(grasper, sequencer=part, arm=arm) if pixel_grasper else agent.grasper
        place_part = make_placer(placer, sequencer=part, arm=arm) if pixel_placer else agent.placer
        if seg != "oracle" and not pixel_grasper:
            # The oracle grasper acts on bodies: it is told which body each instance shows.
            if pixel_placer:
                raise ValueError(
                    "the learned placer needs instance masks: pair it with a pixel grasper or oracle masks"
                )
            part = OracleBodyOfInstance(part)
    return ModularAgent(part, grasp_part, place_part, name=label)


def describe_parts(
    name: str,
    sequencer: str | None = None,
    segmenter: str | None = None,
    matcher=None,
    grasper=None,
    placer=None,
    defaults: dict | None = None,
) -> dict:
    """Which implementation each part runs and which parts read ground truth, for reports;
    ``defaults``: the learned agent's parts where none is named (``LEARNED_PARTS``)."""
    if name not in AGENTS:
        raise ValueError(f"unknown agent {name!r}; choose from {', '.join(AGENTS)}")
    sequencer, segmenter, matcher, grasper, placer = _with_defaults(
        name, sequencer, segmenter, matcher, grasper, placer, defaults
    )
    seq, seg, match = resolve_parts(sequencer, segmenter, matcher)
    grasp = grasper or "oracle"
    place = placer or "oracle"
    parts = {"segmenter": seg, "matcher": match, "sequencer": seq, "grasper": grasp, "placer": place}
    if grasp != "oracle" or place != "oracle":  # a pixel part's object mask: the simulator's, or the segmenter's
        parts["object_masks"] = "oracle (simulator mask)" if seq == "oracle" else f"segmenter {seg}"
    # "none (reads poses)": the oracle sequencer's perception. The "none" sequencer is the
    # no-graph baseline, which works from the segmenter's masks like any other.
    parts["ground_truth"] = sorted(k for k, v in parts.items() if v.startswith(("oracle", "none (")))
    return parts


def _with_defaults(name, sequencer, segmenter, matcher, grasper, placer, defaults: dict | None = None) -> tuple:
    """The parts that run: for ``learned``, the learned part wherever none is named."""
    given = (sequencer, segmenter, matcher, grasper, placer)
    if name != "learned":
        return given
    defaults = LEARNED_PARTS if defaults is None else defaults
    return tuple(v if v is not None else defaults[k] for k, v in zip(LEARNED_PARTS, given))
