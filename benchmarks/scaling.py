"""How one ARS iteration's time grows: directions, tracks, episode length, processes.

    python benchmarks/scaling.py --json [--backends mujoco mjx] [--processes 1 2]
        [--directions 16 64 256 1024 4096] [--tracks 1] [--episode-seconds 0.1]
        [--extra-points] [--mjx-directions 16 128] [--markdown benchmarks/results/scaling.md]

Each (backend, number of processes P) is one launch of P processes (P > 1: a
`jax.distributed` run on localhost, exactly what `lmpc train --distributed` does:
`lmpc_jax.iteration.make_iteration` with a cluster); each process steps through the same
grid of (directions N, tracks T, episode seconds), timing the iteration after a first,
compiling one (the best of `--repeats`). A point's work is its rollout steps
(2N + 1) T x control steps per episode; per (backend, P) a least-squares line

    iteration_s = overhead_s + per_rollout_step_us * 1e-6 * rollout_steps

is fitted. With P = 2 every point's M is compared with P = 1's (max |dM|). The MuJoCo C
backend with P processes gives each `LMPC_THREADS` = cores / P threads. MJX compiles
every shape again (about a minute each on a CPU), so its grid is `--mjx-directions`.
`--markdown` writes the table and the fit for the README.
"""

from __future__ import annotations

import argparse
import json
import os
import socket
import subprocess
import sys
import tempfile
import time

sys.path.insert(0, __file__.rsplit("/", 1)[0])


