"""The options of the `lmpc` subcommands: one frozen dataclass each (TrainConfig is
`lmpc train`'s), read into flags by lmpc_jax.clikit; their `validate` checks what the
fields alone cannot (one-line ValueError)."""

from __future__ import annotations

import dataclasses
from typing import Literal

from lmpc_jax import clikit


@dataclasses.dataclass(frozen=True, kw_only=True)
class _Episode:
    policy: str = clikit.positional(metavar="POLICY")
    """exported policy (.json), or a shipped policy's name (rabbit_slopes, digit_slopes, ...)"""
    track: str
    """'slope_deg:length_m[:roll_deg],...' segments from x = 0 (positive slopes rise in +x,
    roll > 0: +y side higher), 'stairs:n:rise_m:run_m', 'rough:length_m:amplitude_m:seed';
    flat before and after; |slope| <= 35 deg"""
    push: tuple[str, ...] = clikit.repeated()
    """'t=2.0,fx=10,fy=0,dur=0.25': a world-frame force (N) on the torso from time t (s)
    for dur seconds; t must be before the episode's end (a push that never acts is
    refused)"""
    start_x: float = 0.0
    """where the robot starts (m along x from the track's beginning; negative: on the flat
    before it, at most 20 m; at most the track's end)"""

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
        if seconds < 1.0 or pushes:  # the checks that need the robot's time steps
            robot, model = _robot_and_model(self.policy)
            if seconds < 1.0:  # fewer than one control step? (every robot's is < 1 s)
                check_control_steps(robot, model, seconds)
            check_pushes_act(robot, model, pushes, seconds)

    def episode(self):
        """(track, seconds, pushes) of the specs (their errors are bad input)."""
        from lmpc_jax.evaluate import check_seconds
        from lmpc_jax.terrain import parse_track
        from lmpc_jax.world.pushes import parse_push

        pushes = tuple(parse_push(s) for s in self.push)
        track = parse_track(self.track)
        if self.start_x != 0.0:
            track = track.starting_at(self.start_x)
        return track, check_seconds(self.seconds), pushes


@dataclasses.dataclass(frozen=True, kw_only=True)
class Evaluate(_Episode):
    """Run a policy on a track and print its metrics; with --episodes N, N episodes in
    seeded worlds, batched, and their statistics (lmpc_jax.stats)."""

    track: str | None = None
    """'slope_deg:length_m[:roll_deg],...' segments from x = 0 (positive slopes rise in +x,
    roll > 0: +y side higher), 'stairs:n:rise_m:run_m', 'rough:length_m:amplitude_m:seed';
    flat before and after; |slope| <= 35 deg; give exactly one of --track and --tracks"""
    tracks: str | None = None
    """'random:SLOPE_MAX_DEG:SEG_MIN_M:SEG_MAX_M' (with --episodes): each episode its own
    track, a 1 m flat run-up then slopes uniform in +-SLOPE_MAX deg, lengths uniform in
    [SEG_MIN, SEG_MAX] m"""
    seconds: float
    """simulated time (s)"""
    backend: Literal["mujoco", "mjx"] = "mujoco"
    """mujoco (MuJoCo C, numpy controller) or mjx (MuJoCo XLA, jitted)"""
    controller: Literal["numpy", "c"] = "numpy"
    """with --backend mujoco, one episode: numpy (the Python controller) or c (the
    generated C controller, compiled with the system cc, in the loop)"""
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
    terrain: Literal["patches", "geometry"] = "patches"
    """with --episodes: how the robot touches the ground: patches (a support plane under
    each foot) or geometry (the track's real pieces as boxes, every body colliding)"""

    def validate(self):
        if self.terrain != "patches" and self.episodes is None:
            raise ValueError(
                f"--terrain {self.terrain} needs --episodes N (--episodes 1 for one walk)"
            )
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
        if self.controller == "c" and self.backend != "mujoco":
            raise ValueError(f"--controller c needs --backend mujoco, got {self.backend!r}")
        if self.controller == "c" and self.episodes is not None:
            raise ValueError("--controller c runs one episode: drop --episodes")

    def episode(self):
        """(track or stats.RandomTracks, seconds, pushes) of the specs."""
        if self.tracks is None:
            return super().episode()
        from lmpc_jax.evaluate import check_seconds
        from lmpc_jax.stats import parse_random_tracks
        from lmpc_jax.world.pushes import parse_push

        pushes = tuple(parse_push(s) for s in self.push)
        if self.start_x != 0.0:
            raise ValueError(f"--start-x {self.start_x:g} needs --track (not --tracks)")
        return parse_random_tracks(self.tracks), check_seconds(self.seconds), pushes


