"""Agents by name, as the CLI and the evaluation workers build them."""

from __future__ import annotations

from declutter.agents.base import Agent

AGENTS = ("oracle",)


def make_agent(name: str, sequencer: str | None = None) -> Agent:
    """``sequencer`` swaps the agent's sequencing part (see ``agents.sequencers.registry``)."""
    if name == "oracle":
        from declutter.agents.oracle.parts import make_oracle_agent

        agent = make_oracle_agent()
        if sequencer not in (None, "oracle"):
            from declutter.agents.base import ModularAgent
            from declutter.agents.sequencers.registry import make_sequencer

            agent = ModularAgent(make_sequencer(sequencer), agent.grasper, agent.placer, name=f"oracle+{sequencer}")
        return agent
    raise ValueError(f"unknown agent {name!r}; choose from {', '.join(AGENTS)}")


def describe_parts(name: str, sequencer: str | None = None) -> dict:
    """Which implementation each part runs and which parts read ground truth, for reports."""
    if name != "oracle":
        raise ValueError(f"unknown agent {name!r}; choose from {', '.join(AGENTS)}")
    seq = sequencer or "oracle"
    parts = {"segmenter": "oracle", "matcher": "oracle", "sequencer": seq, "grasper": "oracle", "placer": "oracle"}
    if seq == "oracle":
        parts["segmenter"] = parts["matcher"] = "none (reads poses)"
    parts["ground_truth"] = sorted(k for k, v in parts.items() if v.startswith("oracle") or v.startswith("none"))
    return parts
