"""Train the Digit-like biped on inclines and declines from the seed, export, and check it.

    python -m experiments.digit_slopes [--train.iterations 30 --train.run-dir runs/digit ...]

Trains the 80-parameter policy with ARS from the seed (eqs. 1-4) on tracks of +-7, 11 and
13 deg with plateaus, 80 % of the episodes with a random push (-160..140 N longitudinal,
-70..70 N lateral, 0.1-0.3 s, `world.pushes.PushConfig`), exports the final policy
to `--train.export` (default policies/digit_nominal.json) and walks it on the acceptance
tracks in both backends, printing distance, lateral drift and torso oscillation.
"""

from __future__ import annotations

import dataclasses
import json
import math
import sys

import numpy as np

from lmpc_jax.ars import ARSConfig
from lmpc_jax.experiments._common import check_trains
from lmpc_jax.tracks import TrackConfig
from lmpc_jax.train import TrainConfig
from lmpc_jax.world.pushes import PushConfig
from lmpc_jax.world.sample import WorldConfig


@dataclasses.dataclass(frozen=True)
class DigitSlopes:
    """Configuration of the Digit slope experiment."""

    train: TrainConfig = TrainConfig(
        robot="digit",
        iterations=30,
        run_dir="runs/digit_slopes",
        export="policies/digit_nominal.json",
        lr=0.02,
        noise=0.03,
        # seeds 0-3 of this recipe were trained; 3 is shipped: the only one that walks every
        # acceptance track to 20 deg in both backends and recovers the paper's pushes in
        # MJX too (docs/digit.md, "Training")
        seed=3,
        ars=ARSConfig(
            n_directions=8,
            tracks_per_direction=3,
            episode_seconds=16.0,
            mirror_symmetric=True,
        ),
        world=WorldConfig(
            pushes=PushConfig(probability=0.8, fx_n=(-160.0, 140.0), fy_n=(-70.0, 70.0))
        ),
        tracks=TrackConfig(run_up_m=1.0, slope_length_m=(2.0, 3.0), start_range_m=(-0.5, 0.8)),
        warmup_rollouts=8,
    )
    check_seconds: float = 20.0
    """length of each acceptance walk (s)"""
    check: bool = True
    """walk the exported policy on the acceptance tracks after training"""
    backends: tuple[str, ...] = ("mujoco", "mjx")
    """backends of the acceptance walks"""

    def validate(self):
        from lmpc_jax.evaluate import BACKENDS, check_seconds

        self.train.validate()
        check_trains(self.train, "digit")
        check_seconds(self.check_seconds, "--check-seconds")
        for b in self.backends:
            if b not in BACKENDS:
                raise ValueError(f"backend {b!r} is unknown; choose from {', '.join(BACKENDS)}")


def acceptance_tracks(slopes=(7, 11, 13)):
    """Incline-plateau-decline and decline-first tracks of the paper's training slopes."""
    from lmpc_jax.experiments.acceptance import tracks_for

    return tracks_for(slopes)


def _summary(track, backend, fell, t, distance, max_y, roll, pitch, dt, settle=1.0):
    """Walk metrics; roll, pitch: per-step traces (rad) of the alive steps."""
    roll, pitch = np.asarray(roll), np.asarray(pitch)
    after = (np.arange(len(roll)) + 1) * dt > settle

    def peak(a):
        return round(math.degrees(float(np.max(np.abs(a[after])))), 2) if after.any() else None

    return {
        "track": track,
        "backend": backend,
        "fell": bool(fell),
        "time_s": round(float(t), 3),
        "distance_m": round(float(distance), 3),
        "max_abs_y_m": round(float(max_y), 3),
        "max_abs_roll_deg_after_1s": peak(roll),
        "max_abs_pitch_deg_after_1s": peak(pitch),
    }


def walk(robot, params, track: str, seconds: float, backend: str = "mujoco") -> dict:
    """Walk `seconds` on `track` from standing at x = 0: fell, time, distance, lateral drift
    (largest |y|, m) and the largest torso roll and pitch after the first second (deg)."""
    if backend == "mujoco":
        from lmpc_jax.deploy import Runner

        runner = Runner(robot, params)
        r = runner.run(track, seconds, record=True)
        tr = r.trace
        return _summary(
            track,
            backend,
            r.fell,
            r.time_s,
            r.distance_m,
            r.max_abs_y_m,
            tr["roll"],
            tr["pitch"],
            runner.dt,
        )
    return _walk_mjx(robot, params, track, seconds)


#: compiled MJX episodes, by (robot name, steps): tracks are data, so one compile serves all
_EPISODES: dict = {}
#: tracks are padded to this many segments for the MJX episodes
_PAD_SEGMENTS = 8
_PEAKS = ("steps", "distance", "max_abs_y", "max_abs_roll", "max_abs_pitch")


def _mjx_episode(robot, n, settle_steps):
    """The MJX episode of `n` control steps (jitted; params and world are its data)."""
    import jax

    from lmpc_jax.env import LmpcEnv
    from lmpc_jax.episode import mjx as episode

    key = (robot.name, n, settle_steps)
    if key not in _EPISODES:
        env = LmpcEnv.create(robot)
        fn = jax.jit(lambda p, w: episode.run(env, p, w, n, _PEAKS, settle_steps))
        _EPISODES[key] = (env, fn)
    return _EPISODES[key]


def _walk_mjx(robot, params, track, seconds, settle=1.0):
    import jax
    import jax.numpy as jnp

    from lmpc_jax import terrain

    dt = robot.control_dt(robot.load_model())
    n = int(round(seconds / dt))
    # the torso peaks count from the first step ending after `settle` s (as `_summary`)
    settle_steps = int(np.floor(settle / dt + 1e-9)) + 1
    env, episode = _mjx_episode(robot, n, settle_steps)
    trk = terrain.parse_track(track)
    world = {
        "track": terrain.breakpoints(trk, max(_PAD_SEGMENTS, len(trk.segments))),
        "joint_noise": np.zeros(env.model.nu),
    }
    world = jax.tree_util.tree_map(jnp.asarray, world)
    p = jax.tree_util.tree_map(lambda v: jnp.asarray(v, jnp.float32), params)
    out = jax.device_get(episode(p, world))
    k = int(out["steps"])

    def peak(name):
        return round(math.degrees(float(out[name])), 2) if k >= settle_steps else None

    return {
        "track": track,
        "backend": "mjx",
        "fell": bool(out["fell"]),
        "time_s": round(float(k * env.dt), 3),
        "distance_m": round(float(out["distance"]), 3),
        "max_abs_y_m": round(float(out["max_abs_y"]), 3),
        "max_abs_roll_deg_after_1s": peak("max_abs_roll"),
        "max_abs_pitch_deg_after_1s": peak("max_abs_pitch"),
    }


def run(cfg: DigitSlopes):
    from lmpc_jax.policy_file import load_policy, robot_of
    from lmpc_jax.train import train

    _, path = train(cfg.train)
    print(f"exported {path}")
    if not cfg.check:
        return []
    pol = load_policy(path)
    robot = robot_of(pol)
    rows = []
    for spec in acceptance_tracks():
        for backend in cfg.backends:
            rows.append(walk(robot, pol.params, spec, cfg.check_seconds, backend))
            print(json.dumps(rows[-1]), flush=True)
    return rows


def main(argv=None):
    from lmpc_jax import config_cli

    return config_cli.run_main(DigitSlopes, run, argv, prog="python -m experiments.digit_slopes")


if __name__ == "__main__":
    sys.exit(main())
