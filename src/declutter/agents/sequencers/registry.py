"""Sequencers by name, as ``declutter eval --sequencer`` chooses them."""

from __future__ import annotations

from pathlib import Path

from declutter.agents.base import Sequencer

SEQUENCERS = ("oracle", "simgnn", "simgnn-strays-first", "exact-ged", "position-graph", "none")
SIMGNN_WEIGHTS = Path(__file__).resolve().parents[2] / "assets" / "weights" / "simgnn"


def make_sequencer(
    name: str, weights: str | Path | None = None, segmenter: str = "oracle", matcher: str = "oracle"
) -> Sequencer:
    """``oracle``: ground-truth ordering; the rest rank instances of the named segmenter's masks."""
    from declutter.agents.sequencers.graph import ExactGEDScorer, GraphSequencer, GraphSequencerConfig
    from declutter.graphs.scene_graph import GraphConfig
    from declutter.perception.registry import make_matcher, make_segmenter

    if name == "oracle":
        from declutter.agents.oracle.parts import OracleSequencer

        return OracleSequencer()
    if name not in SEQUENCERS:
        raise ValueError(f"unknown sequencer {name!r}; choose from {', '.join(SEQUENCERS)}")
    seg, match = make_segmenter(segmenter), make_matcher(matcher)
    if name == "exact-ged":
        return GraphSequencer(seg, match, ExactGEDScorer(), name=name)
    if name == "position-graph":
        cfg = GraphSequencerConfig(graph=GraphConfig(kind="position"))
        return GraphSequencer(seg, match, ExactGEDScorer(), cfg, name=name)
    if name == "none":
        return GraphSequencer(seg, match, None, name=name)
    if name in ("simgnn", "simgnn-strays-first"):
        from declutter.agents.sequencers.simgnn import SimGNNScorer

        cfg = GraphSequencerConfig(strays_first=name == "simgnn-strays-first")
        return GraphSequencer(seg, match, SimGNNScorer(weights or SIMGNN_WEIGHTS), cfg, name=name)
    raise ValueError(f"unknown sequencer {name!r}; choose from {', '.join(SEQUENCERS)}")
