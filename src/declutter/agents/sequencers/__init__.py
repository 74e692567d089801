"""Sequencers that rank objects from segmentation masks and scene graphs (paper Alg. 2)."""
