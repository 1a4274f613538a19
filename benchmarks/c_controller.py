"""Time per control step of the generated C controller and of the numpy controller.

    python benchmarks/c_controller.py [--policy policies/rabbit_nominal.json] [--json]

C: a small C driver (compiled with the same flags as the tests, -O2) calls lmpc_step in
a loop over a table of sensor records (the model's standing pose plus noise, written by
Python in the layout of `lmpc_inputs`) and times it with clock_gettime(CLOCK_MONOTONIC);
the figure is the best of several repeats, in microseconds per step (goal: under 2 us).
numpy: `control.control_step` on numpy arrays, as `deploy.Runner` calls it. Without
--policy the exported Rabbit policy is used when it exists, else the seed policy; any
robot's policy works (the C is generated from its description).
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
from lmpc_jax.codegen import emit_c, runtime  # noqa: E402
from lmpc_jax.policy_file import load_policy, robot_of  # noqa: E402
from lmpc_jax.robots import get_robot  # noqa: E402

DEFAULT_POLICY = os.path.join(ROOT, "policies", "rabbit_nominal.json")
N_TABLE = 1024

# The driver varies the sensors from step to step (a table of N_TABLE records) so that the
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
    static lmpc_inputs table[N_TABLE];
    long steps = argc > 2 ? atol(argv[2]) : 1000000L;
    int repeats = 7, r;
    double best = 1e30, checksum = 0.0;
    FILE *f = argc > 1 ? fopen(argv[1], "rb") : NULL;
    if (f == NULL || fread(table, sizeof(lmpc_inputs), N_TABLE, f) != N_TABLE) return 2;
    fclose(f);
    for (r = 0; r < repeats; ++r) {
        lmpc_state st;
        lmpc_outputs out;
        long k;
        double t0, dt;
        lmpc_init(&st);
        t0 = now_s();
        for (k = 0; k < steps; ++k) {
            lmpc_step(&table[k & (N_TABLE - 1)], &st, &out);
            checksum += out.q_target[0] + out.q_target[LMPC_N_JOINTS - 1];
        }
        dt = now_s() - t0;
        if (dt < best) best = dt;
    }
    printf("%.6f %.17g\n", 1e6 * best / (double)steps, checksum);
    return 0;
}
"""


def _table(robot, model, ctrl) -> np.ndarray:
    """N_TABLE sensor records around the standing pose (contacts alternating)."""
    rng = np.random.default_rng(0)
    s0 = emit_c.example_sensors(robot, model)
    s = {}
    for k, v in s0.items():
        v = np.asarray(v)
        if v.dtype == bool:
            s[k] = (np.arange(N_TABLE)[:, None] >> (2 + np.arange(v.size))) % 2 == 0
        else:
            s[k] = v + rng.normal(0, 0.05, (N_TABLE,) + v.shape)
    return ctrl._pack(ctrl.dtypes["inputs"], ctrl.layout.inputs, s, (N_TABLE,))


def time_c(robot, params, steps: int) -> float:
    """Best-of-7 microseconds per lmpc_step call (compiled with codegen_c.CFLAGS)."""
    cc = codegen_c.find_compiler()
    if cc is None:
        raise RuntimeError("no C compiler (cc) found")
    model = robot.load_model()
    with tempfile.TemporaryDirectory() as d:
        ctrl = runtime.build(d, robot, params, name="bench", model=model)
        table = os.path.join(d, "table.bin")
        _table(robot, model, ctrl).tofile(table)
        with open(os.path.join(d, "bench.c"), "w") as f:
            f.write(_DRIVER)
        exe = os.path.join(d, "bench")
        cmd = [cc, *codegen_c.CFLAGS, "-I", d, "-o", exe, os.path.join(d, "bench.c")]
        cmd += [os.path.join(d, codegen_c.SOURCE_NAME), "-lm"]
        subprocess.run(cmd, check=True, capture_output=True, text=True)
        out = subprocess.run([exe, table, str(steps)], check=True, capture_output=True, text=True)
    return float(out.stdout.split()[0])


def time_numpy(robot, params, steps: int) -> float:
    """Best-of-5 microseconds per control.control_step call on numpy arrays."""
    model = robot.load_model()
    rng = np.random.default_rng(0)
    s0 = emit_c.example_sensors(robot, model)
    sens = [
        {k: v if np.asarray(v).dtype == bool else v + rng.normal(0, 0.05, np.shape(v))
         for k, v in s0.items()}
        for _ in range(64)
    ]  # fmt: skip
    dt = robot.control_dt(model)
    best = float("inf")
    for _ in range(5):
        cs = emit_c.initial_state(robot, len(robot.joint_names))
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
        robot, params, name = robot_of(pol), pol.params, path
    else:
        robot = get_robot("rabbit")
        params, name = policy.seed_params(robot), "seed"
    result = {
        "robot": robot.name,
        "policy": _shown(name) if path else name,
        "c_double_us_per_step": round(time_c(robot, params, a.steps), 4),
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
