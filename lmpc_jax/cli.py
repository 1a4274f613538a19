"""`lmpc`: train, export, evaluate, plot, render and view walking policies; run experiments.

Each command's options are the fields of a frozen dataclass below (TrainConfig for `lmpc
train`), read by lmpc_jax.clikit: `lmpc COMMAND --help` lists them with their types,
defaults and docs. Values may start with '-' (`--track -10:10`, `--seed -1`).

    lmpc train rabbit --iterations 60 --ars.n-directions 16 --run-dir runs/my_rabbit
    lmpc evaluate POLICY.json --track "0:2,13:4,0:3,-13:4,0:3" --seconds 20 --json
    lmpc export runs/my_rabbit --format c --out build/rabbit_c

Errors end with one line on stderr, never a traceback, and one exit code scheme:
  0    done
  1    internal error (a bug: LMPC_DEBUG=1 shows the traceback)
  2    bad input: malformed specs, out-of-range numbers, missing, invalid or unwritable
       files and folders, unknown robots, a run folder in use by another training
  3    the environment lacks something: an optional dependency (matplotlib, Pillow,
       imageio-ffmpeg), a display or OpenGL, a working C compiler, disk space
  130  interrupted (Ctrl-C; while lmpc train or an experiment trains also SIGTERM, as a
       scheduler sends: the checkpoints kept, --resume goes on; for lmpc render too, its
       partial video removed)
"""

from __future__ import annotations

import difflib
import json
import os
import sys

from lmpc_jax import clikit, config_cli, safeio
from lmpc_jax.commands import (  # noqa: F401  (the subcommands' configs)
    Evaluate,
    Experiment,
    Export,
    Plot,
    Render,
    View,
    _Episode,
    check_control_steps,
)

EXIT_BAD_INPUT = 2


class BadInputError(Exception):
    pass


#: half the span of ground under a standing robot's feet that a level start needs (m)
START_SPAN_M = 0.3
#: a start on one plane this much steeper than the controller's slope_start (deg) is
#: calibrated as a slope (`DigitController.slope_start`): no note
SLOPE_START_MARGIN_DEG = 1.0


def start_not_level(robot, track) -> str | None:
    """A one-line note when the policy's controller calibrates its sensors on a level start
    (`level_start`) but the ground under the start (the robot at x = 0, +-START_SPAN_M) is
    not level: the calibration would read the slope as sensor bias. None otherwise, and
    for a start on one plane steeper than the controller's slope_start by
    SLOPE_START_MARGIN_DEG, which it calibrates as a slope."""
    import numpy as np

    from lmpc_jax import terrain

    if getattr(robot.controller, "level_start", 0.0) == 0.0:
        return None
    bp = terrain.breakpoints(track)
    xs = np.linspace(-START_SPAN_M, START_SPAN_M, 25)
    rise = float(np.ptp(terrain.height(bp, xs)))
    slopes, rolls = terrain.slope_at(bp, xs), terrain.roll_at(bp, xs)
    slope = float(np.degrees(np.max(np.abs(slopes))))
    roll = float(np.degrees(np.max(np.abs(rolls))))
    if rise <= 1e-3 and roll <= 0.1:
        return None
    c = robot.controller
    if getattr(c, "calibrates_slope_starts", False):  # a uniform slope well beyond
        uniform = np.ptp(slopes) < 1e-9 and np.ptp(rolls) < 1e-9  # slope_start: a slope
        if uniform and max(slope, roll) >= np.degrees(c.slope_start) + SLOPE_START_MARGIN_DEG:
            return None
    return (
        f"note: this policy calibrates its IMU on a level start (controller.level_start), "
        f"but the start (x = {track.start_x:g} m) is not level (slope up to {slope:.3g} deg, "
        f"cross-slope up to {roll:.3g} deg, {100 * rise:.3g} cm of rise within "
        f"+-{START_SPAN_M:g} m): it reads that as sensor bias; start on a flat or set "
        "controller.level_start 0 in the policy file"
    )


def rolls_ignored(robot, track) -> str | None:
    """A one-line note when a planar robot (no free joint: it moves in the x-z plane) is
    given a track with cross-slopes, which cannot act on it. None otherwise."""
    from lmpc_jax.robots.base import is_planar_model

    if not any(r != 0.0 for r in getattr(track, "rolls", ())):
        return None
    if not is_planar_model(robot.load_model()):
        return None
    peak = max(abs(r) for r in track.rolls)
    return (
        f"note: {robot.name} is planar (it moves in the x-z plane only), so this track's "
        f"cross-slopes (roll up to {peak:g} deg) do not act on it: it walks the centreline"
    )


