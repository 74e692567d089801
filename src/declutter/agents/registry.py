"""Agents by name, as the CLI and the evaluation workers build them.

An agent's parts can be swapped one by one: ``sequencer`` (see ``agents.sequencers.registry``),
``segmenter`` and ``matcher`` (see ``perception.registry``). Perception only matters to
sequencers that read masks, so naming a segmenter or matcher with the oracle sequencer picks
the exact-GED graph sequencer; a learned or geometric segmenter brings the learned matcher
(oracle matching needs oracle instance ids).
"""

from __future__ import annotations

from declutter.agents.base import Agent

AGENTS = ("oracle",)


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


def agent_label(name: str, sequencer=None, segmenter=None, matcher=None) -> str:
    """The name records carry: ``oracle``, ``oracle+exact-ged``, ``oracle+exact-ged+seg-learned``..."""
    label = name
    if sequencer is not None:
        label += f"+{sequencer}"
    if segmenter is not None:
        label += f"+seg-{segmenter}"
    if matcher is not None:
        label += f"+match-{matcher}"
    return label


def make_agent(
    name: str, sequencer: str | None = None, segmenter: str | None = None, matcher: str | None = None
) -> Agent:
    if name not in AGENTS:
        raise ValueError(f"unknown agent {name!r}; choose from {', '.join(AGENTS)}")
    from declutter.agents.oracle.parts import make_oracle_agent

    agent = make_oracle_agent()
    seq, seg, match = resolve_parts(sequencer, segmenter, matcher)
    if seq == "oracle":
        return agent
    from declutter.agents.base import ModularAgent
    from declutter.agents.oracle.instance_bridge import OracleBodyOfInstance
    from declutter.agents.sequencers.registry import make_sequencer

    part = make_sequencer(seq, segmenter=seg, matcher=match)
    if seg != "oracle":  # the oracle grasper acts on bodies: it is told which body each instance shows
        part = OracleBodyOfInstance(part)
    return ModularAgent(part, agent.grasper, agent.placer, name=agent_label(name, sequencer, segmenter, matcher))


def describe_parts(name: str, sequencer: str | None = None, segmenter: str | None = None, matcher=None) -> dict:
    """Which implementation each part runs and which parts read ground truth, for reports."""
    if name not in AGENTS:
        raise ValueError(f"unknown agent {name!r}; choose from {', '.join(AGENTS)}")
    seq, seg, match = resolve_parts(sequencer, segmenter, matcher)
    parts = {"segmenter": seg, "matcher": match, "sequencer": seq, "grasper": "oracle", "placer": "oracle"}
    parts["ground_truth"] = sorted(k for k, v in parts.items() if v.startswith("oracle") or v.startswith("none"))
    return parts
