"""Learned models, one folder each with its configuration and network (LeRobot style)."""
