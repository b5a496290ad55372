"""amprl: Adversarial Motion Priors for MuJoCo characters."""

import os

__version__ = "0.1.0"

# Headless offscreen rendering by default (must be set before mujoco is first imported).
os.environ.setdefault("MUJOCO_GL", "egl")
# gRPC's fork handlers exist for fork *without* exec. In grpcio 1.86 the core has them on while the
# Python layer has them off (grpc/grpc#41433 calls that mixed state a source of problems). Every process
# amprl starts is fork+exec (subprocess), and `amprl cluster up` was seen stuck for minutes in fork()
# under load, inside gRPC's prefork handler (py-spy: Popen → fork → cygrpc). Turning the handlers off
# before grpc is first imported is the documented fix for fork+exec [grpc/grpc#14056]; an explicit
# setting in the environment wins.
os.environ.setdefault("GRPC_ENABLE_FORK_SUPPORT", "false")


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
