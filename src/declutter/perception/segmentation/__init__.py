"""Learned instance segmentation from RGB-D: a small U-Net with foreground, centre, offset and
(optionally) object-boundary heads. Instances are read off either by centre voting
(Panoptic-DeepLab style) or, with the boundary head, as connected foreground pieces between
predicted boundaries (the shipped model)."""

from declutter.perception.segmentation.configuration import SegNetConfig
from declutter.perception.segmentation.modeling import SegNet

__all__ = ["SegNet", "SegNetConfig"]
