"""Record `lmpc evaluate --json` of every shipped policy on the README's tracks, both
backends (the behaviour the refactor of issue 12 must keep). Run once before a change, on a
clean checkout of the revision to keep:
    git worktree add /tmp/golden_wt REV
    LMPC_GOLDEN_ROOT=/tmp/golden_wt PYTHONPATH=/tmp/golden_wt \
        python tests/data/record_golden.py > tests/data/golden_evaluate.json
One robot's cases only, in place (e.g. after an intended change of Digit's controller):
    python tests/data/record_golden.py --only digit_ --update tests/data/golden_evaluate.json
"""

import json
import os
import subprocess
import sys

#: the checkout to record (default: this one); PYTHONPATH must point there too
ROOT = os.environ.get("LMPC_GOLDEN_ROOT", os.path.join(os.path.dirname(__file__), "..", ".."))

CASES = [
    ("rabbit_seed", "0:30", 10, [], None),
    ("rabbit_nominal", "0:2,13:4,0:3,-13:4,0:3", 20, ["t=2.0,fx=10,fy=0,dur=0.25"], None),
    ("rabbit_nominal", "0:1,11:3,0:2,-11:3,0:3", 20, [], None),
    ("rabbit_nominal", "0:1,-15:3,0:2,15:3,0:3", 20, [], None),
    ("rabbit_nominal", "0:1,13:3,0:2,-13:3,0:3", 20, [], 3),
    ("rabbit_backward", "0:30", 20, [], None),
    ("rabbit_in_place", "0:30", 20, [], None),
    ("digit_nominal", "0:1,13:3,0:2,-13:3,0:3", 20, ["t=1.5,fx=0,fy=40,dur=0.2"], None),
    ("digit_nominal", "0:1,15:6,0:5", 20, [], None),
    ("digit_nominal", "0:1,-11:3,0:2,11:3,0:3", 20, [], 2),
    ("digit_backward", "0:30", 20, [], None),
    ("digit_in_place", "0:30", 20, [], None),
]


def main(argv=None):
    """python tests/data/record_golden.py [--only PREFIX] [--update FILE]: --only records
    the cases of the policies whose name starts with PREFIX; --update FILE replaces those
    cases in FILE (the golden file) in place, keeping the others, instead of printing."""
    import argparse

    ap = argparse.ArgumentParser(prog="record_golden.py")
    ap.add_argument("--only", default="", help="record only policies named PREFIX...")
    ap.add_argument("--update", default=None, help="replace the recorded cases in FILE")
    args = ap.parse_args(argv)
    out = []
    for backend in ("mujoco", "mjx"):
        for name, track, secs, pushes, seed in CASES:
            if not name.startswith(args.only):
                continue
            cmd = [
                sys.executable,
                "-m",
                "lmpc_jax.cli",
                "evaluate",
                f"policies/{name}.json",
                "--track",
                track,
                "--seconds",
                str(secs),
                "--backend",
                backend,
                "--json",
            ]
            for p in pushes:
                cmd += ["--push", p]
            if seed is not None:
                cmd += ["--seed", str(seed)]
            res = json.loads(
                subprocess.run(cmd, check=True, capture_output=True, cwd=ROOT, text=True).stdout
            )
            out.append(
                {
                    "policy": name,
                    "track": track,
                    "seconds": secs,
                    "pushes": pushes,
                    "seed": seed,
                    "result": res,
                }
            )
            print(backend, name, track, res, file=sys.stderr, flush=True)
    if args.update is None:
        print(json.dumps(out, indent=1))
        return
    with open(args.update) as f:
        cases = json.load(f)

    def key(c):
        return (c["policy"], c["track"], c["seconds"], tuple(c["pushes"]), c["seed"])

    new = {(key(c), c["result"]["backend"]): c for c in out}
    merged = [new.pop((key(c), c["result"]["backend"]), c) for c in cases]
    merged += list(new.values())  # cases not in the file yet
    with open(args.update, "w") as f:
        f.write(json.dumps(merged, indent=1) + "\n")


if __name__ == "__main__":
    main()
