"""Time per control step of the generated C controller and of the numpy controller.

    python benchmarks/c_controller.py [--policy policies/rabbit_slopes.json] [--json]

C: a small C driver (compiled with the same flags as the tests, -O2) calls lmpc_control
in a loop over a table of recorded-like sensor vectors and times it with
clock_gettime(CLOCK_MONOTONIC); the figure is the best of several repeats, in
microseconds per step (goal: under 2 us). numpy: `control.control_step` on numpy arrays,
as `deploy.Runner` calls it. Without --policy the exported Rabbit policy is used when it
exists, else the seed policy.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

from lmpc_jax import codegen_c, control, policy  # noqa: E402
from lmpc_jax.policy_file import load_policy  # noqa: E402
from lmpc_jax.robots import get_robot  # noqa: E402

DEFAULT_POLICY = os.path.join(ROOT, "policies", "rabbit_slopes.json")

# The driver varies the sensors from step to step (a table of N_TABLE vectors) so that the
# compiler cannot hoist the work out of the loop, and sums the targets so it cannot drop it.
_DRIVER = r"""
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
#include "lmpc_controller.h"

#define N_TABLE 1024

static double now_s(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

int main(int argc, char **argv)
{
    static lmpc_real sensors[N_TABLE][LMPC_N_SENSORS];
    static int contact[N_TABLE][LMPC_N_LEGS];
    long steps = argc > 1 ? atol(argv[1]) : 1000000L;
    int repeats = 7, r, i, j;
    double best = 1e30, checksum = 0.0;
    unsigned long seed = 12345UL;
    for (i = 0; i < N_TABLE; ++i) {
        for (j = 0; j < LMPC_N_SENSORS; ++j) {
            seed = seed * 6364136223846793005UL + 1442695040888963407UL;
            sensors[i][j] = (lmpc_real)(((double)(seed >> 11) / 9007199254740992.0 - 0.5) * 0.8);
        }
        sensors[i][LMPC_S_Q + 1] += (lmpc_real)0.5; /* knees flexed */
        sensors[i][LMPC_S_Q + 3] += (lmpc_real)0.5;
        for (j = 0; j < LMPC_N_LEGS; ++j) contact[i][j] = ((i >> (j + 2)) & 1) == 0;
    }
    for (r = 0; r < repeats; ++r) {
        lmpc_state st;
        lmpc_real q[LMPC_N_JOINTS];
        long k;
        double t0, dt;
        lmpc_init(&st);
        t0 = now_s();
        for (k = 0; k < steps; ++k) {
            lmpc_control(&st, sensors[k & (N_TABLE - 1)], contact[k & (N_TABLE - 1)], q);
            checksum += q[0] + q[3];
        }
        dt = now_s() - t0;
        if (dt < best) best = dt;
    }
    printf("%.6f %.17g\n", 1e6 * best / (double)steps, checksum);
    return 0;
}
"""


def time_c(robot, params, steps: int, real: str = "double") -> float:
    """Best-of-7 microseconds per lmpc_control call (compiled with codegen_c.CFLAGS)."""
    cc = codegen_c.find_compiler()
    if cc is None:
        raise RuntimeError("no C compiler (cc) found")
    with tempfile.TemporaryDirectory() as d:
        codegen_c.write(d, robot, params, name="bench")
        with open(os.path.join(d, "bench.c"), "w") as f:
            f.write(_DRIVER)
        exe = os.path.join(d, "bench")
        cmd = [cc, *codegen_c.CFLAGS, f"-DLMPC_REAL={real}", "-I", d]
        cmd += ["-o", exe, os.path.join(d, "bench.c"), os.path.join(d, codegen_c.SOURCE_NAME)]
        cmd += ["-lm"]
        subprocess.run(cmd, check=True, capture_output=True, text=True)
        out = subprocess.run([exe, str(steps)], check=True, capture_output=True, text=True)
    return float(out.stdout.split()[0])


def time_numpy(robot, params, steps: int) -> float:
    """Best-of-5 microseconds per control.control_step call on numpy arrays."""
    rng = np.random.default_rng(0)
    qpos = np.zeros((64, 7))
    qpos[:, 2:7] = rng.uniform(-0.4, 0.4, (64, 5))
    qvel = rng.normal(0, 1, (64, 7))
    contact = rng.uniform(size=(64, 2)) < 0.6
    sens = [robot.sensors(qpos[i], qvel[i], contact[i]) for i in range(64)]
    dt = robot.control_dt(robot.load_model())
    best = float("inf")
    for _ in range(5):
        cs = control.initial_state(robot.n_legs, xp=np)
        t0 = time.perf_counter()
        for k in range(steps):
            _, cs, _, _ = control.control_step(robot, params, cs, sens[k & 63], dt)
        best = min(best, time.perf_counter() - t0)
    return 1e6 * best / steps


def _shown(path: str) -> str:
    """A path relative to the repository when it is inside it, else absolute."""
    full = os.path.abspath(path)
    return os.path.relpath(full, ROOT) if full.startswith(ROOT + os.sep) else full


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--policy", default=None, help="policy .json (default: see module doc)")
    p.add_argument("--steps", type=int, default=200000, help="C steps per repeat")
    p.add_argument("--numpy-steps", type=int, default=2000, help="numpy steps per repeat")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    a = p.parse_args(argv)
    path = a.policy or (DEFAULT_POLICY if os.path.exists(DEFAULT_POLICY) else None)
    if path:
        pol = load_policy(path)
        robot, params, name = get_robot(pol.robot), pol.params, path
    else:
        robot = get_robot("rabbit")
        params, name = policy.seed_params(robot), "seed"
    result = {
        "robot": robot.name,
        "policy": _shown(name) if path else name,
        "c_double_us_per_step": round(time_c(robot, params, a.steps, "double"), 4),
        "c_float_us_per_step": round(time_c(robot, params, a.steps, "float"), 4),
        "numpy_us_per_step": round(time_numpy(robot, params, a.numpy_steps), 2),
        "goal_c_us_per_step": 2.0,
        "cflags": " ".join(codegen_c.CFLAGS),
        "machine": platform.machine(),
        "processor": platform.processor() or platform.machine(),
    }
    result["speedup_c_vs_numpy"] = round(
        result["numpy_us_per_step"] / result["c_double_us_per_step"], 1
    )
    if a.json:
        print(json.dumps(result))
    else:
        for k, v in result.items():
            print(f"{k:>24}: {v}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
