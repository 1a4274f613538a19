"""Wall time of one ARS iteration (after compilation), side by side with brax's ARS.

    python benchmarks/ars_iteration.py --robot rabbit --json [--directions 16]
        [--tracks 1] [--episode-seconds 2] [--backend auto] [--skip-brax]

Ours: `lmpc_jax.train.make_iteration` on the chosen backend (auto: MuJoCo C batch on a
CPU-only machine, MJX with an accelerator). brax: `brax.training.agents.ars.train` on our
environment (`lmpc_jax.brax_env.BraxEnv`, MJX), with the same number of directions and
episode length on the same device; its epoch time is read from its own timer after the
first (compiling) epoch. Peak memory is that of this process (MB). Each side runs in its
own subprocess so that compile caches and memory do not mix.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time

sys.path.insert(0, __file__.rsplit("/", 1)[0])
from _common import device_name, peak_rss_mb  # noqa: E402


def ours(robot_name, n_dir, n_tracks, seconds, backend, repeats=2):
    import jax
    import jax.numpy as jnp

    from lmpc_jax import ars, tracks
    from lmpc_jax.env import LmpcEnv
    from lmpc_jax.episode import resolve_backend
    from lmpc_jax.robots import get_robot
    from lmpc_jax.train import TrainConfig, make_iteration, seed_state
    from lmpc_jax.world import sample

    robot = get_robot(robot_name)
    env = LmpcEnv.create(robot)
    cfg = TrainConfig(
        robot=robot_name,
        warmup_rollouts=2,
        ars=ars.ARSConfig(
            n_directions=n_dir, tracks_per_direction=n_tracks, episode_seconds=seconds
        ),
    )
    pool = tracks.track_pool(cfg.tracks)
    floor = jnp.asarray(robot.obs_std_floor, jnp.float32)
    backend = resolve_backend(backend)
    state = seed_state(env, robot, cfg, pool, jax.random.PRNGKey(0), backend)
    worlds = sample.sampler(pool, cfg.tracks.start_range_m, cfg.world.pushes, env.nu)
    step = make_iteration(env, cfg, worlds, floor, backend)
    hyper = ars.ARSHyper.create()
    t = time.perf_counter()
    state, _ = step(state, hyper)
    jax.block_until_ready(state)
    first = time.perf_counter() - t
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        state, m = step(state, hyper)
        jax.block_until_ready(state)
        times.append(time.perf_counter() - t)
    it = min(times)
    return {
        "iteration_s": it,
        "compile_s": max(first - it, 0.0),
        "backend": backend,
        "peak_rss_mb": peak_rss_mb(),
        "env_steps": float(m["env_steps"]),
    }


def brax_side(robot_name, n_dir, seconds):
    import jax
    from brax.training.agents.ars import train as brax_ars

    from lmpc_jax.brax_env import BraxEnv
    from lmpc_jax.robots import get_robot

    robot = get_robot(robot_name)
    env = BraxEnv(robot)
    episode = int(round(seconds / env.inner.dt))
    walls = []

    def progress(_, metrics):
        if "training/walltime" in metrics:
            walls.append(float(metrics["training/walltime"]))

    per_epoch = 2 * n_dir * episode
    t = time.perf_counter()
    brax_ars.train(
        env,
        num_timesteps=3 * per_epoch,
        episode_length=episode,
        number_of_directions=n_dir,
        top_directions=max(1, n_dir // 2),
        num_eval_envs=2,
        num_evals=4,
        progress_fn=progress,
    )
    total = time.perf_counter() - t
    epochs = [b - a for a, b in zip(walls[:-1], walls[1:], strict=False)]
    it = min(epochs) if epochs else float("nan")
    first = walls[0] if walls else float("nan")
    del jax
    return {
        "iteration_s": it,
        "compile_s": max(first - it, 0.0),
        "total_s": total,
        "peak_rss_mb": peak_rss_mb(),
    }


def _sub(fn_name, *args):
    code = (
        f"import json, sys; sys.path.insert(0, {__file__.rsplit('/', 1)[0]!r}); "
        f"import ars_iteration as b; print('RESULT', json.dumps(b.{fn_name}(*{args!r})))"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    for line in r.stdout.splitlines():
        if line.startswith("RESULT "):
            return json.loads(line[7:])
    raise RuntimeError(f"{fn_name} failed:\n{r.stderr[-3000:]}")


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--robot", default="rabbit")
    p.add_argument("--directions", type=int, default=16)
    p.add_argument("--tracks", type=int, default=1, help="tracks per direction (ours)")
    p.add_argument("--episode-seconds", type=float, default=2.0)
    p.add_argument("--backend", default="auto", help="ours: auto, mujoco or mjx")
    p.add_argument("--skip-brax", action="store_true")
    p.add_argument("--json", action="store_true")
    a = p.parse_args(argv)
    import jax

    o = _sub("ours", a.robot, a.directions, a.tracks, a.episode_seconds, a.backend)
    b = None if a.skip_brax else _sub("brax_side", a.robot, a.directions, a.episode_seconds)
    out = {
        "robot": a.robot,
        "device": device_name(),
        "devices": jax.device_count(),
        "ours_s": round(o["iteration_s"], 4),
        "brax_ars_s": None if b is None else round(b["iteration_s"], 4),
        "ratio": None if b is None else round(o["iteration_s"] / b["iteration_s"], 4),
        "compile_s": round(o["compile_s"], 2),
        "peak_rss_mb": round(o["peak_rss_mb"], 1),
        "ours_backend": o["backend"],
        "ours_rollouts": (2 * a.directions + 1) * a.tracks,
        "brax_rollouts": 2 * a.directions,
        "episode_seconds": a.episode_seconds,
        "brax_compile_s": None if b is None else round(b["compile_s"], 2),
        "brax_peak_rss_mb": None if b is None else round(b["peak_rss_mb"], 1),
    }
    print(json.dumps(out) if a.json else json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
