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
       imageio-ffmpeg), a display or OpenGL, disk space
  130  interrupted (Ctrl-C)
"""

from __future__ import annotations

import dataclasses
import difflib
import json
import os
import sys
from typing import Literal

from lmpc_jax import clikit, config_cli, safeio

EXIT_BAD_INPUT = 2


class BadInputError(Exception):
    pass


@dataclasses.dataclass(frozen=True, kw_only=True)
class _Episode:
    policy: str = clikit.positional(metavar="POLICY")
    """exported policy (.json)"""
    track: str
    """'slope_deg:length_m,...' segments from x = 0 (positive slopes rise in +x), flat
    before and after; |slope| <= 35 deg"""
    push: tuple[str, ...] = clikit.repeated()
    """'t=2.0,fx=10,fy=0,dur=0.25': a world-frame force (N) on the torso from time t (s)
    for dur seconds; t must be before the episode's end (a push that never acts is
    refused)"""

    def validate(self):
        _, seconds, pushes = self.episode()
        seed = getattr(self, "seed", None)
        if seed is not None and seed < 0:
            raise ValueError(f"--seed {seed} must be an integer >= 0 (or None: no offsets)")
        for p in pushes:
            if p.t >= seconds:
                raise ValueError(
                    f"--push t={p.t:g} starts at or after the episode's end (--seconds "
                    f"{seconds:g}): it would never act"
                )
        if seconds < 1.0:  # fewer than one control step? (every robot's is < 1 s)
            check_control_steps(self.policy, seconds)

    def episode(self):
        """(track, seconds, pushes) of the specs (their errors are bad input)."""
        from lmpc_jax.evaluate import check_seconds
        from lmpc_jax.terrain import parse_track
        from lmpc_jax.world.pushes import parse_push

        pushes = tuple(parse_push(s) for s in self.push)
        return parse_track(self.track), check_seconds(self.seconds), pushes


@dataclasses.dataclass(frozen=True, kw_only=True)
class Evaluate(_Episode):
    """Run a policy on a track and print its metrics; with --episodes N, N episodes in
    seeded worlds, batched, and their statistics (lmpc_jax.stats)."""

    track: str | None = None
    """'slope_deg:length_m,...' segments from x = 0 (positive slopes rise in +x), flat
    before and after; |slope| <= 35 deg; give exactly one of --track and --tracks"""
    tracks: str | None = None
    """'random:SLOPE_MAX_DEG:SEG_MIN_M:SEG_MAX_M' (with --episodes): each episode its own
    track, a 1 m flat run-up then slopes uniform in +-SLOPE_MAX deg, lengths uniform in
    [SEG_MIN, SEG_MAX] m"""
    seconds: float
    """simulated time (s)"""
    backend: Literal["mujoco", "mjx"] = "mujoco"
    """mujoco (MuJoCo C, numpy controller) or mjx (MuJoCo XLA, jitted)"""
    seed: int | None = None
    """seed of small initial joint offsets (None: none); with --episodes, of every
    episode's world (None: 0)"""
    episodes: int | None = None
    """run N episodes (1..100000), episode i in its own world seeded by (seed, i), and
    print their statistics: success rate (no fall) with its Wilson 95 % interval, mean
    distance, falls (None: one run)"""
    randomize: str | None = None
    """with --episodes: randomised worlds, a preset (none, moderate, hard) or a JSON file
    of ranges (lmpc_jax.world.randomize), each episode its own draw"""
    json: bool = False
    """print one JSON object"""

    def validate(self):
        if self.track is None and self.tracks is None:
            raise ValueError(
                "missing required option --track (or --tracks random:... with --episodes)"
            )
        if self.track is not None and self.tracks is not None:
            raise ValueError("--track and --tracks are mutually exclusive; give one of them")
        super().validate()
        if self.tracks is not None and self.episodes is None:
            raise ValueError(f"--tracks {self.tracks!r} needs --episodes N")
        if self.randomize is not None:
            if self.episodes is None:
                raise ValueError(f"--randomize {self.randomize!r} needs --episodes N")
            from lmpc_jax.world.randomize import load

            load(self.randomize)
        if self.episodes is not None:
            from lmpc_jax.stats import check_episodes

            check_episodes(self.episodes)

    def episode(self):
        """(track or stats.RandomTracks, seconds, pushes) of the specs."""
        if self.tracks is None:
            return super().episode()
        from lmpc_jax.evaluate import check_seconds
        from lmpc_jax.stats import parse_random_tracks
        from lmpc_jax.world.pushes import parse_push

        pushes = tuple(parse_push(s) for s in self.push)
        return parse_random_tracks(self.tracks), check_seconds(self.seconds), pushes


