import gymnasium as gym
from gymnasium.utils.env_checker import check_env

import declutter  # noqa: F401  (registers the environment)


def test_check_env():
    env = gym.make("declutter/Rearrange-v0", setting="rot", objects="test")
    try:
        check_env(env.unwrapped, skip_render_check=True)
    finally:
        env.close()
