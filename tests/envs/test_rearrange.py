import gymnasium as gym
import pytest
from gymnasium.utils.env_checker import check_env

import declutter  # noqa: F401  (registers the environment)


# The pose is in metres and radians on the table (as in Ravens), not rescaled to [-1, 1]:
# check_env's advice about that is a recommendation, not a failure.
@pytest.mark.filterwarnings("ignore:.*symmetric and normalized space")
def test_check_env():
    env = gym.make("declutter/Rearrange-v0", setting="rot", objects="test")
    try:
        check_env(env.unwrapped, skip_render_check=True)
    finally:
        env.close()
