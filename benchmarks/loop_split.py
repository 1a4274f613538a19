"""Where the closed loop's time goes, against the physics-only ceiling (JSON).

    python benchmarks/loop_split.py --robot rabbit --batch 256 [--controller c] [--repeats 3]

The same episodes as `throughput.py` (the seed policy on flat ground, nothing falls). One
closed-loop rollout is timed as a whole and, inside it, the time spent in mujoco.batch's
step (the physics of the walk, one call per control step); then the physics-only ceiling
(`throughput.py`'s mujoco_batch_physics: the same walk's physics replayed in one call,
`WalkReplay`; call by call for a robot that schedules its gains, Digit).
Printed per repeat, interleaved so that both see the same load:

  loop_vs_ceiling          the loop's steps/s over the ceiling's (throughput.py's
                           c_controller_vs_batch_physics for --controller c)
  physics_share            the share of the loop's time inside the physics step
  walk_physics_vs_ceiling  the walk's physics rate (steps / time in step) over the
                           ceiling's: what the loop would reach with a free controller
                           (below 1 by what one call per control step costs)
  other_ms_per_control_step  the rest (controller, sensing, reward, bookkeeping) per
                           control step of the whole batch (ms)
  other_cpu_ms_per_control_step  the same in CPU time of the calling thread (ms): what
                           the rest costs, without the time other jobs on a shared
                           machine took the core from it
"""

from __future__ import annotations

import argparse
import json
import sys
import time

sys.path.insert(0, __file__.rsplit("/", 1)[0])
from _common import device_name  # noqa: E402
from throughput import WalkReplay, _batch_inputs  # noqa: E402


def split(robot, n: int, seconds: float, controller, replay: WalkReplay) -> dict:
    """One timed closed-loop rollout of n episodes and one of the ceiling."""
    from mujoco import batch as mjbatch

    from lmpc_jax.episode.cpu import Episodes
    from lmpc_jax.episode.metrics import TRAINING

    cpu = Episodes(robot)
    pb, worlds = _batch_inputs(robot, n)
    n_steps = int(round(seconds / cpu.dt))
    cpu.run(pb, worlds, 2, metrics=TRAINING, controller=controller)  # warm up (and compile)
    step = mjbatch.Batch.step
    spent = [0.0, 0.0]  # wall, and this thread's CPU time, inside the physics step

    def timed_step(self, *a, **k):
        t, c = time.perf_counter(), time.thread_time()
        try:
            return step(self, *a, **k)
        finally:
            spent[0] += time.perf_counter() - t
            spent[1] += time.thread_time() - c

    mjbatch.Batch.step = timed_step
    try:
        t, c = time.perf_counter(), time.thread_time()
        out = cpu.run(pb, worlds, n_steps, metrics=TRAINING, controller=controller)
        total, total_cpu = time.perf_counter() - t, time.thread_time() - c
    finally:
        mjbatch.Batch.step = step
    steps = float(out["steps"].sum()) * robot.n_substeps
    ceiling = replay.rate()
    inside = spent[0]
    other_cpu = total_cpu - spent[1]
    return {
        "loop_vs_ceiling": round(steps / total / ceiling, 3),
        "physics_share": round(inside / total, 3),
        "walk_physics_vs_ceiling": round(steps / inside / ceiling, 3),
        "other_ms_per_control_step": round(1e3 * (total - inside) / n_steps, 3),
        "other_cpu_ms_per_control_step": round(1e3 * other_cpu / n_steps, 3),
        "ceiling_steps_per_s": round(ceiling, 1),
        "fell": int(out["fell"].sum()),
    }


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--robot", default="rabbit")
    p.add_argument("--batch", type=int, default=256)
    p.add_argument("--seconds", type=float, default=2.0, help="simulated seconds per episode")
    p.add_argument("--controller", default="c", choices=["c", "numpy"])
    p.add_argument("--repeats", type=int, default=3)
    a = p.parse_args(argv)
    from lmpc_jax.robots import get_robot

    robot = get_robot(a.robot)
    replay = WalkReplay(robot, a.batch, a.seconds)
    runs = [
        split(robot, a.batch, a.seconds, a.controller, replay) for _ in range(max(1, a.repeats))
    ]
    print(
        json.dumps(
            {
                "benchmark": "loop_split",
                "device": device_name(),
                "robot": a.robot,
                "batch": a.batch,
                "controller": a.controller,
                "runs": runs,
            }
        )
    )


if __name__ == "__main__":
    main()
