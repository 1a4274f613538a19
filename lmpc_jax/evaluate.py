"""Scenarios (a track, pushes, a length of time) -> metrics, in either backend.

`mujoco`: the CPU runtime (`lmpc_jax.deploy`: the MuJoCo C episode, numpy controller).
`mjx`: the MJX episode (`lmpc_jax.episode.mjx`, jitted controller), a batch of scenarios
in one compiled call. Both start from the same standing pose (plus the same joint offsets
when a seed is given) and stop at the first fall, so their figures compare directly.
"""

from __future__ import annotations

import math

import numpy as np

from lmpc_jax import terrain
from lmpc_jax.world.pushes import MAX_PUSHES, Push, push_rows
from lmpc_jax.world.start import seeded_joint_noise

BACKENDS = ("mujoco", "mjx")
CONTROLLERS = ("numpy", "c")
MAX_SECONDS = 3600.0
#: what an evaluation reports (max_abs_pitch / roll over the whole walk)
EVAL_METRICS = ("steps", "distance", "max_abs_pitch", "max_abs_roll", "max_abs_y")


def joint_noise(seed, nu: int):
    """Initial joint offsets (rad) for a seeded evaluation; None without a seed."""
    return None if seed is None else seeded_joint_noise(seed, nu)


def check_seconds(seconds, option: str = "--seconds") -> float:
    """seconds as a float in (0, MAX_SECONDS], or ValueError (one line naming `option`)."""
    try:
        s = float(seconds)
    except (TypeError, ValueError):
        raise ValueError(f"{option} {seconds!r} is not a number") from None
    if not math.isfinite(s) or s <= 0 or s > MAX_SECONDS:
        raise ValueError(f"{option} {seconds!r} must be a finite number in (0, {MAX_SECONDS:g}]")
    return s


def summary(robot, backend: str, fell, steps, dt, distance, max_pitch, max_roll) -> dict:
    """The metrics dict of one episode (angles in rad in, deg out)."""
    t = float(steps) * dt
    dist = float(distance)
    return {
        "robot": robot.name,
        "backend": backend,
        "fell": bool(fell),
        "time_s": round(t, 4),
        "distance_m": round(dist, 4),
        "mean_speed_mps": round(dist / t, 4) if t > 0 else 0.0,
        "max_abs_pitch_deg": round(math.degrees(float(max_pitch)), 3),
        "max_abs_roll_deg": round(math.degrees(float(max_roll)), 3),
    }


def evaluate(
    robot,
    params,
    track,
    seconds: float,
    backend: str = "mujoco",
    pushes: tuple[Push, ...] = (),
    seed: int | None = None,
    controller: str = "numpy",
) -> dict:
    """Metrics of one episode: robot, backend, fell, time_s, distance_m, mean_speed_mps,
    max_abs_pitch_deg, max_abs_roll_deg.

    controller (backend mujoco): "numpy" or "c", the generated C controller compiled with
    the system compiler and stepped in the loop (`lmpc_jax.codegen`; NoCompilerError
    without one)."""
    if backend not in BACKENDS:
        raise ValueError(f"backend {backend!r} is unknown; choose one of: {', '.join(BACKENDS)}")
    if controller not in CONTROLLERS:
        raise ValueError(f"controller {controller!r} is unknown; choose one of: numpy, c")
    if controller == "c" and backend != "mujoco":
        raise ValueError(f"the C controller runs in the mujoco backend, not {backend!r}")
    if isinstance(track, str):
        track = terrain.parse_track(track)
    seconds = check_seconds(seconds)
    if backend == "mujoco":
        from lmpc_jax.deploy import Runner

        runner = Runner(robot, params)
        noise = joint_noise(seed, runner.model.nu)
        ctrl = None
        if controller == "c":
            from lmpc_jax.codegen.runtime import build_for_robot

            ctrl = build_for_robot(robot, runner.model)
        out = runner.run(track, seconds, pushes=tuple(pushes), joint_noise=noise, controller=ctrl)
        return out.summary()
    return evaluate_mjx(robot, params, track, seconds, pushes, seed)


def evaluate_mjx(robot, params, track, seconds, pushes=(), seed=None) -> dict:
    """One episode in MJX (see `evaluate_mjx_batch`)."""
    return evaluate_mjx_batch(robot, params, [track], seconds, [tuple(pushes)], [seed])[0]


def mjx_worlds(tracks, pushes, seeds, nu: int) -> dict:
    """Stacked worlds of scenarios: tracks padded to the longest, pushes padded to
    MAX_PUSHES rows, joint offsets from the seeds (zeros for None)."""
    k = max(len(t.segments) for t in tracks)
    for ps in pushes:
        if len(ps) > MAX_PUSHES:
            raise ValueError(f"the mjx backend takes at most {MAX_PUSHES} pushes, got {len(ps)}")
    return {
        "track": terrain.stack_tracks(tracks, k),
        "pushes": np.stack([push_rows(ps, MAX_PUSHES) for ps in pushes]),
        "joint_noise": np.stack([seeded_joint_noise(s, nu) for s in seeds]),
    }


def evaluate_mjx_batch(robot, params, tracks, seconds, pushes=None, seeds=None) -> list[dict]:
    """Episodes of one policy on several scenarios in one compiled, vmapped MJX call.

    tracks: list of Track; pushes: list (per track) of tuples of Push; seeds: list of int
    or None. Returns one metrics dict per track, as `evaluate`.
    """
    import jax
    import jax.numpy as jnp

    from lmpc_jax.env import LmpcEnv
    from lmpc_jax.episode import mjx as episode

    n = len(tracks)
    pushes = [()] * n if pushes is None else [tuple(p) for p in pushes]
    seeds = [None] * n if seeds is None else list(seeds)
    env = LmpcEnv.create(robot)
    worlds = jax.tree_util.tree_map(jnp.asarray, mjx_worlds(tracks, pushes, seeds, env.nu))
    n_steps = int(round(seconds / env.dt))
    p = jax.tree_util.tree_map(lambda x: jnp.asarray(x, jnp.float32), params)
    # the policy is a constant of the compiled episode (as it has always been here)
    run = jax.jit(lambda w: episode.batched(env, p, w, n_steps, EVAL_METRICS, shared_params=True))
    from lmpc_jax.progress import progress

    progress(f"compiling and running the MJX episode of {robot.name} ({n} scenario(s))...")
    out = jax.device_get(run(worlds))
    return [
        summary(
            robot,
            "mjx",
            out["fell"][j],
            out["steps"][j],
            env.dt,
            out["distance"][j],
            out["max_abs_pitch"][j],
            out["max_abs_roll"][j],
        )
        for j in range(n)
    ]
