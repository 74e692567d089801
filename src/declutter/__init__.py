"""declutter: selective object rearrangement in clutter, in PyBullet."""

__version__ = "0.1.0"


def _register_envs() -> None:
    try:
        from gymnasium.envs.registration import register, registry
    except ImportError:  # gymnasium is optional for the core library
        return
    if "declutter/Rearrange-v0" not in registry:
        register(id="declutter/Rearrange-v0", entry_point="declutter.envs.rearrange:RearrangeEnv")


_register_envs()
