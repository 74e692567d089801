"""Graspers that act from pixels: the learned Q-network and a depth-only heuristic baseline."""
