"""Episodes per second of the statistical evaluation (`lmpc_jax.stats.evaluate_many`) in
MuJoCo C: N episodes of S seconds, batched C_CHUNK simulations per `Episodes.run` call.

    python benchmarks/evaluate_many.py [--policy policies/rabbit_nominal.json]
        [--episodes 100] [--seconds 20] [--tracks random:10:1:3 | --track 0:30] [--seed 0]

Prints one JSON object: the settings, wall time, episodes/s, simulated seconds per wall
second, the extrapolated time of 1000 episodes, and the evaluation's success rate.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

from lmpc_jax import stats  # noqa: E402
from lmpc_jax.policy_file import load_policy, robot_of  # noqa: E402


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--policy", default=os.path.join(ROOT, "policies", "rabbit_nominal.json"))
    ap.add_argument("--episodes", type=int, default=100)
    ap.add_argument("--seconds", type=float, default=20.0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--chunk", type=int, default=stats.C_CHUNK)
    where = ap.add_mutually_exclusive_group()
    where.add_argument("--track", default=None)
    where.add_argument("--tracks", default=None)
    a = ap.parse_args(argv)
    kw = {"track": a.track} if a.track else {"random_tracks": a.tracks or "random:10:1:3"}
    pol = load_policy(a.policy)
    robot = robot_of(pol)  # the file's own controller constants
    t0 = time.perf_counter()
    res = stats.evaluate_many(robot, pol.params, a.episodes, a.seed, a.seconds, chunk=a.chunk, **kw)
    wall = time.perf_counter() - t0
    print(
        json.dumps(
            {
                "benchmark": "evaluate_many",
                "backend": "mujoco",
                "robot": robot.name,
                "policy": os.path.relpath(a.policy, ROOT),
                "episodes": a.episodes,
                "seconds": a.seconds,
                "track": res["track"],
                "chunk": a.chunk,
                "cpus": os.cpu_count(),
                "cpu": platform.processor() or platform.machine(),
                "wall_s": round(wall, 2),
                "episodes_per_s": round(a.episodes / wall, 3),
                "sim_s_per_wall_s": round(a.episodes * a.seconds / wall, 1),
                "extrapolated_1000_episodes_s": round(1000 * wall / a.episodes, 1),
                "success_rate": res["success_rate"],
                "mean_distance_m": res["mean_distance_m"],
            }
        )
    )


if __name__ == "__main__":
    main()
