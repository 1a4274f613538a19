"""Cost of randomised worlds: a training rollout batch (MuJoCo C, the ARS sums) in the
nominal world and under a randomisation preset, side by side in one run, alternating
repeats (the machine is shared: compare the ratio, not the absolute figures).

    python benchmarks/randomize_cost.py [--robot rabbit] [--batch 66] [--seconds 5]
        [--preset moderate] [--repeats 3] [--json]

Prints one JSON object: env-steps/s of each, and their ratio (target: randomised costs at
most 1.3x the nominal time, issue 13).
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np

from lmpc_jax.world.terrain_window import robot_bodies


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robot", default="rabbit")
    ap.add_argument("--batch", type=int, default=66, help="rollouts (16 directions x 2 x 2 + 2)")
    ap.add_argument("--seconds", type=float, default=5.0)
    ap.add_argument("--preset", default="moderate")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)
    from lmpc_jax import policy, tracks
    from lmpc_jax.episode.cpu import Episodes
    from lmpc_jax.episode.metrics import TRAINING
    from lmpc_jax.robots import get_robot
    from lmpc_jax.world import randomize

    robot = get_robot(a.robot)
    eps = Episodes(robot)
    n, R = int(round(a.seconds / eps.dt)), a.batch
    p = policy.seed_params(robot)
    pb = {k: np.broadcast_to(v, (R,) + v.shape).copy() for k, v in p.items()}
    pool = tracks.track_pool(tracks.TrackConfig())
    rng = np.random.default_rng(0)
    idx = rng.integers(0, pool["x"].shape[0], R)
    trk = {k: v[idx] for k, v in pool.items()}
    worlds = {"track": trk, "joint_noise": rng.uniform(-0.01, 0.01, (R, eps.nu))}
    spec = randomize.load(a.preset)
    rngs = [np.random.default_rng([0, i, 2]) for i in range(R)]
    rand = {**worlds, "rand": randomize.sample_numpy(spec, rngs, eps.dt, robot_bodies(eps.model))}
    eps.run(pb, worlds, 2, metrics=TRAINING)  # warm up the batch
    times = {"nominal": [], "randomised": []}
    steps = {}
    for _ in range(a.repeats):
        for name, w in (("nominal", worlds), ("randomised", rand)):
            t = time.perf_counter()
            out = eps.run(pb, w, n, metrics=TRAINING)
            times[name].append(time.perf_counter() - t)
            steps[name] = int(np.sum(out["steps"]))
    rate = {k: steps[k] / min(v) for k, v in times.items()}
    res = {
        "robot": a.robot,
        "batch": R,
        "seconds": a.seconds,
        "preset": a.preset,
        "env_steps_per_s": {k: round(v, 1) for k, v in rate.items()},
        "time_ratio_randomised_vs_nominal": round(
            (min(times["randomised"]) / steps["randomised"])
            / (min(times["nominal"]) / steps["nominal"]),
            3,
        ),
    }
    print(json.dumps(res) if a.json else json.dumps(res, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
