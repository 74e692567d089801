"""Perception: instance segmentation of RGB-D images and current-to-goal object matching."""
