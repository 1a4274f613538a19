"""Scenarios (a track, pushes, a length of time) -> metrics, in either backend.

`mujoco`: the CPU runtime (`lmpc_jax.deploy`, C physics, numpy controller).
`mjx`: the training environment (`lmpc_jax.env`, MJX physics, jitted controller).
Both start from the same standing pose (plus the same joint offsets when a seed is given)
and stop at the first fall, so their figures compare directly.
"""

from __future__ import annotations

import math

import numpy as np

from lmpc_jax import terrain
from lmpc_jax.scenario import Push

BACKENDS = ("mujoco", "mjx")
MAX_SECONDS = 3600.0


def joint_noise(seed, nu: int):
    """Initial joint offsets (rad) for a seeded evaluation; None without a seed."""
    if seed is None:
        return None
    return np.random.default_rng(seed).uniform(-0.01, 0.01, size=nu)


def check_seconds(seconds) -> float:
    try:
        s = float(seconds)
    except (TypeError, ValueError):
        raise ValueError(f"--seconds {seconds!r} is not a number") from None
    if not math.isfinite(s) or s <= 0 or s > MAX_SECONDS:
        raise ValueError(f"--seconds {seconds!r} must be a finite number in (0, {MAX_SECONDS:g}]")
    return s


def evaluate(
    robot,
    params,
    track,
    seconds: float,
    backend: str = "mujoco",
    pushes: tuple[Push, ...] = (),
    seed: int | None = None,
) -> dict:
    """Metrics of one episode: robot, backend, fell, time_s, distance_m, mean_speed_mps,
    max_abs_pitch_deg, max_abs_roll_deg."""
    if backend not in BACKENDS:
        raise ValueError(f"backend {backend!r} is unknown; choose one of: {', '.join(BACKENDS)}")
    if isinstance(track, str):
        track = terrain.parse_track(track)
    seconds = check_seconds(seconds)
    if backend == "mujoco":
        from lmpc_jax.deploy import Runner

        runner = Runner(robot, params)
        noise = joint_noise(seed, runner.model.nu)
        return runner.run(track, seconds, pushes=tuple(pushes), joint_noise=noise).summary()
    return evaluate_mjx(robot, params, track, seconds, pushes, seed)


def evaluate_mjx(robot, params, track, seconds, pushes=(), seed=None) -> dict:
    """One episode in MJX (see `evaluate_mjx_batch`)."""
    return evaluate_mjx_batch(robot, params, [track], seconds, [tuple(pushes)], [seed])[0]


def evaluate_mjx_batch(robot, params, tracks, seconds, pushes=None, seeds=None) -> list[dict]:
    """Episodes of one policy on several scenarios in one compiled, vmapped MJX call.

    tracks: list of Track; pushes: list (per track) of tuples of Push; seeds: list of int
    or None. Returns one metrics dict per track, as `evaluate`.
    """
    import jax
    import jax.numpy as jnp

    from lmpc_jax.env import MAX_PUSHES, LmpcEnv

    n = len(tracks)
    pushes = [()] * n if pushes is None else [tuple(p) for p in pushes]
    seeds = [None] * n if seeds is None else list(seeds)
    env = LmpcEnv.create(robot)
    k = max(len(t.segments) for t in tracks)
    bp = jax.tree_util.tree_map(jnp.asarray, terrain.stack_tracks(tracks, k))
    push_arr = np.zeros((n, MAX_PUSHES, 4))
    push_arr[:, :, 0] = np.inf
    for j, ps in enumerate(pushes):
        if len(ps) > MAX_PUSHES:
            raise ValueError(f"the mjx backend takes at most {MAX_PUSHES} pushes, got {len(ps)}")
        for i, p in enumerate(ps):
            push_arr[j, i] = (p.t, p.fx, p.fy, p.dur)
    noise = np.stack([np.zeros(env.nu) if s is None else joint_noise(s, env.nu) for s in seeds])
    n_steps = int(round(seconds / env.dt))
    p = jax.tree_util.tree_map(lambda x: jnp.asarray(x, jnp.float32), params)

    def episode(bp, push_arr, noise):
        st = env.reset(jax.random.PRNGKey(0), bp, push_arr, joint_noise=noise)

        def body(carry, _):
            st, alive, steps, mp, mr, x = carry
            new = env.policy_step(st, p)
            pose = robot.torso_pose(new.pipeline_state.qpos, new.pipeline_state.qvel)
            fin = jnp.isfinite(pose["pitch"]) & jnp.isfinite(pose["x"])
            mp = jnp.where(alive & fin, jnp.maximum(mp, jnp.abs(pose["pitch"])), mp)
            mr = jnp.where(alive & fin, jnp.maximum(mr, jnp.abs(pose["roll"])), mr)
            x = jnp.where(alive & fin, pose["x"], x)
            steps = steps + alive.astype(jnp.int32)
            new_alive = alive & (new.done == 0)
            st = jax.tree_util.tree_map(lambda a, b: jnp.where(alive, b, a), st, new)
            return (st, new_alive, steps, mp, mr, x), None

        x0 = robot.torso_pose(st.pipeline_state.qpos, st.pipeline_state.qvel)["x"]
        init = (st, jnp.ones((), bool), jnp.zeros((), jnp.int32), jnp.zeros(()), jnp.zeros(()), x0)
        (st, alive, steps, mp, mr, x), _ = jax.lax.scan(body, init, None, length=n_steps)
        return alive, steps, mp, mr, x - x0

    out = jax.device_get(jax.jit(jax.vmap(episode))(bp, jnp.asarray(push_arr), jnp.asarray(noise)))
    results = []
    for alive, steps, mp, mr, dist in zip(*out, strict=True):
        t = float(steps) * env.dt
        dist = float(dist)
        results.append(
            {
                "robot": robot.name,
                "backend": "mjx",
                "fell": bool(not alive),
                "time_s": round(t, 4),
                "distance_m": round(dist, 4),
                "mean_speed_mps": round(dist / t, 4) if t > 0 else 0.0,
                "max_abs_pitch_deg": round(math.degrees(float(mp)), 3),
                "max_abs_roll_deg": round(math.degrees(float(mr)), 3),
            }
        )
    return results
