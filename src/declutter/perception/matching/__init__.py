"""Current-to-goal object matching: learned descriptors of top-down object crops, the
Hungarian assignment, and planar rotation by template matching."""

from declutter.perception.matching.configuration import MatchNetConfig
from declutter.perception.matching.modeling import MatchNet

__all__ = ["MatchNet", "MatchNetConfig"]
