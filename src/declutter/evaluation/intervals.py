"""How far a completion rate over 100 episodes can be trusted.

A row of Table 2 is 100 episodes, so 94 % and 96 % are not told apart: the Wilson interval
says how wide the uncertainty is, and the exact sign test over the episodes two runs disagree
on says whether one agent beats another on the same episodes (the same seed gives both runs
the same scenes, so the comparison is paired).
"""

from __future__ import annotations

import math

Z_95 = 1.959963984540054  # two-sided 95 % quantile of the standard normal


def wilson_interval(successes: int, trials: int, z: float = Z_95) -> tuple[float, float]:
    """The Wilson score interval of a binomial rate, as fractions; (nan, nan) for no trials."""
    if trials < 0 or not 0 <= successes <= trials:
        raise ValueError(f"need 0 <= successes <= trials, got {successes} of {trials}")
    if trials == 0:
        return math.nan, math.nan
    p = successes / trials
    denominator = 1 + z * z / trials
    centre = (p + z * z / (2 * trials)) / denominator
    half = z * math.sqrt(p * (1 - p) / trials + z * z / (4 * trials * trials)) / denominator
    low = 0.0 if successes == 0 else max(0.0, centre - half)  # exact at the ends, not 1 - 1e-16
    high = 1.0 if successes == trials else min(1.0, centre + half)
    return low, high


def sign_test_p(gained: int, lost: int) -> float:
    """Two-sided exact sign test: the chance of a split at least this uneven between episodes
    gained and lost if either run were as likely to win each disagreement. 1.0 when none differ."""
    if gained < 0 or lost < 0:
        raise ValueError(f"counts must be >= 0, got {gained} and {lost}")
    n = gained + lost
    if n == 0:
        return 1.0
    k = min(gained, lost)
    tail = sum(math.comb(n, i) for i in range(k + 1)) / 2**n
    return min(1.0, 2 * tail)


def completion_interval(summary: dict) -> tuple[float, float]:
    """The Wilson interval of an evaluation summary's completion rate."""
    episodes = summary["episodes"]
    if episodes == 0:
        return math.nan, math.nan
    return wilson_interval(round(summary["completion_rate"] * episodes), episodes)
