"""Augmented Random Search, V2-t (Mania et al. 2018), as one jitted iteration.

An iteration: N antithetic directions delta_k; 2N perturbed matrices M +- nu delta_k
(each pair shares its tracks and initial states: common random numbers), plus the
unperturbed M for monitoring; rollouts vmapped over policies x tracks and scanned over
the episode; the top b directions by max(r+, r-) give

    M <- M + lr / (b sigma_R) * sum_k (r+_k - r-_k) delta_k        (through optax)

with sigma_R the std of the 2b selected returns. Observation statistics (running mean
and std over every state visited) are updated after the step. Returns never contain
NaN: a diverged rollout counts as a fall and keeps only its finite rewards.

`ARSHyper` (lr, noise, top_frac) is pytree data, so `jax.vmap` over it trains several
configurations in one compiled call.
"""

from __future__ import annotations

import dataclasses
import math
import numbers

import jax
import jax.numpy as jnp
import optax
from flax import struct

from lmpc_jax import policy

#: optax optimizers an ARS run can use (`ARSConfig.optimizer`): the update direction
#: (the ARS estimate of the gradient of the return) is fed to them as a gradient
OPTIMIZERS = ("sgd", "momentum", "adam")
#: most antithetic directions of an iteration (`ARSConfig.n_directions`; the largest run of
#: docs/scaling.md uses 1024)
MAX_DIRECTIONS = 4096
#: most tracks a direction is rolled out on (`ARSConfig.tracks_per_direction`)
MAX_TRACKS_PER_DIRECTION = 256
#: most episodes of one iteration, (2 n_directions + 1) x tracks_per_direction (the batch
#: every iteration holds in memory at once)
MAX_EPISODES_PER_ITERATION = 100_000


@dataclasses.dataclass(frozen=True)
class ARSConfig:
    """Static ARS settings (shapes and lengths)."""

    n_directions: int = 16
    """N, antithetic perturbation directions per iteration (1..4096; with T, at most 100000
    episodes (2N + 1) x T per iteration)"""
    tracks_per_direction: int = 2
    """T, tracks (each with its own start) every direction is rolled out on (1..256)"""
    episode_seconds: float = 10.0
    """episode length (s, at most 600); 10 s = the paper's 10,000 steps of 1 ms"""
    normalize_observations: bool = True
    """running mean/std normalisation of observations (ARS V2)"""
    preserve_policy: bool = True
    """when the statistics change, re-express M and a0 so that the physical policy
    a = a0 + K (s - mu) is unchanged (the update still happens in whitened space);
    False is plain ARS V2, where a change of statistics changes the policy"""
    optimizer: str = "sgd"
    """optax optimizer of the update: sgd (the paper's ARS step), momentum (sgd, 0.9) or
    adam"""
    mirror_symmetric: bool = False
    """search only left-right mirror-symmetric policies (robots with a `mirror`): the
    perturbations, hence the updates, are projected onto K = P_a K P_s, so a symmetric
    seed stays symmetric and the gait cannot learn a turning bias"""

    def __post_init__(self):
        # the messages name the fields as `lmpc train` does (ars.n_directions: the flag
        # --ars.n-directions)
        for name, hi in (
            ("n_directions", MAX_DIRECTIONS),
            ("tracks_per_direction", MAX_TRACKS_PER_DIRECTION),
        ):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or not 1 <= v <= hi:
                raise ValueError(f"ars.{name}={v!r} is not allowed; use an integer in [1, {hi}]")
        episodes = (2 * self.n_directions + 1) * self.tracks_per_direction
        if episodes > MAX_EPISODES_PER_ITERATION:
            raise ValueError(
                f"ars.n_directions={self.n_directions} with ars.tracks_per_direction="
                f"{self.tracks_per_direction} is {episodes} episodes per iteration "
                f"((2 x n_directions + 1) x tracks_per_direction); at most "
                f"{MAX_EPISODES_PER_ITERATION} are allowed"
            )
        v = self.episode_seconds
        if isinstance(v, bool) or not isinstance(v, numbers.Real) or not 0 < v <= 600:
            raise ValueError(f"ars.episode_seconds={v!r} is not allowed; use (0, 600] s")
        if self.optimizer not in OPTIMIZERS:
            raise ValueError(
                f"optimizer={self.optimizer!r} is unknown; choose one of: {', '.join(OPTIMIZERS)}"
            )


