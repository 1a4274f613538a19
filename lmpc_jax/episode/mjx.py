"""The MJX episode: one jitted scan over control steps, vmapped over a batch of worlds.

Used by ARS (training rollouts), evaluation, the behaviour checks, the experiments and the
sweeps. An episode is (env, policy params, world) -> per-episode sums (`metrics`): memory
is O(1) in its length. A world is a dict:

    track        breakpoints {"x", "z", "slope"} (K+1,) / (K,)
    joint_noise  (nu,) initial joint offsets (rad)
    pushes       (P, 4) rows (t0 s, fx N, fy N, dur s), t0 = inf for none (optional)

A fallen robot is frozen: its (possibly non-finite) state is never used again. The env
(`lmpc_jax.env.LmpcEnv`, or a test double) provides reset, policy_step, pose (the torso
pose dict) and finite (bool: the physics state is finite).
"""

from __future__ import annotations

import functools
import weakref

import jax
import jax.numpy as jnp

from lmpc_jax.episode import metrics as em


def n_steps_of(env, seconds: float) -> int:
    """Control steps in `seconds` (at least one)."""
    return max(1, int(round(seconds / env.dt)))


def run(env, params, world, n_steps: int, metrics=em.TRAINING, settle_steps: int = 0):
    """One episode of the linear policy `params`: dict of the requested `metrics` (see
    `lmpc_jax.episode.metrics`) and `fell`. Torso roll / pitch peaks count from control
    step `settle_steps` on (1-based: from the end of that step)."""
    return _steps(env, params, _start(env, world, metrics), n_steps, settle_steps)


def _start(env, world, metrics):
    """(initial scan carry, torso x at the start) of an episode in `world`."""
    kw = {k: world[k] for k in ("pushes", "rand") if k in world}
    state = env.reset(jax.random.PRNGKey(0), world["track"], joint_noise=world["joint_noise"], **kw)
    acc0 = em.init(metrics, (), state.obs.shape[-1], jnp)
    return (state, jnp.ones((), bool), acc0), env.pose(state)["x"]


def _steps(env, params, start, n_steps: int, settle_steps: int):
    """The episode's scan from `_start`'s carry: the metrics dict."""
    init, x_start = start

    def body(carry, k):
        st, alive, acc = carry
        new = env.policy_step(st, params)
        record = {
            "alive": alive,
            "live": alive & env.finite(new),
            "obs": st.obs,
            "reward": new.reward,
            "pose": env.pose(new),
            "x_start": x_start,
            "center": params["mu"],
            "peak_angles": k + 1 >= settle_steps,
        }
        acc = em.update(acc, record)
        st = jax.tree_util.tree_map(lambda a, b: jnp.where(alive, b, a), st, new)
        return (st, alive & ~(new.done > 0), acc), None

    (_, alive, acc), _ = jax.lax.scan(body, init, jnp.arange(n_steps))
    return em.finish(acc, alive)


def batched(
    env,
    params,
    worlds,
    n_steps: int,
    metrics=em.TRAINING,
    settle_steps: int = 0,
    shared_params: bool = False,
):
    """`run` vmapped over a flat batch: params (R, ...) (or one policy for all with
    `shared_params`), worlds (R, ...).

    With several local devices the batch is sharded over them (padded to a multiple of
    their count); results are identical to one device's. In a multi-process run each
    process shards its own share over its own devices (`lmpc_jax.distributed` gathers).
    """
    n_dev = jax.local_device_count()
    R = worlds["joint_noise"].shape[0]

    p_axis = None if shared_params else 0

    def fn(p, w):
        # the starts first, in a vmap of their own: its outputs are all batched, so the
        # episode scan's carry is batched from the start and the scan's batching rule
        # batches the (large) step once instead of iterating towards a fixed point
        start = jax.vmap(lambda w: _start(env, w, metrics))(w)
        steps = functools.partial(_steps, env, n_steps=n_steps, settle_steps=settle_steps)
        return jax.vmap(steps, in_axes=(p_axis, 0))(p, start)

    if n_dev == 1:
        return fn(params, worlds)
    from jax.sharding import PartitionSpec

    pad = (-R) % n_dev
    mesh = jax.make_mesh(
        (n_dev,),
        ("rollouts",),
        axis_types=(jax.sharding.AxisType.Auto,),
        devices=jax.local_devices(),
    )

    def prep(x):
        return jnp.concatenate([x, jnp.repeat(x[-1:], pad, axis=0)], axis=0) if pad else x

    worlds = jax.tree_util.tree_map(prep, worlds)
    if not shared_params:
        params = jax.tree_util.tree_map(prep, params)
    # each device rolls out its share independently: no communication inside the episode
    spec = PartitionSpec("rollouts")
    in_specs = (PartitionSpec() if shared_params else spec, spec)
    out = jax.shard_map(fn, mesh=mesh, in_specs=in_specs, out_specs=spec, check_vma=False)(
        params, worlds
    )
    return jax.tree_util.tree_map(lambda x: x[:R], out)


#: env -> {settings: jitted `batched`}; the functions hold the env weakly, so an entry
#: goes with its env
_JITTED: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def jitted(
    env,
    n_steps: int,
    metrics=em.TRAINING,
    settle_steps: int = 0,
    shared_params: bool = False,
):
    """`batched` with these settings, jitted: one function per (env, settings), so
    callers with the same settings (the warm-up and a multi-process run's rollouts) trace
    and compile one program, not one each. (params, worlds) -> metrics."""
    fns = _JITTED.setdefault(env, {})
    key = (n_steps, tuple(metrics), settle_steps, shared_params)
    if key not in fns:
        ref = weakref.ref(env)

        def fn(params, worlds):
            return batched(ref(), params, worlds, n_steps, metrics, settle_steps, shared_params)

        fns[key] = jax.jit(fn)
    return fns[key]
