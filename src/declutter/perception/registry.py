"""Segmenters and matchers by name, as ``--segmenter`` / ``--matcher`` choose them."""

from __future__ import annotations

from pathlib import Path

from declutter.perception.base import Matcher, Segmenter

# ``learned-network``: the learned segmenter without its depth split (an ablation).
# ``learned-v2``: the same segmenter with session 29's SegNet weights (``assets/weights/segnet-v2``,
# trained on twice the data). It segments test scenes better, but the learned agent did no better
# with it on the rows measured (README, "Perception figures").
# ``learned-edge``: the learned segmenter whose instances lie on the workspace where their top
# surface does (``ImageSegmenter.top_split``); graspers then also move their grid over objects
# near the workspace's edge (session 38, README "Learned agent figures"). The learned agent's
# segmenter since session 41 (``agents.registry.LEARNED_PARTS``); ``learned`` was before.
SEGMENTERS = ("learned", "learned-v2", "learned-edge", "learned-network", "geometric", "oracle")
# ``learned-flip``: the learned matcher whose turn estimate also checks the half turn with the
# overlay shifted (``MatcherConfig.half_turn_shift_cells``), which ``learned-v2``'s fuller masks
# of long objects need (README, "Perception figures").
# ``learned-volume``: the learned matcher with session 36's volume cues: the volume penalty
# (``MatcherConfig.volume_weight``) and successors of about a lost object's volume
# (``TrackingConfig.volume_ratio``).
# ``learned-claim``: the learned matcher that lets an object about to go to the bin take a goal
# it looks more like than what holds it (``MatcherConfig.claim_margin``, session 39); the
# learned agent's matcher in sessions 41-43.
# ``learned-claim-volume``: ``learned-claim`` with ``learned-volume``'s cues (session 42: a soup
# can target binned while a plum took its goal was the commonest pair in both clutter rows).
# ``learned-claim-flip``: ``learned-claim`` with ``learned-flip``'s half-turn check (session 44:
# half-turned screwdrivers and spoons carried rot's rotation error over 10 degrees); the
# learned agent's matcher since session 44.
LEARNED_MATCHERS = (
    "learned",
    "learned-flip",
    "learned-volume",
    "learned-claim",
    "learned-claim-volume",
    "learned-claim-flip",
)
MATCHERS = (*LEARNED_MATCHERS, "oracle")
# One line each for ``--help``: the commands list every name registered here.
SEGMENTER_HELP = {
    "learned": "instances lie where their median point does",
    "learned-v2": "session 29's weights",
    "learned-edge": "instances lie where their top surface does; the learned agent's",
    "learned-network": "no depth split",
    "geometric": "no learning",
    "oracle": "simulator masks; brings the exact-ged sequencer",
}
MATCHER_HELP = {
    "learned": "no claim before the bin",
    "learned-flip": "half-turn check in the turn estimate",
    "learned-volume": "volume cues",
    "learned-claim": "an object bound for the bin may take a goal it looks more like",
    "learned-claim-volume": "learned-claim with volume cues",
    "learned-claim-flip": "learned-claim with the half-turn check; the learned agent's",
    "oracle": "simulator identities; the default with the oracle segmenter",
}


def describe(names, notes: dict[str, str]) -> str:
    """``a (note), b (note) or c (note)``, for a command's help."""
    parts = [f"{n} ({notes[n]})" for n in names]
    return ", ".join(parts[:-1]) + " or " + parts[-1] if len(parts) > 1 else parts[0]


def make_segmenter(name: str, weights: str | Path | None = None) -> Segmenter:
    if name in ("learned", "learned-v2", "learned-edge", "learned-network"):
        from declutter.perception.learned import SEGNET_V2_WEIGHTS, LearnedSegmenter, LearnedSegmenterConfig

        config = LearnedSegmenterConfig(split_step=0.0) if name == "learned-network" else None
        if weights is None and name == "learned-v2":
            weights = SEGNET_V2_WEIGHTS
        return LearnedSegmenter(weights, config=config, top_split=name == "learned-edge")
    if name == "geometric":
        from declutter.perception.geometric import GeometricSegmenter

        return GeometricSegmenter()
    if name == "oracle":
        from declutter.perception.oracle import OracleSegmenter

        return OracleSegmenter()
    raise ValueError(f"unknown segmenter {name!r}; choose from {', '.join(SEGMENTERS)}")


def make_matcher(name: str, weights: str | Path | None = None) -> Matcher:
    if name in LEARNED_MATCHERS:
        from declutter.perception.matching.matcher import LearnedMatcher, MatcherConfig
        from declutter.perception.matching.tracking import TrackingConfig

        config = {
            "learned-flip": MatcherConfig(half_turn_shift_cells=15),
            "learned-volume": MatcherConfig(volume_weight=2.0, tracking=TrackingConfig(volume_ratio=2.5)),
            "learned-claim": MatcherConfig(claim_margin=0.0),
            "learned-claim-volume": MatcherConfig(
                volume_weight=2.0, claim_margin=0.0, tracking=TrackingConfig(volume_ratio=2.5)
            ),
            "learned-claim-flip": MatcherConfig(claim_margin=0.0, half_turn_shift_cells=15),
        }.get(name)
        return LearnedMatcher(weights, config=config)
    if name == "oracle":
        from declutter.perception.oracle import OracleMatcher

        return OracleMatcher()
    raise ValueError(f"unknown matcher {name!r}; choose from {', '.join(MATCHERS)}")