@struct.dataclass
class ARSHyper:
    """Hyperparameters as data (vmappable): learning rate, exploration noise, top-b share,
    and the slope limit of a slope curriculum (rad: tracks whose steepest segment is
    steeper are not drawn; inf: every track of the pool, `lmpc_jax.curriculum`)."""

    lr: jax.Array
    noise: jax.Array
    top_frac: jax.Array
    slope_limit: jax.Array = math.inf

    @classmethod
    def create(cls, lr=0.03, noise=0.04, top_frac=0.5, slope_limit=math.inf):
        for name, v, lo, hi in (
            ("lr", lr, 0.0, 10.0),
            ("noise", noise, 0.0, 10.0),
            ("top_frac", top_frac, 0.0, 1.0),
        ):
            try:
                fv = float(v)
            except (TypeError, ValueError):
                fv = None
            if fv is not None and not (lo < fv <= hi):
                raise ValueError(
                    f"{name}={v!r} is out of range; allowed: {lo:g} < {name} <= {hi:g}"
                )
        return cls(
            jnp.asarray(lr, jnp.float32),
            jnp.asarray(noise, jnp.float32),
            jnp.asarray(top_frac, jnp.float32),
            jnp.asarray(slope_limit, jnp.float32),
        )


@struct.dataclass
class ObsStats:
    """Running observation statistics: count, mean (n,), sum of squared deviations (n,)."""

    count: jax.Array
    mean: jax.Array
    m2: jax.Array

    def std(self, floor):
        return jnp.maximum(jnp.sqrt(self.m2 / jnp.maximum(self.count, 1.0)), floor)


@struct.dataclass
class ARSState:
    params: dict
    obs_stats: ObsStats
    opt_state: optax.OptState
    key: jax.Array
    iteration: jax.Array


def make_optimizer(lr, name: str = "sgd"):
    """The optax transformation of `ARSConfig.optimizer` with an injectable learning rate
    (so `ARSHyper.lr` can be data, e.g. vmapped in a sweep)."""
    if name == "sgd":
        return optax.inject_hyperparams(optax.sgd)(learning_rate=lr)
    if name == "momentum":
        return optax.inject_hyperparams(optax.sgd)(learning_rate=lr, momentum=0.9)
    if name == "adam":
        return optax.inject_hyperparams(optax.adam)(learning_rate=lr)
    raise ValueError(f"optimizer {name!r} is unknown; choose one of: {', '.join(OPTIMIZERS)}")


def merge_stats(stats: ObsStats, n, s1, s2, center) -> ObsStats:
    """Chan's parallel update with a batch given as sums of (x - center) and squares."""
    n = n.astype(jnp.float32)
    safe_n = jnp.maximum(n, 1.0)
    batch_mean = center + s1 / safe_n
    batch_m2 = jnp.maximum(s2 - s1 * s1 / safe_n, 0.0)
    total = stats.count + n
    delta = batch_mean - stats.mean
    mean = stats.mean + delta * n / jnp.maximum(total, 1.0)
    m2 = stats.m2 + batch_m2 + delta * delta * stats.count * n / jnp.maximum(total, 1.0)
    keep = n > 0
    return ObsStats(
        count=jnp.where(keep, total, stats.count),
        mean=jnp.where(keep, mean, stats.mean),
        m2=jnp.where(keep, m2, stats.m2),
    )


def renormalise(params, mu, sigma, preserve: bool):
    """Set new normalisation statistics; with `preserve`, keep a(s) unchanged."""
    if not preserve:
        return {**params, "mu": mu, "sigma": sigma}
    K = policy.physical_gains(params)
    new = {**params, "a0": params["a0"] + K @ (mu - params["mu"]), "mu": mu, "sigma": sigma}
    return policy.with_gains(new, K)


def n_episode_steps(env, cfg: ARSConfig) -> int:
    return max(1, int(round(cfg.episode_seconds / env.dt)))


