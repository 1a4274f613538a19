"""The parts of an ARS training that compute: the iteration function of a backend, the
seed state (observation statistics from the seed's own episodes), the run's randomised
worlds, and the abstract state that checkpoints restore into."""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from lmpc_jax.train import TrainConfig

import functools


def randomize_of(cfg: TrainConfig, env):
    """(spec, control dt, number of the robot's bodies: terrain slots left out) of the
    run's randomised worlds, or None."""
    from lmpc_jax.world import randomize
    from lmpc_jax.world.terrain_window import robot_bodies

    spec = randomize.load(cfg.randomize)
    return (spec, env.dt, robot_bodies(env.model)) if spec else None


def make_iteration(env, cfg: TrainConfig, sample_worlds, floor, backend: str, cluster=None):
    """The ARS iteration function (state, hyper) -> (state, metrics) for a backend.

    mjx: the whole iteration is one jitted function. mujoco: the jitted `ask` and world
    sampling, the episodes in MuJoCo C (mujoco.batch), the jitted `tell`; same sampling
    and update. With a `cluster` of several processes (`lmpc_jax.distributed`): each
    process rolls out its share, the sums are all-gathered, every process updates.
    """
    import jax

    from lmpc_jax import ars

    if cluster is not None and cluster.count > 1:
        return _distributed_iteration(env, cfg, sample_worlds, floor, backend, cluster)
    if backend == "mjx":
        return jax.jit(functools.partial(ars.iteration, env, cfg.ars, sample_worlds, floor))
    from lmpc_jax.episode.cpu import Episodes
    from lmpc_jax.episode.metrics import TRAINING

    cpu = Episodes(env.robot, env.model)
    shape = (cfg.ars.n_directions + 1, cfg.ars.tracks_per_direction)

    @jax.jit
    def ask(state, hyper):
        asked, pb, keys = ars.ask(cfg.ars, state, hyper, env.robot.mirror)
        worlds = sample_worlds(keys, shape, hyper.slope_limit)
        return asked, pb, ars.rollout_worlds(cfg.ars, worlds)

    tell = jax.jit(functools.partial(ars.tell, cfg.ars, floor))
    n_steps = ars.n_episode_steps(env, cfg.ars)

    def step(state, hyper):
        asked, pb, worlds = ask(state, hyper)
        out = cpu.run(*jax.device_get((pb, worlds)), n_steps, metrics=TRAINING)
        out = {
            k: jax.numpy.asarray(v, jax.numpy.float32 if v.dtype.kind == "f" else None)
            for k, v in out.items()
        }
        return tell(state, hyper, asked, out)

    return step


def _distributed_iteration(env, cfg: TrainConfig, sample_worlds, floor, backend, cluster):
    """The iteration of one process of several: the whole `ask` and worlds (same key in
    every process), the episodes of this process's rows only, all-gather of the sums in
    rollout order, the same jitted `tell` as one process, then process 0's new state
    broadcast (so float differences between hosts can never make them drift)."""
    import jax
    import jax.numpy as jnp

    from lmpc_jax import ars, distributed
    from lmpc_jax.episode.metrics import TRAINING

    shape = (cfg.ars.n_directions + 1, cfg.ars.tracks_per_direction)
    R = (2 * cfg.ars.n_directions + 1) * cfg.ars.tracks_per_direction
    rows = distributed.share(R, cluster.index, cluster.count)
    n_steps = ars.n_episode_steps(env, cfg.ars)

    @jax.jit
    def ask(state, hyper):
        asked, pb, keys = ars.ask(cfg.ars, state, hyper, env.robot.mirror)
        worlds = ars.rollout_worlds(cfg.ars, sample_worlds(keys, shape, hyper.slope_limit))
        mine = jax.tree_util.tree_map(lambda a: a[rows], (pb, worlds))
        return asked, *mine

    tell = jax.jit(functools.partial(ars.tell, cfg.ars, floor))
    if backend == "mjx":
        from lmpc_jax.episode import mjx as episode

        rollout = episode.jitted(env, n_steps)  # the warm-up's function: traced once

        def roll(pb, worlds):
            return jax.device_get(rollout(pb, worlds))
    else:
        from lmpc_jax.episode.cpu import Episodes

        cpu = Episodes(env.robot, env.model, nthread=cluster.threads)

        def roll(pb, worlds):
            return cpu.run(*jax.device_get((pb, worlds)), n_steps, metrics=TRAINING)

    def step(state, hyper):
        asked, pb, worlds = ask(state, hyper)
        out = distributed.gather_rows(roll(pb, worlds), R, cluster)
        out = {k: jnp.asarray(v) for k, v in out.items()}
        new, metrics = tell(state, hyper, asked, out)
        return distributed.broadcast(new), metrics

    return step


def seed_state(env, robot, cfg: TrainConfig, pool, key, backend: str = "mjx"):
    """The seed policy with observation statistics from its own rollouts, as ARSState.

    The statistics come from `cfg.warmup_rollouts` episodes of the seed (worlds without
    pushes) on the chosen backend; the seed is then re-expressed in those units (its
    actions are unchanged).
    """
    import jax
    import jax.numpy as jnp

    from lmpc_jax import ars, policy
    from lmpc_jax.world import sample

    start = policy.seed_params(robot)
    if cfg.init is not None:
        from lmpc_jax.policy_file import load_policy

        start = load_policy(cfg.init).params
    seed = jax.tree_util.tree_map(lambda x: jnp.asarray(x, jnp.float32), start)
    k_stats, k_state = jax.random.split(key)
    n_steps = ars.n_episode_steps(env, cfg.ars)
    n = cfg.warmup_rollouts
    worlds_of = sample.sampler(pool, cfg.tracks.start_range_m, None, env.nu)
    worlds = jax.jit(lambda k: worlds_of(tuple(jax.random.split(k)), (n,)))(k_stats)
    pb = {k: jnp.broadcast_to(v, (n,) + v.shape) for k, v in seed.items()}
    if backend == "mjx":
        from lmpc_jax.episode import mjx as episode

        out = episode.jitted(env, n_steps)(pb, worlds)
    else:
        from lmpc_jax.episode.cpu import Episodes
        from lmpc_jax.episode.metrics import TRAINING

        out = Episodes(robot, env.model).run(
            *jax.device_get((pb, worlds)), n_steps, metrics=TRAINING
        )
        out = {k: jnp.asarray(v) for k, v in out.items()}
    stats = ars.stats_of(out, seed["mu"])
    floor = jnp.asarray(robot.obs_std_floor, jnp.float32)
    params = ars.renormalise(seed, stats.mean, stats.std(floor), preserve=True)
    state = ars.init_state(params, k_state, cfg.lr, cfg.ars.optimizer)
    return state.replace(obs_stats=stats)


def seed_state_template(robot, optimizer: str = "sgd"):
    """The abstract ARSState of a training run of `robot` (for restoring checkpoints)."""
    from lmpc_jax import ars, policy

    return ars.state_template(policy.seed_params(robot), optimizer)
