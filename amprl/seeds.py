"""Every random stream of a run, derived from ``train.seed`` here and nowhere else.

The offsets are history, not design: changing one changes every run's draws (and the lag-0 equivalence of
``amprl train`` and the cluster rests on both drivers deriving the same streams). Streams of different kinds
(a numpy generator, a torch one, one on the device) may share an offset: they never draw the same numbers.
"""

from __future__ import annotations

import hashlib

DISC = 1  # numpy: D's reference draws and the embedded replay (one stream, in that order)
ACTION_NOISE = 2  # torch: the behaviour policy's action noise (the embedded trainer's and each actor's)
PPO = 3  # torch: PPO's minibatch order
DEVICE_LOOP = 3  # torch on the device: env.warp_loop=device's resets and goals
REPLAY = 11  # numpy: the replay service's sampling
CLUSTER_ACTOR_STRIDE = 1000  # `cluster up` starts actor i with train.seed + 1000 · i


def stream(seed: int, offset: int) -> int:
    """The seed of one stream of a run seeded ``seed`` (an offset above)."""
    return seed + offset


def cluster_actor_seed(seed: int, i: int) -> int:
    """The ``--seed`` `cluster up` gives its actor ``i`` (actor 0 draws what the embedded trainer draws)."""
    return seed + CLUSTER_ACTOR_STRIDE * i


def identity_seed(actor_id: str, base_seed: int) -> int:
    """The env and action seed of an actor started without ``--seed``: from its id and the run's seed."""
    digest = hashlib.sha256(f"{base_seed}:{actor_id}".encode()).digest()
    return int.from_bytes(digest[:4], "little") & 0x3FFFFFFF  # leaves room for the offsets of the streams