@dataclasses.dataclass(frozen=True, kw_only=True)
class Render(_Episode):
    """Render an episode (CPU runtime) to MP4 or GIF."""

    seconds: float = 10.0
    """simulated time (s)"""
    out: str
    """video file: .mp4 or .gif, in a folder that exists (not a folder); it appears only
    when complete (an interrupted render leaves no partial file)"""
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
    """a training run folder (with checkpoints/), a policy .json, or a shipped policy's name"""
    format: Literal["json", "c"] = "json"
    """json: policies/<name>.json (+ .npz); c: a C99 header and source in the folder --out"""
    out: str | None = None
    """json: the .json file to write ('.json' added if missing; its .npz twin beside it;
    not a folder, not ending in '/', not a file it exports from), c: the folder of
    lmpc_controller.h and .c; either way missing parent folders are made (None:
    policies/<name>.json or policies/<name>_c)"""
    name: str | None = None
    """policy name (None: the run folder's name, or the policy's)"""

    def validate(self):
        if self.name is not None:
            from lmpc_jax.policy_file import safe_name

            if safe_name(self.name) != self.name:
                raise ValueError(
                    f"--name {self.name[:60]!r} is not allowed; give 1-100 letters, digits, "
                    "'.', '_' or '-', not starting or ending with '.' or '_' (it names the "
                    f"policy and its default file; e.g. {safe_name(self.name)!r})"
                )
        if self.out is not None:
            check_export_out(self.out, self.format, self.default_name())

    def default_name(self) -> str:
        """The file name the policy most likely gets (for suggestions in messages)."""
        import os

        from lmpc_jax.policy_file import safe_name

        base = os.path.basename(os.path.normpath(self.run_dir or "policy"))
        return safe_name(self.name or os.path.splitext(base)[0])


@dataclasses.dataclass(frozen=True, kw_only=True)
class Plot:
    """Training curves of a run (PNG)."""

    run_dir: str = clikit.positional(metavar="RUN_DIR")
    """a training run folder"""
    out: str | None = None
    """the .png file to write (not a folder, not ending in '/'; in a folder that exists;
    None: RUN_DIR/curves.png)"""

    def validate(self):
        if self.out is not None:
            from lmpc_jax.plots import check_out

            check_out(self.out)


@dataclasses.dataclass(frozen=True, kw_only=True)
class Experiment:
    """Run an experiment, python -m lmpc_jax.experiments.NAME, from anywhere."""

    name: str = clikit.positional(metavar="NAME")
    """the experiment"""
    args: tuple[str, ...] = clikit.remainder(metavar="OPTIONS")
    """the experiment's own options (`lmpc experiment NAME --help` lists them)"""


def json_out_path(out: str) -> str:
    """The .json file `lmpc export --out OUT` writes ('.json' added if missing)."""
    return out if out.endswith(".json") else out + ".json"


def check_export_out(out: str, fmt: str, name: str = "policy") -> None:
    """ValueError (one line naming --out, the path and what is allowed) unless `lmpc
    export --format FMT --out OUT` can write there; creates nothing (missing parent
    folders are made when it writes, as `lmpc train --export` does). json: a file (and
    its .npz twin), not a folder nor under a file; c: a folder, not under a file."""
    import os

    from lmpc_jax import safeio

    if fmt != "c":
        path = json_out_path(out)
        for p in (out, path, path[: -len(".json")] + ".npz"):
            safeio.check_output_path(p, "--out", f"{name}.json")
            safeio.check_writable_file(p, "--out")
        return
    from lmpc_jax.codegen.emit_c import HEADER_NAME, SOURCE_NAME

    if not out.strip():
        raise ValueError(f"--out is empty; give the folder for the C files (e.g. {name}_c)")
    if os.path.exists(out) and not os.path.isdir(out):
        raise ValueError(
            f"--out {out!r} is a file; --format c writes a folder ({HEADER_NAME} and "
            f"{SOURCE_NAME}): give a folder path (e.g. {name}_c)"
        )
    parent = safeio.first_existing_parent(os.path.normpath(out))
    if not os.path.isdir(parent):  # (as the user spells it; check_writable_folder's is absolute)
        raise ValueError(f"--out {out!r}: {parent!r} is a file, not a folder")
    safeio.check_writable_folder(out, "--out")
    if os.path.isdir(out):
        for file in (HEADER_NAME, SOURCE_NAME):
            safeio.check_writable_file(os.path.join(out, file), "--out")


def _robot_and_model(policy_path: str):
    """The policy file's robot and its MuJoCo model (read once for the checks below)."""
    from lmpc_jax.policy_file import load_policy, robot_of

    robot = robot_of(load_policy(policy_path))
    return robot, robot.load_model()


def check_pushes_act(robot, model, pushes, seconds: float) -> None:
    """ValueError (one line) for a push under which no physics step of `robot` (`model`'s
    time step) starts (a push acts on the substeps that start within [t, t + dur), before
    the episode's end), or a sideways-only push on a planar robot: it would never act."""
    import math

    from lmpc_jax.robots.base import is_planar_model

    dt = float(model.opt.timestep)
    planar = is_planar_model(model)
    for p in pushes:
        if p.fx == 0.0 and planar:
            raise ValueError(
                f"--push t={p.t:g},fx=0,fy={p.fy:g}: {robot.name} is planar (it moves in the "
                "x-z plane only), so a sideways force (fy) never acts on it; give fx=N, nonzero"
            )
        first = math.ceil(p.t / dt - 1e-9) * dt  # the first substep starting at or after t
        if not (first < p.t + p.dur - 1e-12 and first < seconds - 1e-12):
            raise ValueError(
                f"--push t={p.t:g},dur={p.dur:g}: no physics step of {robot.name} (one every "
                f"{dt:g} s) starts within it before the episode's end, so it would never act; "
                f"give dur >= {dt:g} s and t at least {dt:g} s before --seconds {seconds:g}"
            )


def check_control_steps(robot, model, seconds: float) -> None:
    """ValueError (one line) if `seconds` is shorter than one control step of `robot`
    (`model`'s time steps; the episode would not run at all)."""
    dt = robot.control_dt(model)
    if seconds < dt:
        raise ValueError(
            f"--seconds {seconds:g} is shorter than one control step of {robot.name} "
            f"({dt:g} s); give at least {dt:g}"
        )
