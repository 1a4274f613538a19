"""Peak memory of an ARS iteration against episode length (rollouts keep sums only).

    python benchmarks/memory.py --robot rabbit --json [--backend mjx] [--steps 1000 10000]

Each episode length runs in its own subprocess; prints peak RSS (MB) for each and the
ratio of the longest to the shortest (target: within 1.2x).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--robot", default="rabbit")
    p.add_argument("--backend", default="mjx")
    p.add_argument("--directions", type=int, default=4)
    p.add_argument(
        "--steps",
        type=int,
        nargs="+",
        default=[1000, 10000],
        help="episode lengths in physics steps",
    )
    p.add_argument("--json", action="store_true")
    a = p.parse_args(argv)
    from lmpc_jax.robots import get_robot

    robot = get_robot(a.robot)
    model = robot.load_model()
    here = __file__.rsplit("/", 1)[0]
    peaks = {}
    for n in a.steps:
        seconds = n * float(model.opt.timestep)
        code = (
            f"import sys, json; sys.path.insert(0, {here!r}); import ars_iteration as b; "
            f"r = b.ours({a.robot!r}, {a.directions}, 1, {seconds!r}, {a.backend!r}, 1); "
            "print('RESULT', json.dumps(r))"
        )
        r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
        lines = [ln for ln in r.stdout.splitlines() if ln.startswith("RESULT ")]
        if not lines:
            raise RuntimeError(r.stderr[-3000:])
        peaks[n] = json.loads(lines[0][7:])["peak_rss_mb"]
    lo, hi = min(a.steps), max(a.steps)
    out = {
        "robot": a.robot,
        "backend": a.backend,
        "peak_rss_mb": {str(k): round(v, 1) for k, v in peaks.items()},
        "ratio_longest_vs_shortest": round(peaks[hi] / peaks[lo], 3),
    }
    print(json.dumps(out) if a.json else json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
