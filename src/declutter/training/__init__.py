"""Training of the learned parts: data generation, loops, checkpoints."""