def lateral_pushes_ignored(robot, pushes) -> str | None:
    """A one-line note when a planar robot is given pushes with a sideways part (fy),
    which cannot act on it (their fx does). None otherwise."""
    from lmpc_jax.robots.base import is_planar_model

    sideways = [p for p in pushes if p.fy != 0.0]
    if not sideways or not is_planar_model(robot.load_model()):
        return None
    return (
        f"note: {robot.name} is planar (it moves in the x-z plane only), so the sideways "
        f"force of {len(sideways)} push(es) (fy up to {max(abs(p.fy) for p in sideways):g} N) "
        "does not act on it: only fx pushes it"
    )


def run_evaluate(cfg: Evaluate):
    from lmpc_jax.evaluate import evaluate
    from lmpc_jax.policy_file import load_policy, robot_of

    track, seconds, pushes = cfg.episode()
    pol = load_policy(cfg.policy)
    robot = robot_of(pol)
    notes = [lateral_pushes_ignored(robot, pushes)]
    if cfg.track is not None:
        notes += [rolls_ignored(robot, track), start_not_level(robot, track)]
    for note in notes:
        if note is not None:
            print(note, file=sys.stderr)
    if cfg.episodes is None:
        from lmpc_jax.codegen.runtime import NoCompilerError

        try:
            result = evaluate(
                robot, pol.params, track, seconds, cfg.backend, pushes, cfg.seed, cfg.controller
            )
        except NoCompilerError as e:  # no (working) C compiler: exit 3
            raise safeio.EnvironmentUnavailableError(f"--controller c: {e}") from None
    else:
        from lmpc_jax.stats import evaluate_many

        where = {"random_tracks": track} if cfg.tracks is not None else {"track": track}
        seed = 0 if cfg.seed is None else cfg.seed
        result = evaluate_many(
            robot,
            pol.params,
            cfg.episodes,
            seed,
            seconds,
            pushes=pushes,
            backend=cfg.backend,
            randomize=cfg.randomize,
            terrain_mode=cfg.terrain,
            **where,
        )
    if cfg.json:
        print(json.dumps(result))
    else:
        for k, v in result.items():
            print(f"{k:>20}: {v}")
    return 0


def run_export(cfg: Export):
    from lmpc_jax import policy_file

    source = cfg.run_dir
    if not os.path.isdir(source) and (
        source.endswith(".json") or policy_file.resolve_policy_path(source) != source
    ):  # a policy file, or the name of a shipped one
        pol = policy_file.load_policy(source)
        robot, params = policy_file.robot_of(pol), pol.params
        name = cfg.name or pol.name or os.path.splitext(os.path.basename(source))[0]
        meta, what = {**pol.meta, "exported_from": source}, source
        json_in = policy_file.resolve_policy_path(source)
        inputs = {json_in: "the policy file", json_in[: -len(".json")] + ".npz": "the .npz twin"}
    else:
        robot, params, step = _restore_run(source)
        name = cfg.name or os.path.basename(os.path.normpath(source))
        meta, what = {"iterations": int(step), "run_dir": source}, f"iteration {step} of {source}"
        inputs = {os.path.join(source, "config.json"): "the run config"}
    # the name never picks where files go: '../../evil' or '/abs' stay inside policies/
    file_name = policy_file.safe_name(name)
    # an --out the user gave was checked (Export.validate): it can be written, its missing
    # folders are made when writing (as the default policies/ is). It is never a file the
    # export reads (_check_not_input). Write errors name --out and its path, not a
    # temporary file.
    option = "--out" if cfg.out is not None else "default --out"
    if cfg.format == "c":
        from lmpc_jax import codegen_c

        out = cfg.out if cfg.out is not None else os.path.join("policies", f"{file_name}_c")
        with safeio.writing(option, out):
            header, src = codegen_c.write(out, robot, params, name=name)
        print(f"exported {what} as C99 to {header} and {src}")
        return 0
    out = cfg.out if cfg.out is not None else os.path.join("policies", f"{file_name}.json")
    _check_not_input(option, out, inputs, source, file_name)
    with safeio.writing(option, out):
        path, npz = policy_file.save_policy(out, robot, params, name=name, meta=meta)
    print(f"exported {what} to {path} and {npz}")
    return 0


def _check_not_input(option: str, out: str, inputs: dict, source: str, name: str) -> None:
    """BadInputError (one line) when the .json or .npz that `lmpc export --out OUT` writes
    is one of the files it reads (`inputs`, path: what it is: the policy pair, or the
    run's config.json): the export would replace its own source."""
    from lmpc_jax.commands import json_out_path

    path = json_out_path(out)
    for written in (path, path[: -len(".json")] + ".npz"):
        for read, what in inputs.items():
            try:
                same = os.path.samefile(written, read)
            except OSError:  # one of them does not exist (or cannot be looked at)
                same = False
            if same:
                raise BadInputError(
                    f"{option} {out!r} would overwrite {read!r}, {what} of {source!r} being "
                    f"exported; give another --out (e.g. {name}_copy.json)"
                )


