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

import jax
import jax.numpy as jnp
import optax
from flax import struct

from lmpc_jax import policy
from lmpc_jax.tracks import sample_tracks


def _check_range(name, rng, lo, hi, unit):
    a, b = rng
    if not (all(isinstance(v, (int, float)) for v in rng) and lo <= a <= b <= hi):
        raise ValueError(
            f"{name}={tuple(rng)!r} must be low <= high within [{lo:g}, {hi:g}] {unit}"
        )


@dataclasses.dataclass(frozen=True)
class PushConfig:
    """Random pushes in training episodes (domain randomisation against disturbances).

    A pushed episode gets one world-frame force on the torso, (fx, fy) uniform in the
    ranges, lasting `duration_s`, starting at `start_s` (uniform). The +/- rollouts of a
    direction share their pushes, as they share tracks and initial states."""

    probability: float = 0.0
    """share of training episodes that get a push (0: none, the paper's training)"""
    fx_n: tuple[float, float] = (-150.0, 130.0)
    """range of the longitudinal force (N)"""
    fy_n: tuple[float, float] = (-50.0, 50.0)
    """range of the lateral force (N)"""
    duration_s: tuple[float, float] = (0.1, 0.3)
    """range of the push duration (s)"""
    start_s: tuple[float, float] = (1.0, 5.0)
    """range of the push start time (s)"""

    def __post_init__(self):
        if not (isinstance(self.probability, (int, float)) and 0.0 <= self.probability <= 1.0):
            raise ValueError(f"pushes.probability={self.probability!r} must be in [0, 1]")
        _check_range("pushes.fx_n", self.fx_n, -1000.0, 1000.0, "N")
        _check_range("pushes.fy_n", self.fy_n, -1000.0, 1000.0, "N")
        _check_range("pushes.duration_s", self.duration_s, 1e-3, 60.0, "s")
        _check_range("pushes.start_s", self.start_s, 0.0, 600.0, "s")


def sample_pushes(cfg: PushConfig, key, shape):
    """Pushes (*shape, 1, 4) rows (t0 s, fx N, fy N, dur s); t0 = inf where none."""
    k_on, k_t, k_f, k_d = jax.random.split(key, 4)
    on = jax.random.uniform(k_on, shape) < cfg.probability
    t0 = jax.random.uniform(k_t, shape, minval=cfg.start_s[0], maxval=cfg.start_s[1])
    u = jax.random.uniform(k_f, shape + (2,))
    lo = jnp.asarray([cfg.fx_n[0], cfg.fy_n[0]])
    hi = jnp.asarray([cfg.fx_n[1], cfg.fy_n[1]])
    f = lo + u * (hi - lo)
    dur = jax.random.uniform(k_d, shape, minval=cfg.duration_s[0], maxval=cfg.duration_s[1])
    row = jnp.concatenate([jnp.where(on, t0, jnp.inf)[..., None], f, dur[..., None]], -1)
    return row[..., None, :]


@dataclasses.dataclass(frozen=True)
class ARSConfig:
    """Static ARS settings (shapes and lengths)."""

    n_directions: int = 16
    """N, antithetic perturbation directions per iteration"""
    tracks_per_direction: int = 2
    """tracks (each with its own start) every direction is rolled out on"""
    episode_seconds: float = 10.0
    """episode length (s); 10 s = the paper's 10,000 steps of 1 ms"""
    normalize_observations: bool = True
    """running mean/std normalisation of observations (ARS V2)"""
    preserve_policy: bool = True
    """when the statistics change, re-express M and a0 so that the physical policy
    a = a0 + K (s - mu) is unchanged (the update still happens in whitened space);
    False is plain ARS V2, where a change of statistics changes the policy"""
    pushes: PushConfig = PushConfig()
    """random pushes in the training episodes (off by default)"""
    mirror_symmetric: bool = False
    """search only left-right mirror-symmetric policies (robots with a `mirror`): the
    perturbations, hence the updates, are projected onto K = P_a K P_s, so a symmetric
    seed stays symmetric and the gait cannot learn a turning bias"""

    def __post_init__(self):
        if not isinstance(self.n_directions, int) or self.n_directions < 1:
            raise ValueError(f"n_directions={self.n_directions!r} must be an integer >= 1")
        if not isinstance(self.tracks_per_direction, int) or self.tracks_per_direction < 1:
            raise ValueError(
                f"tracks_per_direction={self.tracks_per_direction!r} must be an integer >= 1"
            )
        if not (self.episode_seconds > 0 and self.episode_seconds <= 600):
            raise ValueError(f"episode_seconds={self.episode_seconds!r} must be in (0, 600] s")


