"""`lmpc`: train, export, evaluate (and plot) from the command line.

    lmpc train rabbit [--iterations 60 ...]      # TrainConfig fields as flags (tyro)
    lmpc export RUN_DIR_OR_POLICY.json [--format json|c] [--out policies/NAME.json | DIR]
    lmpc evaluate POLICY.json --track "0:2,13:4,0:3,-13:4,0:3" --seconds 20 \\
        --backend mujoco [--push "t=2.0,fx=10,fy=0,dur=0.25" ...] [--seed N] --json
    lmpc render POLICY.json --track SPEC --seconds 10 [--push SPEC ...] --out walk.mp4
    lmpc view POLICY.json --track SPEC [--seconds 20] [--push SPEC ...]   # desktop viewer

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
    p = _Parser(
        prog="lmpc export",
        description="Export a run's policy (or re-export a policy .json) as JSON or C99.",
    )
    p.add_argument("run_dir", help="a training run folder (with checkpoints/) or a policy .json")
    p.add_argument(
        "--format",
        default="json",
        choices=["json", "c"],
        help="json: policies/<name>.json (+ .npz); c: a C99 header and source in --out DIR",
    )
    p.add_argument(
        "--out",
        default=None,
        help="output path (json, default policies/<name>.json) or folder (c, default "
        "policies/<name>_c)",
    )
    p.add_argument("--name", default=None, help="policy name (default: the run folder's name)")
    a = p.parse_args(argv)
    from lmpc_jax import policy_file
    from lmpc_jax.robots import get_robot

    source = a.run_dir
    if source.endswith(".json") and not os.path.isdir(source):
        pol = policy_file.load_policy(source)
        robot, params = get_robot(pol.robot), pol.params
        name = a.name or pol.name or os.path.splitext(os.path.basename(source))[0]
        meta, what = {**pol.meta, "exported_from": source}, source
    else:
        robot, params, step = _restore_run(source)
        name = a.name or os.path.basename(os.path.normpath(source))
        meta, what = {"iterations": int(step), "run_dir": source}, f"iteration {step} of {source}"
    if a.format == "c":
        from lmpc_jax import codegen_c

        out = a.out or os.path.join("policies", f"{name}_c")
        header, src = codegen_c.write(out, robot, params, name=name)
        print(f"exported {what} as C99 to {header} and {src}")
        return 0
    out = a.out or os.path.join("policies", f"{name}.json")
    path, npz = policy_file.save_policy(out, robot, params, name=name, meta=meta)
    print(f"exported {what} to {path} and {npz}")
    return 0


def _restore_run(run_dir):
    """(robot, numpy params, iteration) of a training run's latest readable checkpoint."""
    import jax
    import numpy as np

    from lmpc_jax import checkpoint
    from lmpc_jax.robots import get_robot
    from lmpc_jax.train import TrainConfig, seed_state_template

    if not os.path.isdir(run_dir):
        raise BadInputError(f"run folder {run_dir!r} does not exist")
    cfg_path = os.path.join(run_dir, "config.json")
    if not os.path.exists(cfg_path):
        raise BadInputError(f"{run_dir!r} is not a training run (no config.json)")
    with open(cfg_path) as f:
        robot_name = json.load(f).get("robot", "rabbit")
    robot = get_robot(robot_name)
    template = seed_state_template(robot, TrainConfig(robot=robot_name).lr)
    state, step = checkpoint.restore(
        os.path.join(run_dir, "checkpoints"), template, log=lambda m: print(m, file=sys.stderr)
    )
    if state is None:
        raise BadInputError(f"{run_dir!r} has no readable checkpoint")
    return robot, jax.tree_util.tree_map(np.asarray, state.params), step


def cmd_train(argv):
    from lmpc_jax import config_cli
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
    cfg = config_cli.parse(TrainConfig, argv[1:], default, prog=f"lmpc train {robot}")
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


def _episode_args(p):
    p.add_argument("policy", help="exported policy (.json)")
    p.add_argument("--track", required=True, help="'slope_deg:length_m,...' from x = 0, flat after")
    p.add_argument(
        "--push",
        action="append",
        default=[],
        help="'t=2.0,fx=10,fy=0,dur=0.25' (N, world frame, on the torso); repeatable",
    )


def _episode(a):
    from lmpc_jax.evaluate import check_seconds
    from lmpc_jax.policy_file import load_policy
    from lmpc_jax.robots import get_robot
    from lmpc_jax.scenario import parse_push
    from lmpc_jax.terrain import parse_track

    track = parse_track(a.track)
    seconds = check_seconds(a.seconds)
    pushes = tuple(parse_push(s) for s in a.push)
    pol = load_policy(a.policy)
    return get_robot(pol.robot), pol.params, track, seconds, pushes


def _unavailable(cmd, e):
    print(f"lmpc {cmd}: error: {str(e).splitlines()[0]}", file=sys.stderr)
    return 1


def cmd_render(argv):
    p = _Parser(prog="lmpc render", description="Render an episode (CPU runtime) to MP4 or GIF.")
    _episode_args(p)
    p.add_argument("--seconds", default="10", help="simulated time (s)")
    p.add_argument("--out", required=True, help="video file: .mp4 or .gif")
    p.add_argument("--fps", type=float, default=25.0, help="frames per second")
    p.add_argument("--width", type=int, default=640, help="pixels")
    p.add_argument("--height", type=int, default=360, help="pixels")
    p.add_argument("--seed", type=int, default=None, help="seed of small initial joint offsets")
    a = p.parse_args(argv)
    from lmpc_jax import render
    from lmpc_jax.evaluate import joint_noise

    robot, params, track, seconds, pushes = _episode(a)
    noise = joint_noise(a.seed, len(robot.joint_names))
    try:
        summary = render.render_video(
            robot, params, track, seconds, a.out, pushes, a.fps, a.width, a.height, noise
        )
    except render.RenderUnavailableError as e:
        return _unavailable("render", e)
    print(json.dumps(summary))
    return 0


def cmd_view(argv):
    p = _Parser(prog="lmpc view", description="Watch an episode in MuJoCo's viewer (desktop).")
    _episode_args(p)
    p.add_argument("--seconds", default="20", help="simulated time (s)")
    a = p.parse_args(argv)
    from lmpc_jax import render

    robot, params, track, seconds, pushes = _episode(a)
    try:
        summary = render.view(robot, params, track, seconds, pushes)
    except render.RenderUnavailableError as e:
        return _unavailable("view", e)
    print(json.dumps(summary))
    return 0


def cmd_experiment(argv):
    """lmpc experiment NAME [options]: python -m lmpc_jax.experiments.NAME from anywhere."""
    import importlib
    import pkgutil

    import lmpc_jax.experiments as pkg

    names = sorted(
        m.name
        for m in pkgutil.iter_modules(pkg.__path__)
        if m.name != "defaults" and not m.name.startswith("_")
    )
    if not argv or argv[0] in ("-h", "--help"):
        print(f"usage: lmpc experiment NAME [options]; NAME: {', '.join(names)}")
        return 0 if argv else EXIT_BAD_INPUT
    if argv[0] not in names:
        raise BadInputError(f"unknown experiment {argv[0]!r}; choose one of: {', '.join(names)}")
    mod = importlib.import_module(f"lmpc_jax.experiments.{argv[0]}")
    return mod.main(argv[1:])


COMMANDS = {
    "train": cmd_train,
    "export": cmd_export,
    "evaluate": cmd_evaluate,
    "plot": cmd_plot,
    "render": cmd_render,
    "view": cmd_view,
    "experiment": cmd_experiment,
}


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