def _restore_run(run_dir):
    """(robot, numpy params, iteration) of a training run's latest readable checkpoint."""
    import jax
    import numpy as np

    from lmpc_jax import checkpoint, safeio
    from lmpc_jax.robots import get_robot
    from lmpc_jax.train import seed_state_template

    if os.path.exists(run_dir) and not os.path.isdir(run_dir):
        raise BadInputError(
            f"run folder {run_dir!r} is a file, not a folder (a policy to re-export ends in .json)"
        )
    if not os.path.isdir(run_dir):
        raise BadInputError(f"run folder {run_dir!r} does not exist")
    cfg_path = os.path.join(run_dir, "config.json")
    if not os.path.exists(cfg_path):
        raise BadInputError(f"{run_dir!r} is not a training run (no config.json)")
    run_cfg = safeio.read_json(cfg_path, "run config", BadInputError)
    if not isinstance(run_cfg, dict):
        raise BadInputError(f"run config {cfg_path!r} is not a JSON object")
    robot = get_robot(run_cfg.get("robot", "rabbit"))
    ars_cfg = run_cfg.get("ars") if isinstance(run_cfg.get("ars"), dict) else {}
    template = seed_state_template(robot, ars_cfg.get("optimizer", "sgd"))
    try:
        state, step = checkpoint.restore(
            os.path.join(run_dir, "checkpoints"), template, log=lambda m: print(m, file=sys.stderr)
        )
    except checkpoint.CheckpointMismatchError as e:
        raise BadInputError(f"{e} (robot {robot.name}, from {cfg_path})") from None
    if state is None:
        raise BadInputError(f"{run_dir!r} has no readable checkpoint")
    return robot, jax.tree_util.tree_map(np.asarray, state.params), step


def run_train(cfg):
    from lmpc_jax.train import train

    train(cfg)  # its closing summary ends with "policy exported to PATH"
    return 0


def _train_default(values):
    """`lmpc train ROBOT` starts from ROBOT's recipe (rabbit's for `lmpc train --help`)."""
    from lmpc_jax.experiments import defaults

    return defaults.train_config(values.get(("robot",), "rabbit"))


def run_plot(cfg: Plot):
    from lmpc_jax.plots import plot_run

    print(f"wrote {plot_run(cfg.run_dir, cfg.out)}")
    return 0


def _unavailable(cmd, e):
    """A missing display, OpenGL or encoder: one line, exit 3 (the environment)."""
    from lmpc_jax.safeio import EXIT_ENVIRONMENT

    print(f"lmpc {cmd}: error: {str(e).splitlines()[0]}", file=sys.stderr)
    return EXIT_ENVIRONMENT


def _loaded(cfg: _Episode):
    from lmpc_jax.policy_file import load_policy, robot_of

    track, seconds, pushes = cfg.episode()
    pol = load_policy(cfg.policy)
    return robot_of(pol), pol.params, track, seconds, pushes


def run_render(cfg: Render):
    from lmpc_jax import render
    from lmpc_jax.evaluate import joint_noise

    robot, params, track, seconds, pushes = _loaded(cfg)
    noise = joint_noise(cfg.seed, len(robot.joint_names))
    try:
        summary = render.render_video(
            robot, params, track, seconds, cfg.out, pushes, cfg.fps, cfg.width, cfg.height, noise
        )
    except render.RenderUnavailableError as e:
        return _unavailable("render", e)
    print(json.dumps(summary))
    return 0


def run_view(cfg: View):
    from lmpc_jax import render

    robot, params, track, seconds, pushes = _loaded(cfg)
    try:
        summary = render.view(robot, params, track, seconds, pushes)
    except render.RenderUnavailableError as e:
        return _unavailable("view", e)
    print(json.dumps(summary))
    return 0


def experiment_names() -> tuple[str, ...]:
    """The modules of lmpc_jax.experiments that `lmpc experiment NAME` runs."""
    import pkgutil

    import lmpc_jax.experiments as pkg

    names = (m.name for m in pkgutil.iter_modules(pkg.__path__))
    return tuple(sorted(n for n in names if n != "defaults" and not n.startswith("_")))


def run_experiment(cfg: Experiment):
    import importlib

    from lmpc_jax import config_cli

    module = importlib.import_module(f"lmpc_jax.experiments.{cfg.name}")
    with config_cli.prog_as(f"lmpc experiment {cfg.name}"):  # (its usage and errors)
        return module.main(list(cfg.args))


