"""Worlds of training episodes, sampled per episode (jax, inside the jitted iteration):
a track from the pool with a random start along it, small joint offsets, and optionally a
random push. ARS asks for them with its keys; the +/- rollouts of a direction share theirs.
"""

from __future__ import annotations

import dataclasses

from lmpc_jax.world.pushes import PushConfig, sample_pushes
from lmpc_jax.world.start import sample_joint_noise


@dataclasses.dataclass(frozen=True)
class WorldConfig:
    """What varies between training episodes besides the track: pushes."""

    pushes: PushConfig = PushConfig()
    """random pushes in the training episodes (off by default: the paper's training)"""


def training_worlds(
    pool,
    start_range,
    pushes: PushConfig | None,
    nu: int,
    keys,
    shape,
    randomize=None,
    *,
    slope_limit=None,
    curriculum: bool = False,
):
    """Worlds of `shape` episodes: {"track": breakpoints (*shape, K+1), "joint_noise"
    (*shape, nu), "pushes" (*shape, 1, 4) when pushes.probability > 0, and "rand" (the
    episodes' draws of `world.randomize`) when `randomize` = (spec, dt, n_body) is given}.

    keys = (k_tracks, k_starts): tracks and start positions from the first, joint offsets
    from the second, pushes from fold_in(k_starts, 1), randomisation from fold_in(k_starts,
    2) (so worlds without pushes or randomisation are the same whether they are on or off).

    With `curriculum`, only pool tracks whose steepest segment is within slope_limit (rad,
    a traced scalar: `ARSHyper.slope_limit`) are drawn (`tracks.sample_tracks`); without
    it slope_limit is ignored and the draws are those of a run without a curriculum."""
    import jax

    from lmpc_jax.tracks import sample_tracks

    k_trk, k_rst = keys
    worlds = {
        "track": sample_tracks(
            k_trk, pool, shape, start_range, slope_limit if curriculum else None
        ),
        "joint_noise": sample_joint_noise(k_rst, tuple(shape) + (nu,)),
    }
    if pushes is not None and pushes.probability > 0:
        worlds["pushes"] = sample_pushes(pushes, jax.random.fold_in(k_rst, 1), tuple(shape))
    if randomize is not None and randomize[0]:
        from lmpc_jax.world.randomize import sample_jax

        spec, dt, n_body = randomize
        worlds["rand"] = sample_jax(spec, jax.random.fold_in(k_rst, 2), shape, dt, n_body)
    return worlds


def sampler(
    pool,
    start_range,
    pushes: PushConfig | None,
    nu: int,
    randomize=None,
    curriculum: bool = False,
):
    """`training_worlds` with its settings bound: (keys, shape[, slope_limit]) -> worlds.
    randomize: (spec, control dt s, number of bodies) or None; curriculum: honour the
    slope limit (a slope curriculum, `lmpc_jax.curriculum`)."""
    start_range = tuple(start_range)

    def sample(keys, shape, slope_limit=None):
        return training_worlds(
            pool,
            start_range,
            pushes,
            nu,
            keys,
            shape,
            randomize,
            slope_limit=slope_limit,
            curriculum=curriculum,
        )

    return sample
