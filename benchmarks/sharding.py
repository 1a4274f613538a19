"""MJX ARS iteration on 1 vs 2 forced CPU devices: speed-up and same M.

    python benchmarks/sharding.py --robot rabbit --json [--devices 2] [--directions 8]

Each device count runs in its own process with
XLA_FLAGS=--xla_force_host_platform_device_count=D; the rollouts of an iteration are
sharded over the devices (lmpc_jax.episode.mjx.batched). Prints both iteration times
(after compilation), the speed-up, and the largest difference between the two final M.
On a multi-GPU host the same code shards over the GPUs.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile

CHILD = r"""
import os, sys, time, json, functools
import jax, jax.numpy as jnp, numpy as np
from lmpc_jax import ars, policy, tracks
from lmpc_jax.env import LmpcEnv
from lmpc_jax.world import sample
from lmpc_jax.robots import get_robot
robot_name, n_dir, n_trk, secs, iters, out = sys.argv[1:7]
r = get_robot(robot_name); env = LmpcEnv.create(r)
cfg = ars.ARSConfig(n_directions=int(n_dir), tracks_per_direction=int(n_trk),
                    episode_seconds=float(secs))
pool = tracks.track_pool(tracks.TrackConfig())
st = ars.init_state(policy.seed_params(r), jax.random.PRNGKey(0), 0.03)
worlds = sample.sampler(pool, (-1.0, 1.2), None, env.nu)
it = jax.jit(functools.partial(ars.iteration, env, cfg, worlds,
                               jnp.asarray(r.obs_std_floor, jnp.float32)))
h = ars.ARSHyper.create()
t = time.perf_counter(); st, _ = it(st, h); jax.block_until_ready(st)
first = time.perf_counter() - t
times = []
for _ in range(int(iters)):
    t = time.perf_counter(); st, _ = it(st, h); jax.block_until_ready(st)
    times.append(time.perf_counter() - t)
np.save(out, np.asarray(st.params["M"]))
print("RESULT", json.dumps({"devices": jax.device_count(), "iteration_s": min(times),
                            "compile_s": first - min(times)}))
"""


def run(devices, args, out):
    env = dict(
        os.environ,
        XLA_FLAGS=f"--xla_force_host_platform_device_count={devices}",
        JAX_PLATFORMS="cpu",
    )
    r = subprocess.run(
        [
            sys.executable,
            "-c",
            CHILD,
            args.robot,
            str(args.directions),
            str(args.tracks),
            str(args.episode_seconds),
            str(args.iterations),
            out,
        ],
        capture_output=True,
        text=True,
        env=env,
    )
    for line in r.stdout.splitlines():
        if line.startswith("RESULT "):
            return json.loads(line[7:])
    raise RuntimeError(r.stderr[-3000:])


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--robot", default="rabbit")
    p.add_argument("--devices", type=int, default=2)
    p.add_argument("--directions", type=int, default=8)
    p.add_argument("--tracks", type=int, default=1)
    p.add_argument("--episode-seconds", type=float, default=2.0)
    p.add_argument("--iterations", type=int, default=2)
    p.add_argument("--json", action="store_true")
    a = p.parse_args(argv)
    import numpy as np

    with tempfile.TemporaryDirectory() as d:
        one = run(1, a, os.path.join(d, "one.npy"))
        many = run(a.devices, a, os.path.join(d, "many.npy"))
        m1, m2 = np.load(os.path.join(d, "one.npy")), np.load(os.path.join(d, "many.npy"))
    out = {
        "robot": a.robot,
        "devices": a.devices,
        "one_device_s": round(one["iteration_s"], 3),
        "sharded_s": round(many["iteration_s"], 3),
        "speedup": round(one["iteration_s"] / many["iteration_s"], 3),
        "max_abs_diff_M": float(np.max(np.abs(m1 - m2))),
    }
    print(json.dumps(out) if a.json else json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