def init_state(params, key, lr, optimizer: str = "sgd") -> ARSState:
    """ARS state from (numpy or jax) policy params."""
    params = jax.tree_util.tree_map(lambda x: jnp.asarray(x, jnp.float32), params)
    n = params["mu"].shape[0]
    stats = ObsStats(count=jnp.zeros(()), mean=params["mu"], m2=jnp.zeros(n))
    opt_state = make_optimizer(lr, optimizer).init(params["M"])
    return ARSState(
        params=params,
        obs_stats=stats,
        opt_state=opt_state,
        key=key,
        iteration=jnp.zeros((), jnp.int32),
    )


def state_template(params, optimizer: str = "sgd"):
    """The abstract ARSState (shapes and dtypes, `jax.eval_shape`) of a run from `params`:
    the target structure for restoring its checkpoints."""
    return jax.eval_shape(
        lambda p: init_state(p, jax.random.PRNGKey(0), 0.03, optimizer),
        jax.tree_util.tree_map(lambda x: jax.ShapeDtypeStruct(jnp.shape(x), jnp.float32), params),
    )


def mirror_project(M, mirror):
    """(M + P_a M P_s) / 2 for M (..., m, n): the mirror-symmetric part (the whitening
    and action scales are the same for mirrored entries, so it holds for M as for K)."""
    obs_signs, perm, act_signs = (jnp.asarray(x) for x in mirror)
    mirrored = act_signs[:, None] * M[..., perm, :] * obs_signs[None, :]
    return 0.5 * (M + mirrored)


def ask(cfg: ARSConfig, state: ARSState, hyper: ARSHyper, mirror=None):
    """The iteration's directions and the flat batch of perturbed policies.

    Returns (asked, params (R, ...), world_keys): `asked` = (key, deltas (N, m, n)) for
    `tell`; R = (2N+1) T rollouts in the order +delta_0..N-1 (T episodes each),
    -delta_0..N-1, then the unperturbed M; `world_keys` = (k_tracks, k_starts), from which
    the world sampler (`lmpc_jax.world.sample`) draws the (N+1, T) episode worlds that a
    direction's +/- rollouts share (`rollout_worlds` puts them in rollout order).
    """
    N, T = cfg.n_directions, cfg.tracks_per_direction
    params = state.params
    M = params["M"]
    key, k_dir, k_trk, k_rst = jax.random.split(state.key, 4)
    deltas = jax.random.normal(k_dir, (N,) + M.shape)
    if cfg.mirror_symmetric:
        if mirror is None:
            raise ValueError("mirror_symmetric needs a robot with a `mirror` description")
        deltas = mirror_project(deltas, mirror)
    Ms = jnp.concatenate([M + hyper.noise * deltas, M - hyper.noise * deltas, M[None]], 0)
    R = (2 * N + 1) * T
    pb = {k: jnp.broadcast_to(v, (R,) + v.shape) for k, v in params.items() if k != "M"}
    pb["M"] = jnp.repeat(Ms, T, axis=0)
    return (key, deltas), pb, (k_trk, k_rst)


def rollout_worlds(cfg: ARSConfig, worlds):
    """Worlds (N+1, T, ...) -> the flat rollout order of `ask` (R, ...): a direction's +
    and - rollouts get the same worlds, the unperturbed policy the last row."""
    N, T = cfg.n_directions, cfg.tracks_per_direction
    which = jnp.concatenate([jnp.arange(N), jnp.arange(N), jnp.array([N])])  # (2N+1,)
    rows = jnp.repeat(which, T)
    cols = jnp.tile(jnp.arange(T), 2 * N + 1)
    return jax.tree_util.tree_map(lambda a: a[rows, cols], worlds)


