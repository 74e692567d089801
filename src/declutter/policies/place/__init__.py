"""Learned PLACE by template matching (paper §3.2): where the held object goes, or the bin."""

from declutter.policies.place.configuration import PlaceConfig
from declutter.policies.place.modeling import PlaceNet

__all__ = ["PlaceConfig", "PlaceNet"]
