"""Goal-conditioned PUSH / GRASP Q-network on heightmaps (paper §3.1, after VPG)."""

from declutter.policies.push_grasp.configuration import PushGraspConfig
from declutter.policies.push_grasp.modeling import PushGraspNet

__all__ = ["PushGraspConfig", "PushGraspNet"]
