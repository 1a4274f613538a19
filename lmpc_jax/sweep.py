"""Hyperparameter sweeps as one compiled call: `jax.vmap` of the ARS iteration over
configurations (learning rate, noise, top-b share, seed), on the MJX backend.

    from lmpc_jax.sweep import sweep
    res = sweep("rabbit", lrs=(0.01, 0.03), noises=(0.02, 0.04), seeds=(0, 1), iterations=20)
    res["metrics"]["reward_policy"]   # (n_configs, iterations)
"""

from __future__ import annotations

import functools
import itertools

import numpy as np

from lmpc_jax.ars import ARSConfig
from lmpc_jax.tracks import TrackConfig


def sweep(
    robot_name: str = "rabbit",
    lrs=(0.03,),
    noises=(0.04,),
    top_fracs=(0.5,),
    seeds=(0,),
    iterations: int = 10,
    ars: ARSConfig | None = None,
    tracks: TrackConfig | None = None,
    warmup_rollouts: int = 8,
    progress: bool = True,
):
    """Train every (seed, lr, noise, top_frac) combination side by side.

    Returns {"configs": list of dicts, "metrics": {name: (n_configs, iterations)},
    "params": the final params of each configuration (numpy, leading axis n_configs)}.
    """
    import jax
    import jax.numpy as jnp

    from lmpc_jax import ars as ars_mod
    from lmpc_jax import tracks as tracks_mod
    from lmpc_jax.env import LmpcEnv
    from lmpc_jax.robots import get_robot
    from lmpc_jax.train import TrainConfig, seed_state
    from lmpc_jax.world import sample

    robot = get_robot(robot_name)
    ars = ars or ARSConfig(n_directions=8, tracks_per_direction=1, episode_seconds=5.0)
    tracks = tracks or TrackConfig()
    env = LmpcEnv.create(robot)
    pool = tracks_mod.track_pool(tracks)
    floor = jnp.asarray(robot.obs_std_floor, jnp.float32)
    grid = list(itertools.product(seeds, lrs, noises, top_fracs))
    if not grid:
        raise ValueError("the sweep is empty: give at least one value of each hyperparameter")
    configs = [
        {"seed": int(s), "lr": float(lr), "noise": float(nz), "top_frac": float(tf)}
        for s, lr, nz, tf in grid
    ]
    for c in configs:
        ars_mod.ARSHyper.create(c["lr"], c["noise"], c["top_frac"])  # validates the values
    # one seed state per PRNG seed (the warm-up rollouts), shared by its configurations
    seed_states = {}
    for s in sorted(set(seeds)):
        cfg = TrainConfig(robot=robot_name, ars=ars, tracks=tracks, warmup_rollouts=warmup_rollouts)
        seed_states[s] = seed_state(env, robot, cfg, pool, jax.random.PRNGKey(s), "mjx")
    states = [seed_states[c["seed"]] for c in configs]
    states = [
        st.replace(opt_state=ars_mod.make_optimizer(c["lr"], ars.optimizer).init(st.params["M"]))
        for st, c in zip(states, configs, strict=True)
    ]
    state = jax.tree_util.tree_map(lambda *x: jnp.stack(x), *states)
    hyper = ars_mod.ARSHyper(
        lr=jnp.asarray([c["lr"] for c in configs], jnp.float32),
        noise=jnp.asarray([c["noise"] for c in configs], jnp.float32),
        top_frac=jnp.asarray([c["top_frac"] for c in configs], jnp.float32),
        slope_limit=jnp.full((len(configs),), jnp.inf, jnp.float32),  # no curriculum
    )
    worlds = sample.sampler(pool, tracks.start_range_m, None, env.nu)
    step = jax.jit(jax.vmap(functools.partial(ars_mod.iteration, env, ars, worlds, floor)))
    rows = []
    it = range(iterations)
    if progress:
        from tqdm.auto import tqdm

        it = tqdm(it, desc=f"sweep x{len(configs)}", unit="it")
    for _ in it:
        state, m = step(state, hyper)
        rows.append(jax.device_get(m))
    metrics = {k: np.stack([r[k] for r in rows], axis=1) for k in rows[0]} if rows else {}
    return {
        "configs": configs,
        "metrics": metrics,
        "params": jax.tree_util.tree_map(np.asarray, state.params),
    }