@dataclasses.dataclass(frozen=True, kw_only=True)
class Render(_Episode):
    """Render an episode (CPU runtime) to MP4 or GIF."""

    seconds: float = 10.0
    """simulated time (s)"""
    out: str
    """video file: .mp4 or .gif"""
    fps: float = 25.0
    """frames per second"""
    width: int = 640
    """pixels"""
    height: int = 360
    """pixels"""
    seed: int | None = None
    """seed of small initial joint offsets (None: none)"""


@dataclasses.dataclass(frozen=True, kw_only=True)
class View(_Episode):
    """Watch an episode in MuJoCo's viewer (desktop)."""

    seconds: float = 20.0
    """simulated time (s)"""


@dataclasses.dataclass(frozen=True, kw_only=True)
class Export:
    """Export a run's newest checkpoint (or re-export a policy .json) as JSON or C99."""

    run_dir: str = clikit.positional(metavar="RUN_DIR")
    """a training run folder (with checkpoints/) or a policy .json"""
    format: Literal["json", "c"] = "json"
    """json: policies/<name>.json (+ .npz); c: a C99 header and source in the folder --out"""
    out: str | None = None
    """output path (json; None: policies/<name>.json) or folder (c; None: policies/<name>_c)"""
    name: str | None = None
    """policy name (None: the run folder's name, or the policy's)"""


@dataclasses.dataclass(frozen=True, kw_only=True)
class Plot:
    """Training curves of a run (PNG)."""

    run_dir: str = clikit.positional(metavar="RUN_DIR")
    """a training run folder"""
    out: str | None = None
    """PNG path (None: RUN_DIR/curves.png)"""


@dataclasses.dataclass(frozen=True, kw_only=True)
class Experiment:
    """Run an experiment, python -m lmpc_jax.experiments.NAME, from anywhere."""

    name: str = clikit.positional(metavar="NAME")
    """the experiment"""
    args: tuple[str, ...] = clikit.remainder(metavar="OPTIONS")
    """the experiment's own options (`lmpc experiment NAME --help` lists them)"""


def check_control_steps(policy_path: str, seconds: float) -> None:
    """ValueError (one line) if `seconds` is shorter than one control step of the policy's
    robot (the episode would not run at all)."""
    from lmpc_jax.policy_file import load_policy, robot_of

    robot = robot_of(load_policy(policy_path))
    dt = robot.control_dt(robot.load_model())
    if seconds < dt:
        raise ValueError(
            f"--seconds {seconds:g} is shorter than one control step of {robot.name} "
            f"({dt:g} s); give at least {dt:g}"
        )


def run_evaluate(cfg: Evaluate):
    from lmpc_jax.evaluate import evaluate
    from lmpc_jax.policy_file import load_policy, robot_of

    track, seconds, pushes = cfg.episode()
    pol = load_policy(cfg.policy)
    robot = robot_of(pol)
    if cfg.episodes is None:
        result = evaluate(robot, pol.params, track, seconds, cfg.backend, pushes, cfg.seed)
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
    if source.endswith(".json") and not os.path.isdir(source):
        pol = policy_file.load_policy(source)
        robot, params = policy_file.robot_of(pol), pol.params
        name = cfg.name or pol.name or os.path.splitext(os.path.basename(source))[0]
        meta, what = {**pol.meta, "exported_from": source}, source
    else:
        robot, params, step = _restore_run(source)
        name = cfg.name or os.path.basename(os.path.normpath(source))
        meta, what = {"iterations": int(step), "run_dir": source}, f"iteration {step} of {source}"
    # the name never picks where files go: '../../evil' or '/abs' stay inside policies/
    file_name = policy_file.safe_name(name)
    if cfg.format == "c":
        from lmpc_jax import codegen_c

        out = cfg.out or os.path.join("policies", f"{file_name}_c")
        header, src = codegen_c.write(out, robot, params, name=name)
        print(f"exported {what} as C99 to {header} and {src}")
        return 0
    out = cfg.out or os.path.join("policies", f"{file_name}.json")
    path, npz = policy_file.save_policy(out, robot, params, name=name, meta=meta)
    print(f"exported {what} to {path} and {npz}")
    return 0


def _restore_run(run_dir):
    """(robot, numpy params, iteration) of a training run's latest readable checkpoint."""
    import jax
    import numpy as np

    from lmpc_jax import checkpoint, safeio
    from lmpc_jax.robots import get_robot
    from lmpc_jax.train import seed_state_template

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

    return importlib.import_module(f"lmpc_jax.experiments.{cfg.name}").main(list(cfg.args))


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
        print(f"{prog}: interrupted", file=sys.stderr)
        return 130
    except (*config_cli.bad_input_types(), BadInputError) as e:
        if isinstance(e, OSError) and safeio.exit_code(e) != EXIT_BAD_INPUT:
            return _failed(prog, e)  # e.g. a full disk: the machine's, not the input's
        return config_cli.fail(prog, e)
    except Exception as e:  # noqa: BLE001 (one line, whatever it is; LMPC_DEBUG=1: raise)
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