@struct.dataclass
class ARSHyper:
    """Hyperparameters as data (vmappable): learning rate, exploration noise, top-b share."""

    lr: jax.Array
    noise: jax.Array
    top_frac: jax.Array

    @classmethod
    def create(cls, lr=0.03, noise=0.04, top_frac=0.5):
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


def make_optimizer(lr):
    return optax.inject_hyperparams(optax.sgd)(learning_rate=lr)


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


def rollout(env, params, track, joint_noise, n_steps: int):
    """One episode of the linear policy: per-rollout sums only (memory is O(1) in length).

    joint_noise (nu,): initial joint offsets (rad); `track` may carry the episode's
    "pushes" (P, 4) (see `sample_pushes`). Returns dict: ret, fell (bool), distance (m),
    alive steps, obs sums s1, s2 about params['mu'].
    """
    pushes = track.get("pushes")
    track = {k: v for k, v in track.items() if k != "pushes"}
    kw = {} if pushes is None else {"pushes": pushes}  # envs without pushes keep working
    state = env.reset(jax.random.PRNGKey(0), track, joint_noise=joint_noise, **kw)
    n_obs = state.obs.shape[-1]

    def body(carry, _):
        st, acc = carry
        alive = acc["alive"]
        obs = st.obs
        new = env.policy_step(st, params)
        fell_now = new.done > 0
        r = jnp.where(alive, new.reward, 0.0)
        dev = jnp.where(alive, obs - params["mu"], 0.0)
        acc = {
            "ret": acc["ret"] + r,
            "alive": alive & ~fell_now,
            "steps": acc["steps"] + alive.astype(jnp.int32),
            "s1": acc["s1"] + dev,
            "s2": acc["s2"] + dev * dev,
            "distance": jnp.where(alive, new.metrics["distance"], acc["distance"]),
        }
        # a fallen robot is frozen: its (possibly non-finite) state is never used again
        st = jax.tree_util.tree_map(lambda a, b: jnp.where(alive, b, a), st, new)
        return (st, acc), None

    acc0 = {
        "ret": jnp.zeros(()),
        "alive": jnp.ones((), bool),
        "steps": jnp.zeros((), jnp.int32),
        "s1": jnp.zeros(n_obs),
        "s2": jnp.zeros(n_obs),
        "distance": jnp.zeros(()),
    }
    (_, acc), _ = jax.lax.scan(body, (state, acc0), None, length=n_steps)
    finite = jnp.isfinite(acc["ret"])
    return {
        "ret": jnp.where(finite, acc["ret"], 0.0),
        "fell": ~acc["alive"],
        "distance": jnp.where(jnp.isfinite(acc["distance"]), acc["distance"], 0.0),
        "steps": acc["steps"],
        "s1": jnp.where(jnp.isfinite(acc["s1"]), acc["s1"], 0.0),
        "s2": jnp.where(jnp.isfinite(acc["s2"]), acc["s2"], 0.0),
    }


def batched_rollouts(env, params_batch, tracks, joint_noise, n_steps):
    """vmap of `rollout` over a flat batch: params (R, ...), tracks (R, ...), noise (R, nu).

    With several devices the batch is sharded over them (padded to a multiple of their
    count); results are identical to one device's.
    """
    n_dev = jax.device_count()
    R = joint_noise.shape[0]
    fn = jax.vmap(lambda p, t, z: rollout(env, p, t, z, n_steps))
    if n_dev == 1:
        return fn(params_batch, tracks, joint_noise)
    from jax.sharding import PartitionSpec

    pad = (-R) % n_dev
    mesh = jax.make_mesh((n_dev,), ("rollouts",), axis_types=(jax.sharding.AxisType.Auto,))

    def prep(x):
        return jnp.concatenate([x, jnp.repeat(x[-1:], pad, axis=0)], axis=0) if pad else x

    args = jax.tree_util.tree_map(prep, (params_batch, tracks, joint_noise))
    # each device rolls out its share independently: no communication inside the episode
    spec = PartitionSpec("rollouts")
    out = jax.shard_map(fn, mesh=mesh, in_specs=spec, out_specs=spec, check_vma=False)(*args)
    return jax.tree_util.tree_map(lambda x: x[:R], out)


def n_episode_steps(env, cfg: ARSConfig) -> int:
    return max(1, int(round(cfg.episode_seconds / env.dt)))


def init_state(params, key, lr) -> ARSState:
    """ARS state from (numpy or jax) policy params."""
    params = jax.tree_util.tree_map(lambda x: jnp.asarray(x, jnp.float32), params)
    n = params["mu"].shape[0]
    stats = ObsStats(count=jnp.zeros(()), mean=params["mu"], m2=jnp.zeros(n))
    opt_state = make_optimizer(lr).init(params["M"])
    return ARSState(
        params=params,
        obs_stats=stats,
        opt_state=opt_state,
        key=key,
        iteration=jnp.zeros((), jnp.int32),
    )


