"""Learned instance segmentation from RGB-D: a small U-Net with foreground, centre and offset
heads (Panoptic-DeepLab style), clustered into instances by centre voting."""

from declutter.perception.segmentation.configuration import SegNetConfig
from declutter.perception.segmentation.modeling import SegNet

__all__ = ["SegNet", "SegNetConfig"]
