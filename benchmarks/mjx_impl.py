"""The two MJX implementations side by side: physics steps/s and one ARS iteration.

    python benchmarks/mjx_impl.py --robot rabbit --json [--impls jax warp]
        [--batch 4096 8192 16384 32768] [--seconds 2] [--directions 64 --tracks 8
        --episode-seconds 10]

For each implementation (`mjx.put_model(..., impl=...)`: jax, warp = MuJoCo Warp, NVIDIA
GPUs only, the `gpu` extra): the training episode (`lmpc_jax.episode.mjx.batched`, the
seed policy on training tracks) at each batch size, timed after compilation, as physics
steps/s; then one ARS iteration (`lmpc_jax.train.make_iteration`, MJX) of 2N x T episodes
of `--episode-seconds`. An implementation that cannot run here is a row with its error
(e.g. warp without a GPU), not a failure. `faster` names the one with the higher
throughput at the largest batch both ran: what `--mjx-impl auto` should pick.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

sys.path.insert(0, __file__.rsplit("/", 1)[0])
from _common import device_name  # noqa: E402


def throughput(robot_name, impl, batch, seconds):
    import functools

    import jax
    import jax.numpy as jnp

    from lmpc_jax import policy, tracks
    from lmpc_jax.env import LmpcEnv
    from lmpc_jax.episode import mjx as episode
    from lmpc_jax.robots import get_robot
    from lmpc_jax.world import sample

    robot = get_robot(robot_name)
    env = LmpcEnv.create(robot, impl=impl)
    pool = tracks.track_pool(tracks.TrackConfig())
    n_steps = episode.n_steps_of(env, seconds)
    worlds_of = sample.sampler(pool, (-1.0, 1.2), None, env.nu)
    worlds = jax.jit(lambda k: worlds_of(tuple(jax.random.split(k)), (batch,)))(
        jax.random.PRNGKey(0)
    )
    seed = {k: jnp.asarray(v, jnp.float32) for k, v in policy.seed_params(robot).items()}
    run = jax.jit(functools.partial(episode.batched, env, n_steps=n_steps, shared_params=True))
    t = time.perf_counter()
    jax.block_until_ready(run(seed, worlds))
    compile_s = time.perf_counter() - t
    t = time.perf_counter()
    out = jax.block_until_ready(run(seed, worlds))
    dt = time.perf_counter() - t
    steps = batch * n_steps * robot.n_substeps
    return {
        "batch": batch,
        "physics_steps_per_s": round(steps / dt, 1),
        "episode_s": round(dt, 4),
        "first_call_s": round(compile_s, 2),
        "falls": int(jnp.sum(out["fell"])),
    }


def iteration(robot_name, impl, n_dir, n_tracks, seconds):
    import jax
    import jax.numpy as jnp

    from lmpc_jax import ars, tracks
    from lmpc_jax.env import LmpcEnv
    from lmpc_jax.robots import get_robot
    from lmpc_jax.train import TrainConfig, make_iteration, seed_state
    from lmpc_jax.world import sample

    robot = get_robot(robot_name)
    env = LmpcEnv.create(robot, impl=impl)
    cfg = TrainConfig(
        robot=robot_name,
        warmup_rollouts=2,
        ars=ars.ARSConfig(
            n_directions=n_dir, tracks_per_direction=n_tracks, episode_seconds=seconds
        ),
    )
    pool = tracks.track_pool(cfg.tracks)
    floor = jnp.asarray(robot.obs_std_floor, jnp.float32)
    state = seed_state(env, robot, cfg, pool, jax.random.PRNGKey(0), "mjx")
    worlds = sample.sampler(pool, cfg.tracks.start_range_m, None, env.nu)
    step = make_iteration(env, cfg, worlds, floor, "mjx")
    hyper = ars.ARSHyper.create()
    t = time.perf_counter()
    state, _ = step(state, hyper)
    jax.block_until_ready(state)
    first = time.perf_counter() - t
    t = time.perf_counter()
    state, m = step(state, hyper)
    jax.block_until_ready(state)
    dt = time.perf_counter() - t
    return {
        "directions": n_dir,
        "tracks": n_tracks,
        "episode_seconds": seconds,
        "iteration_s": round(dt, 3),
        "first_iteration_s": round(first, 2),
        "physics_steps_per_s": round(float(m["env_steps"]) * robot.n_substeps / dt, 1),
    }


def _short(e: BaseException) -> str:
    text = " ".join(f"{type(e).__name__}: {e}".split())
    return text[:300]


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--robot", default="rabbit")
    p.add_argument("--impls", nargs="+", default=["jax", "warp"], choices=["jax", "warp"])
    p.add_argument("--batch", type=int, nargs="+", default=[4096, 8192, 16384, 32768])
    p.add_argument("--seconds", type=float, default=2.0, help="episode of the throughput (s)")
    p.add_argument("--directions", type=int, default=64)
    p.add_argument("--tracks", type=int, default=8)
    p.add_argument("--episode-seconds", type=float, default=10.0)
    p.add_argument("--skip-iteration", action="store_true")
    p.add_argument("--json", action="store_true")
    a = p.parse_args(argv)
    for name in ("batch",):
        for v in getattr(a, name):
            if v < 1:
                p.error(f"--{name} {v}: must be >= 1")
    rows = {}
    for impl in a.impls:
        row = {"throughput": [], "iteration": None, "error": None}
        try:
            for b in a.batch:
                row["throughput"].append(throughput(a.robot, impl, b, a.seconds))
            if not a.skip_iteration:
                row["iteration"] = iteration(
                    a.robot, impl, a.directions, a.tracks, a.episode_seconds
                )
        except Exception as e:  # noqa: BLE001 (an implementation that cannot run: its row says why)
            row["error"] = _short(e)
        rows[impl] = row

    def best(impl):
        t = rows[impl]["throughput"]
        return t[-1]["physics_steps_per_s"] if t and rows[impl]["error"] is None else -1.0

    ran = [i for i in rows if best(i) > 0]
    out = {
        "robot": a.robot,
        "device": device_name(),
        "impls": rows,
        "faster": max(ran, key=best) if ran else None,
    }
    print(json.dumps(out) if a.json else json.dumps(out, indent=2))
    return 0 if ran else 1


if __name__ == "__main__":
    sys.exit(main())
