"""Placers that act from pixels: the learned template-matching placer."""