# name: (config class, None for TrainConfig; what runs it)
COMMANDS = {
    "train": (None, run_train),
    "export": (Export, run_export),
    "evaluate": (Evaluate, run_evaluate),
    "plot": (Plot, run_plot),
    "render": (Render, run_render),
    "view": (View, run_view),
    "experiment": (Experiment, run_experiment),
}


def command(name: str):
    """(clikit.Command, default) of `lmpc NAME`."""
    if name == "train":
        from lmpc_jax.robots import ROBOTS
        from lmpc_jax.train import TrainConfig

        robot = {"positional": True, "required": True, "choices": ROBOTS, "metavar": "ROBOT"}
        note = (
            "Unset options keep ROBOT's recipe (lmpc_jax.experiments.defaults); the defaults "
            "shown are ROBOT's (rabbit's when no ROBOT is given)."
        )
        cmd = clikit.Command(TrainConfig, "lmpc train", meta={"robot": robot}, epilog=note)
        return cmd, _train_default
    if name == "experiment":
        meta = {"name": {"choices": experiment_names()}}
        return clikit.Command(Experiment, "lmpc experiment", meta=meta), None
    return clikit.Command(COMMANDS[name][0], f"lmpc {name}"), None


def overview() -> str:
    """`lmpc --help`: what it is, every command's usage line, and the notes."""
    head, _, rest = __doc__.strip().partition("\n\n")
    usages = [f"  {command(name)[0].usage()}" for name in COMMANDS]
    return "\n".join([head, "", "usage:", *usages, "", rest])


def main(argv=None):
    """Run the command of `argv` (default sys.argv[1:]); its exit code (`lmpc --help`).

    argv None is the process's own command line (the `lmpc` program, `lmpc_jax.entry`):
    an interrupted command then ends the process at once after its one line
    (`safeio.end_interrupted`: Python's shutdown crashed, exit 139, when the Ctrl-C or
    SIGTERM landed while JAX compiled). Given argv (a test, another program), 130 is
    returned."""
    if argv is None:  # (a Ctrl-C in the commands' imports is raised once they are done)
        safeio.interrupts_after_imports()
    code = _main(argv)
    if argv is None and code == safeio.EXIT_INTERRUPTED:
        safeio.end_interrupted()
    return code


def _main(argv):
    # before the commands' imports: a Ctrl-C landing in JAX's garbage-collector callback
    # while they run was dropped (a traceback, then the whole command ran on)
    safeio.keep_interrupts()
    argv = sys.argv[1:] if argv is None else list(argv)
    if not argv or argv[0] in ("-h", "--help"):
        print(overview())
        return 0 if argv else EXIT_BAD_INPUT
    name, rest = argv[0], argv[1:]
    if name not in COMMANDS:
        close = difflib.get_close_matches(name, list(COMMANDS), n=1)
        hint = f"did you mean {close[0]!r}? " if close else ""
        print(
            f"lmpc: error: unknown command {name!r}; {hint}choose one of: {', '.join(COMMANDS)}",
            file=sys.stderr,
        )
        return EXIT_BAD_INPUT
    prog = f"lmpc {name}"
    try:
        cmd, default = command(name)
        return COMMANDS[name][1](cmd.parse(rest, default))
    except SystemExit as e:  # --help (0) and bad options (2)
        if e.code is None or isinstance(e.code, int):
            return e.code or 0
        raise
    except KeyboardInterrupt:
        return config_cli.interrupted(prog)
    except Exception as e:  # noqa: BLE001 (one line, whatever it is; LMPC_DEBUG=1: raise)
        if safeio.from_interrupt(e):  # e.g. a Ctrl-C while MuJoCo's extension initialised
            return config_cli.interrupted(prog)
        if isinstance(e, (*config_cli.bad_input_types(), BadInputError)):
            if isinstance(e, OSError) and safeio.exit_code(e) != EXIT_BAD_INPUT:
                return _failed(prog, e)  # e.g. a full disk: the machine's, not the input's
            return config_cli.fail(prog, e)
        if os.environ.get("LMPC_DEBUG", "").strip() not in ("", "0"):
            raise
        return _failed(prog, e)


def _failed(prog: str, e: BaseException) -> int:
    """One line on stderr and the exit code of the scheme in `lmpc --help`."""
    code = safeio.exit_code(e)
    msg = safeio.one_line(e)
    if code == safeio.EXIT_INTERNAL:
        msg = f"internal error ({type(e).__name__}: {msg}); LMPC_DEBUG=1 shows the traceback"
    print(f"{prog}: error: {msg}", file=sys.stderr)
    return code


if __name__ == "__main__":
    sys.exit(main())