def tell(cfg: ARSConfig, std_floor, state: ARSState, hyper: ARSHyper, asked, out):
    """The ARS update from the rollouts' sums `out` (each (R, ...): ret, steps, s1, s2,
    fell, distance), then the statistics. Returns (new_state, metrics dict of scalars).
    """
    key, deltas = asked
    N, T = cfg.n_directions, cfg.tracks_per_direction
    params = state.params
    M = params["M"]
    ret = out["ret"].reshape(2 * N + 1, T).mean(axis=1)
    r_plus, r_minus, r_mean = ret[:N], ret[N : 2 * N], ret[2 * N]
    b = jnp.clip(jnp.round(hyper.top_frac * N), 1, N)
    score = jnp.maximum(r_plus, r_minus)
    rank = jnp.argsort(jnp.argsort(-score))
    sel = (rank < b).astype(jnp.float32)
    sel_r = jnp.concatenate([r_plus * sel, r_minus * sel])
    mean_sel = jnp.sum(sel_r) / (2 * b)
    var_sel = jnp.sum(jnp.concatenate([sel, sel]) * (sel_r - mean_sel) ** 2) / (2 * b)
    sigma_r = jnp.maximum(jnp.sqrt(var_sel), 1e-6)
    step = jnp.tensordot(sel * (r_plus - r_minus), deltas, axes=1) / (b * sigma_r)
    ok = jnp.all(jnp.isfinite(step))
    step = jnp.where(ok, step, 0.0)
    opt = make_optimizer(hyper.lr, cfg.optimizer)
    opt_state = state.opt_state
    opt_state = opt_state._replace(hyperparams={**opt_state.hyperparams, "learning_rate": hyper.lr})
    updates, new_opt_state = opt.update(-step, opt_state, M)
    new_M = optax.apply_updates(M, updates)
    new_M = jnp.where(jnp.all(jnp.isfinite(new_M)), new_M, M)

    stats = state.obs_stats
    if cfg.normalize_observations:
        n_vis = jnp.sum(out["steps"])
        stats = merge_stats(
            stats, n_vis, jnp.sum(out["s1"], 0), jnp.sum(out["s2"], 0), params["mu"]
        )
        new_mu, new_sigma = stats.mean, stats.std(std_floor)
    else:
        new_mu, new_sigma = params["mu"], params["sigma"]
    new_params = renormalise({**params, "M": new_M}, new_mu, new_sigma, cfg.preserve_policy)
    new_state = ARSState(
        params=new_params,
        obs_stats=stats,
        opt_state=new_opt_state,
        key=key,
        iteration=state.iteration + 1,
    )
    fell = out["fell"].reshape(2 * N + 1, T)
    dist = out["distance"].reshape(2 * N + 1, T)
    metrics = {
        "reward_mean": jnp.mean(ret[: 2 * N]),
        "reward_max": jnp.max(ret[: 2 * N]),
        "reward_policy": r_mean,
        "distance_policy": jnp.mean(dist[2 * N]),
        "distance_mean": jnp.mean(dist[: 2 * N]),
        "falls_policy": jnp.mean(fell[2 * N].astype(jnp.float32)),
        "falls_perturbed": jnp.mean(fell[: 2 * N].astype(jnp.float32)),
        "sigma_r": sigma_r,
        "update_norm": jnp.linalg.norm(updates),
        "env_steps": jnp.sum(out["steps"]),
    }
    return new_state, metrics


def iteration(env, cfg: ARSConfig, sample_worlds, std_floor, state: ARSState, hyper: ARSHyper):
    """One ARS iteration on MJX (jit it whole): ask, the worlds, the episodes (vmapped and
    scanned, `lmpc_jax.episode.mjx`), tell. sample_worlds(world_keys, shape, slope_limit)
    -> worlds.

    Returns (new_state, metrics dict of scalars).
    """
    from lmpc_jax.episode import mjx as episode

    mirror = getattr(getattr(env, "robot", None), "mirror", None)
    asked, pb, world_keys = ask(cfg, state, hyper, mirror)
    shape = (cfg.n_directions + 1, cfg.tracks_per_direction)
    worlds = rollout_worlds(cfg, sample_worlds(world_keys, shape, hyper.slope_limit))
    out = episode.batched(env, pb, worlds, n_episode_steps(env, cfg))
    return tell(cfg, std_floor, state, hyper, asked, out)


def stats_of(out, center) -> ObsStats:
    """Observation statistics of a batch of rollouts' sums (taken about `center`)."""
    n = center.shape[0]
    stats = ObsStats(count=jnp.zeros(()), mean=center, m2=jnp.zeros(n))
    return merge_stats(
        stats, jnp.sum(out["steps"]), jnp.sum(out["s1"], 0), jnp.sum(out["s2"], 0), center
    )