def _grid(a, backend):
    dirs = a.mjx_directions if backend == "mjx" else a.directions
    points = [(n, t, s) for n in dirs for t in a.tracks for s in a.episode_seconds]
    if a.extra_points and backend == "mujoco":  # the other two axes at a middle N
        n = 256 if 256 in dirs else dirs[len(dirs) // 2]
        points += [(n, 4, a.episode_seconds[0]), (n, 1, 4 * a.episode_seconds[0])]
    seen, out = set(), []
    for p in points:
        if p not in seen:
            seen.add(p)
            out.append(p)
    return out


def child(a):
    """One process of a launch: every grid point, RESULT lines from process 0."""
    import jax
    import jax.numpy as jnp
    import numpy as np

    from lmpc_jax import ars, distributed, tracks
    from lmpc_jax.env import LmpcEnv
    from lmpc_jax.robots import get_robot
    from lmpc_jax.train import TrainConfig, make_iteration, seed_state
    from lmpc_jax.world import sample

    cluster = distributed.initialize() if int(os.environ["LMPC_NUM_PROCESSES"]) > 1 else None
    robot = get_robot(a.robot)
    env = LmpcEnv.create(robot)
    base = TrainConfig(robot=a.robot, warmup_rollouts=2)
    pool = tracks.track_pool(base.tracks)
    floor = jnp.asarray(robot.obs_std_floor, jnp.float32)
    state0 = seed_state(env, robot, base, pool, jax.random.PRNGKey(0), a.child)
    if cluster is not None:
        state0 = distributed.broadcast(state0)
    worlds = sample.sampler(pool, base.tracks.start_range_m, None, env.nu)
    hyper = ars.ARSHyper.create()
    for n, t, secs in _grid(a, a.child):
        cfg = TrainConfig(
            robot=a.robot,
            ars=ars.ARSConfig(n_directions=n, tracks_per_direction=t, episode_seconds=secs),
        )
        step = make_iteration(env, cfg, worlds, floor, a.child, cluster)
        t0 = time.perf_counter()
        state, m = step(state0, hyper)
        jax.block_until_ready(state)
        first = time.perf_counter() - t0
        times = []
        for _ in range(a.repeats):
            t0 = time.perf_counter()
            state, m = step(state, hyper)
            jax.block_until_ready(state)
            times.append(time.perf_counter() - t0)
        if cluster is None or cluster.is_main:
            n_steps = ars.n_episode_steps(env, cfg.ars)
            row = {
                "directions": n,
                "tracks": t,
                "episode_seconds": secs,
                "control_steps": n_steps,
                "rollouts": (2 * n + 1) * t,
                "rollout_steps": (2 * n + 1) * t * n_steps,
                "iteration_s": round(min(times), 4),
                "first_iteration_s": round(first, 3),
                "M": np.asarray(state.params["M"]).tolist(),
            }
            print("RESULT " + json.dumps(row), flush=True)


def _port() -> int:
    with socket.socket() as s:
        s.bind(("localhost", 0))
        return s.getsockname()[1]


def launch(a, backend: str, procs: int) -> list[dict]:
    """P processes of one (backend, P): their process 0's rows."""
    port = _port()
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    argv = [sys.executable, __file__, "--child", backend, *_passthrough(a)]
    ps, logs = [], []
    for i in range(procs):
        env = dict(
            os.environ,
            LMPC_COORDINATOR=f"localhost:{port}",
            LMPC_NUM_PROCESSES=str(procs),
            LMPC_PROCESS_ID=str(i),
            LMPC_THREADS=str(max(1, (cores or 1) // procs)),
        )
        if backend == "mujoco":
            env.setdefault("JAX_PLATFORMS", "cpu")
        # files, not pipes: a full pipe of one process would stall the other's collective
        out, err = tempfile.TemporaryFile("w+"), tempfile.TemporaryFile("w+")
        logs.append((out, err))
        ps.append(subprocess.Popen(argv, env=env, stdout=out, stderr=err, text=True))
    texts = []
    for p, (out, err) in zip(ps, logs, strict=True):
        p.wait()
        out.seek(0)
        err.seek(0)
        texts.append((out.read(), err.read()))
        if p.returncode != 0:
            raise RuntimeError(
                f"{backend} with {procs} process(es) failed:\n{texts[-1][1][-3000:]}"
            )
    outs = texts
    rows = [json.loads(ln[7:]) for ln in outs[0][0].splitlines() if ln.startswith("RESULT ")]
    for r in rows:
        r.update(backend=backend, processes=procs)
    return rows


def _passthrough(a) -> list[str]:
    out = ["--robot", a.robot, "--repeats", str(a.repeats)]
    out += ["--directions", *map(str, a.directions)]
    out += ["--mjx-directions", *map(str, a.mjx_directions)]
    out += ["--tracks", *map(str, a.tracks)]
    out += ["--episode-seconds", *map(str, a.episode_seconds)]
    return out + (["--extra-points"] if a.extra_points else [])


def fit(rows) -> dict:
    """Least squares iteration_s = overhead_s + cost * rollout_steps."""
    import numpy as np

    x = np.array([r["rollout_steps"] for r in rows], float)
    y = np.array([r["iteration_s"] for r in rows], float)
    if len(rows) < 2 or np.ptp(x) == 0:
        return {"points": len(rows)}
    A = np.stack([np.ones_like(x), x], 1)
    (c0, c1), *_ = np.linalg.lstsq(A, y, rcond=None)
    pred = A @ np.array([c0, c1])
    ss = float(np.sum((y - y.mean()) ** 2))
    r2 = 1.0 - float(np.sum((y - pred) ** 2)) / ss if ss > 0 else 1.0
    return {
        "points": len(rows),
        "overhead_s": round(float(c0), 4),
        "per_rollout_step_us": round(float(c1) * 1e6, 3),
        "rollout_steps_per_s": round(1.0 / float(c1), 1) if c1 > 0 else None,
        "r2": round(r2, 4),
    }


def markdown(result) -> str:
    lines = [
        f"One ARS iteration of {result['robot']} ({result['device']}; {result['note']}).",
        "",
        "| backend | processes | N | T | episode (s) | rollout steps | iteration (s) |"
        " max abs dM vs 1 process |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in result["points"]:
        dm = r.get("max_abs_dM_vs_1_process")
        lines.append(
            f"| {r['backend']} | {r['processes']} | {r['directions']} | {r['tracks']} | "
            f"{r['episode_seconds']:g} | {r['rollout_steps']:,} | {r['iteration_s']:.3f} | "
            f"{'-' if dm is None else f'{dm:.1e}'} |"
        )
    lines += [
        "",
        "Fit per backend and process count: iteration_s = overhead_s + per-step cost x "
        "rollout steps.",
        "",
        "| backend | processes | overhead (s) | per rollout step (us) | rollout steps/s | R^2 |",
        "|---|---|---|---|---|---|",
    ]
    for f in result["fits"]:
        if "overhead_s" not in f:
            continue
        lines.append(
            f"| {f['backend']} | {f['processes']} | {f['overhead_s']:.3f} | "
            f"{f['per_rollout_step_us']:.2f} | {f['rollout_steps_per_s']:,.0f} | {f['r2']:.3f} |"
        )
    return "\n".join(lines) + "\n"


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--robot", default="rabbit")
    p.add_argument("--backends", nargs="+", default=["mujoco", "mjx"], choices=["mujoco", "mjx"])
    p.add_argument("--processes", nargs="+", type=int, default=[1, 2])
    p.add_argument("--directions", nargs="+", type=int, default=[16, 64, 256, 1024, 4096])
    p.add_argument("--mjx-directions", nargs="+", type=int, default=[16, 128])
    p.add_argument("--tracks", nargs="+", type=int, default=[1])
    p.add_argument("--episode-seconds", nargs="+", type=float, default=[0.1])
    p.add_argument("--extra-points", action="store_true", help="T = 4 and 4x the episode")
    p.add_argument("--repeats", type=int, default=2)
    p.add_argument("--mjx-processes", nargs="+", type=int, default=[1])
    p.add_argument("--markdown", default=None, help="also write the tables here")
    p.add_argument("--note", default="", help="a line about the machine (e.g. shared)")
    p.add_argument("--json", action="store_true")
    p.add_argument("--child", default=None, help=argparse.SUPPRESS)
    a = p.parse_args(argv)
    for name in ("processes", "directions", "mjx_directions", "tracks", "repeats"):
        vals = getattr(a, name)
        for v in vals if isinstance(vals, list) else [vals]:
            if v < 1:
                p.error(f"--{name.replace('_', '-')} {v}: must be >= 1")
    if any(not 0 < s <= 600 for s in a.episode_seconds):
        p.error(f"--episode-seconds {a.episode_seconds}: each must be in (0, 600]")
    if a.child:
        child(a)
        return 0
    from _common import device_name

    points, fits = [], []
    for backend in a.backends:
        one = None
        for procs in a.processes if backend == "mujoco" else a.mjx_processes:
            rows = launch(a, backend, procs)
            if procs == 1:
                one = {(r["directions"], r["tracks"], r["episode_seconds"]): r for r in rows}
            elif one is not None:
                import numpy as np

                for r in rows:
                    ref = one.get((r["directions"], r["tracks"], r["episode_seconds"]))
                    if ref is not None:
                        dm = np.max(np.abs(np.asarray(r["M"]) - np.asarray(ref["M"])))
                        r["max_abs_dM_vs_1_process"] = float(dm)
            points += rows
            fits.append({"backend": backend, "processes": procs, **fit(rows)})
    for r in points:
        del r["M"]
    result = {
        "robot": a.robot,
        "device": device_name(),
        "note": a.note or "machine possibly shared with other work",
        "points": points,
        "fits": fits,
    }
    if a.markdown:
        os.makedirs(os.path.dirname(a.markdown) or ".", exist_ok=True)
        with open(a.markdown, "w") as f:
            f.write(markdown(result))
    print(json.dumps(result) if a.json else json.dumps(result, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