#: initial joint offsets of training episodes: uniform in +-JOINT_NOISE rad
JOINT_NOISE = 0.01


def mirror_project(M, mirror):
    """(M + P_a M P_s) / 2 for M (..., m, n): the mirror-symmetric part (the whitening
    and action scales are the same for mirrored entries, so it holds for M as for K)."""
    obs_signs, perm, act_signs = (jnp.asarray(x) for x in mirror)
    mirrored = act_signs[:, None] * M[..., perm, :] * obs_signs[None, :]
    return 0.5 * (M + mirrored)


def ask(cfg: ARSConfig, pool, start_range, nu: int, state: ARSState, hyper: ARSHyper, mirror=None):
    """Sample an iteration's directions, tracks and initial states.

    Returns (key, deltas (N, m, n), flat batch of R = (2N+1) T rollouts: params, tracks
    (with their "pushes" when cfg.pushes is on), joint noise (R, nu)). Rollout order:
    +delta_0..N-1 (T tracks each), -delta_0..N-1, then the unperturbed M; a direction's
    +/- share tracks, pushes and initial states.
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
    tracks = sample_tracks(k_trk, pool, (N + 1, T), start_range)
    noise = jax.random.uniform(k_rst, (N + 1, T, nu), minval=-JOINT_NOISE, maxval=JOINT_NOISE)
    Ms = jnp.concatenate([M + hyper.noise * deltas, M - hyper.noise * deltas, M[None]], 0)
    which = jnp.concatenate([jnp.arange(N), jnp.arange(N), jnp.array([N])])  # (2N+1,)
    R = (2 * N + 1) * T
    rows = jnp.repeat(which, T)
    cols = jnp.tile(jnp.arange(T), 2 * N + 1)
    if cfg.pushes.probability > 0:  # its own key: the other samples are those without pushes
        k_push = jax.random.fold_in(k_rst, 1)
        tracks = {**tracks, "pushes": sample_pushes(cfg.pushes, k_push, (N + 1, T))}
    trk_flat = jax.tree_util.tree_map(lambda a: a[rows, cols], tracks)
    pb = {k: jnp.broadcast_to(v, (R,) + v.shape) for k, v in params.items() if k != "M"}
    pb["M"] = jnp.repeat(Ms, T, axis=0)
    return key, deltas, pb, trk_flat, noise[rows, cols]


def tell(cfg: ARSConfig, std_floor, state: ARSState, hyper: ARSHyper, key, deltas, out):
    """The ARS update from the rollouts' sums `out` (each (R, ...)), then the statistics.

    Returns (new_state, metrics dict of scalars).
    """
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
    opt = make_optimizer(hyper.lr)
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


def iteration(env, cfg: ARSConfig, pool, start_range, std_floor, state: ARSState, hyper: ARSHyper):
    """One ARS iteration (jit it whole): ask, rollouts vmapped and scanned in MJX, tell.

    Returns (new_state, metrics dict of scalars).
    """
    mirror = getattr(getattr(env, "robot", None), "mirror", None)
    key, deltas, pb, trk, noise = ask(cfg, pool, start_range, env.nu, state, hyper, mirror)
    out = batched_rollouts(env, pb, trk, noise, n_episode_steps(env, cfg))
    return tell(cfg, std_floor, state, hyper, key, deltas, out)


def warmup_batch(params, key, pool, start_range, n_rollouts: int, nu: int):
    """A batch of episodes of one policy (to warm-start the observation statistics).

    Returns (params (R, ...), tracks (R, ...), joint noise (R, nu)).
    """
    k1, k2 = jax.random.split(key)
    tracks = sample_tracks(k1, pool, (n_rollouts,), start_range)
    noise = jax.random.uniform(k2, (n_rollouts, nu), minval=-JOINT_NOISE, maxval=JOINT_NOISE)
    pb = {k: jnp.broadcast_to(v, (n_rollouts,) + v.shape) for k, v in params.items()}
    return pb, tracks, noise


def stats_of(out, center) -> ObsStats:
    """Observation statistics of a batch of rollouts' sums (taken about `center`)."""
    n = center.shape[0]
    stats = ObsStats(count=jnp.zeros(()), mean=center, m2=jnp.zeros(n))
    return merge_stats(
        stats, jnp.sum(out["steps"]), jnp.sum(out["s1"], 0), jnp.sum(out["s2"], 0), center
    )
