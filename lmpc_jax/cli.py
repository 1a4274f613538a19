"""`lmpc`: train, export, evaluate (and plot) from the command line.

    lmpc train rabbit [--iterations 60 ...]      # TrainConfig fields as flags (tyro)
    lmpc export RUN_DIR [--out policies/NAME.json]
    lmpc evaluate POLICY.json --track "0:2,13:4,0:3,-13:4,0:3" --seconds 20 \\
        --backend mujoco [--push "t=2.0,fx=10,fy=0,dur=0.25" ...] [--seed N] --json

Bad input (malformed specs, out-of-range numbers, missing or invalid files, unknown
robots) ends with exit code 2 and one line on stderr, never a traceback.
"""

from __future__ import annotations

import argparse
import json
import os
import sys

EXIT_BAD_INPUT = 2


class BadInputError(Exception):
    pass


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, exit 2
        print(f"{self.prog}: error: {message}", file=sys.stderr)
        raise SystemExit(EXIT_BAD_INPUT)


def _bad_input_types():
    from lmpc_jax.policy_file import PolicyFileError
    from lmpc_jax.robots import UnknownRobotError
    from lmpc_jax.scenario import PushSpecError
    from lmpc_jax.terrain import TrackSpecError

    return (
        PolicyFileError,
        UnknownRobotError,
        PushSpecError,
        TrackSpecError,
        BadInputError,
        ValueError,
        FileNotFoundError,
        FileExistsError,
        IsADirectoryError,
        PermissionError,
    )


def cmd_evaluate(argv):
    p = _Parser(prog="lmpc evaluate", description="Run a policy on a track and print metrics.")
    p.add_argument("policy", help="exported policy (.json)")
    p.add_argument("--track", required=True, help="'slope_deg:length_m,...' from x = 0, flat after")
    p.add_argument("--seconds", required=True, help="simulated time (s)")
    p.add_argument("--backend", default="mujoco", choices=["mujoco", "mjx"])
    p.add_argument(
        "--push",
        action="append",
        default=[],
        help="'t=2.0,fx=10,fy=0,dur=0.25' (N, world frame, on the torso); repeatable",
    )
    p.add_argument("--seed", type=int, default=None, help="seed of small initial joint offsets")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    a = p.parse_args(argv)
    from lmpc_jax.evaluate import check_seconds, evaluate
    from lmpc_jax.policy_file import load_policy
    from lmpc_jax.robots import get_robot
    from lmpc_jax.scenario import parse_push
    from lmpc_jax.terrain import parse_track

    track = parse_track(a.track)
    seconds = check_seconds(a.seconds)
    pushes = tuple(parse_push(s) for s in a.push)
    pol = load_policy(a.policy)
    result = evaluate(get_robot(pol.robot), pol.params, track, seconds, a.backend, pushes, a.seed)
    if a.json:
        print(json.dumps(result))
    else:
        for k, v in result.items():
            print(f"{k:>20}: {v}")
    return 0


def cmd_export(argv):
    p = _Parser(prog="lmpc export", description="Export a run's policy to policies/<name>.json.")
    p.add_argument("run_dir", help="a training run folder (with checkpoints/)")
    p.add_argument("--out", default=None, help="output path (default policies/<run name>.json)")
    p.add_argument("--name", default=None, help="policy name (default: the run folder's name)")
    a = p.parse_args(argv)
    import jax
    import numpy as np

    from lmpc_jax import checkpoint, policy_file
    from lmpc_jax.train import TrainConfig, seed_state_template

    run_dir = a.run_dir
    if not os.path.isdir(run_dir):
        raise BadInputError(f"run folder {run_dir!r} does not exist")
    cfg_path = os.path.join(run_dir, "config.json")
    if not os.path.exists(cfg_path):
        raise BadInputError(f"{run_dir!r} is not a training run (no config.json)")
    with open(cfg_path) as f:
        robot_name = json.load(f).get("robot", "rabbit")
    from lmpc_jax.robots import get_robot

    robot = get_robot(robot_name)
    template = seed_state_template(robot, TrainConfig(robot=robot_name).lr)
    state, step = checkpoint.restore(
        os.path.join(run_dir, "checkpoints"), template, log=lambda m: print(m, file=sys.stderr)
    )
    if state is None:
        raise BadInputError(f"{run_dir!r} has no readable checkpoint")
    name = a.name or os.path.basename(os.path.normpath(run_dir))
    out = a.out or os.path.join("policies", f"{name}.json")
    params = jax.tree_util.tree_map(np.asarray, state.params)
    path, npz = policy_file.save_policy(
        out, robot, params, name=name, meta={"iterations": int(step), "run_dir": run_dir}
    )
    print(f"exported iteration {step} of {run_dir} to {path} and {npz}")
    return 0


def cmd_train(argv):
    import tyro

    from lmpc_jax.robots import ROBOTS
    from lmpc_jax.train import TrainConfig, train

    if not argv or argv[0].startswith("-"):
        if argv and argv[0] in ("-h", "--help"):
            print(
                f"usage: lmpc train ROBOT [options]   (ROBOT: {', '.join(ROBOTS)})\n"
                "options: see `lmpc train rabbit --help`"
            )
            return 0
        raise BadInputError(f"lmpc train needs a robot first: one of {', '.join(ROBOTS)}")
    robot = argv[0]
    if robot not in ROBOTS:
        raise BadInputError(f"unknown robot {robot!r}; choose one of: {', '.join(ROBOTS)}")
    from lmpc_jax.experiments import defaults

    default = defaults.train_config(robot)
    cfg = tyro.cli(TrainConfig, args=argv[1:], default=default, prog=f"lmpc train {robot}")
    cfg.validate()
    _, path = train(cfg)
    print(f"policy exported to {path}")
    return 0


def cmd_plot(argv):
    p = _Parser(prog="lmpc plot", description="Training curves of a run (PNG).")
    p.add_argument("run_dir")
    p.add_argument("--out", default=None, help="PNG path (default RUN_DIR/curves.png)")
    a = p.parse_args(argv)
    from lmpc_jax.plots import plot_run

    path = plot_run(a.run_dir, a.out)
    print(f"wrote {path}")
    return 0


COMMANDS = {"train": cmd_train, "export": cmd_export, "evaluate": cmd_evaluate, "plot": cmd_plot}


def main(argv=None):
    argv = sys.argv[1:] if argv is None else list(argv)
    if not argv or argv[0] in ("-h", "--help"):
        print(__doc__.strip())
        return 0 if argv else EXIT_BAD_INPUT
    cmd, rest = argv[0], argv[1:]
    if cmd not in COMMANDS:
        print(
            f"lmpc: error: unknown command {cmd!r}; choose one of: {', '.join(COMMANDS)}",
            file=sys.stderr,
        )
        return EXIT_BAD_INPUT
    try:
        return COMMANDS[cmd](rest)
    except _bad_input_types() as e:
        msg = str(e).splitlines()[0] if str(e) else type(e).__name__
        print(f"lmpc {cmd}: error: {msg}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print(f"lmpc {cmd}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
