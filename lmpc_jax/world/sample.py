"""Worlds of training episodes, sampled per episode (jax, inside the jitted iteration):
a track from the pool with a random start along it, small joint offsets, and optionally a
random push. ARS asks for them with its keys; the +/- rollouts of a direction share theirs.
"""

from __future__ import annotations

import dataclasses
import functools

from lmpc_jax.world.pushes import PushConfig, sample_pushes
from lmpc_jax.world.start import sample_joint_noise


@dataclasses.dataclass(frozen=True)
class WorldConfig:
    """What varies between training episodes besides the track: pushes."""

    pushes: PushConfig = PushConfig()
    """random pushes in the training episodes (off by default: the paper's training)"""


def training_worlds(pool, start_range, pushes: PushConfig | None, nu: int, keys, shape):
    """Worlds of `shape` episodes: {"track": breakpoints (*shape, K+1), "joint_noise"
    (*shape, nu), and "pushes" (*shape, 1, 4) when pushes.probability > 0}.

    keys = (k_tracks, k_starts): tracks and start positions from the first, joint offsets
    from the second, pushes from fold_in(k_starts, 1) (so worlds without pushes are the
    same whether pushes are on or off)."""
    import jax

    from lmpc_jax.tracks import sample_tracks

    k_trk, k_rst = keys
    worlds = {
        "track": sample_tracks(k_trk, pool, shape, start_range),
        "joint_noise": sample_joint_noise(k_rst, tuple(shape) + (nu,)),
    }
    if pushes is not None and pushes.probability > 0:
        worlds["pushes"] = sample_pushes(pushes, jax.random.fold_in(k_rst, 1), tuple(shape))
    return worlds


def sampler(pool, start_range, pushes: PushConfig | None, nu: int):
    """`training_worlds` with its settings bound: (keys, shape) -> worlds."""
    return functools.partial(training_worlds, pool, tuple(start_range), pushes, nu)
