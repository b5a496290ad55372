"""amprl: Adversarial Motion Priors for MuJoCo characters."""

import os

__version__ = "0.1.0"

# Headless offscreen rendering by default (must be set before mujoco is first imported).
os.environ.setdefault("MUJOCO_GL", "egl")


def _register_gymnasium() -> None:
    """Make ``gymnasium.make("amprl/Humanoid-v0")`` work after ``import amprl``."""
    try:
        from gymnasium.envs.registration import register, registry
    except ImportError:  # pragma: no cover - gymnasium is a dependency
        return
    if "amprl/Humanoid-v0" not in registry:
        register(id="amprl/Humanoid-v0", entry_point="amprl.env.gym:AmprlHumanoidEnv",
                 vector_entry_point="amprl.env.gym:AmprlVectorEnv")


_register_gymnasium()
