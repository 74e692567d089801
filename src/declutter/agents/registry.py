"""Agents by name, as the CLI and the evaluation workers build them."""

from __future__ import annotations

from declutter.agents.base import Agent

AGENTS = ("oracle",)


def make_agent(name: str) -> Agent:
    if name == "oracle":
        from declutter.agents.oracle.parts import make_oracle_agent

        return make_oracle_agent()
    raise ValueError(f"unknown agent {name!r}; choose from {', '.join(AGENTS)}")
