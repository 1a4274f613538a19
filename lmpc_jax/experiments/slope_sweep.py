"""Slope sweep: success rate and distance walked on every slope from -20 to +20 deg.

    python -m experiments.slope_sweep --robot rabbit [--slope-step 2 --run-ups 1.0 ...]

Each slope is walked from several start positions: the track is a flat run-up of
`run_ups` metres, then `slope_length_m` of the slope (positive: incline), then flat
ground; the robot starts at x = 0. A walk succeeds when the robot does not fall for
`seconds` and its hip has passed the end of the sloped segment. Written to
results/slope_sweep_<robot>.{json,md,png} (distance in m along x, slopes in deg).
The paper (Sec. V-A) trained on +-{7, 11, 13} deg and reports -15 to +20 deg zero-shot.

A setting left unset (None) is the robot's (`RobotSpec.experiments`: slope_range_deg,
slope_run_ups_m, slope_length_m, slope_sweep_seconds; Digit walks 40 s, Rabbit 20 s).

Compute and presentation: this module runs the walks (`walk_all`) and saves `<out>.json`;
`lmpc_jax.experiments.present.slope_sweep` then draws `<out>.md` and `<out>.png` from that
file alone. Redraw them without simulating:
`python -m experiments.present --experiments slope_sweep --robots <robot>`.
"""

from __future__ import annotations

import dataclasses
import math
import os
import sys
import time

import numpy as np

from lmpc_jax.experiments._common import (
    check_results_prefix,
    load_policy_or_seed,
    read_json,
    write_json,
)
from lmpc_jax.robots import ROBOTS

#: most slopes of a sweep ((slope_max - slope_min) / slope_step + 1; the default is 41)
MAX_SLOPES = 1000
#: most run-ups (walks per slope)
MAX_RUN_UPS = 100
#: most walks of a sweep (slopes x run-ups; the default is 123)
MAX_WALKS = 10_000


def seconds_for(cfg) -> float:
    """The walk length of a sweep (s): cfg.seconds, or the robot's default."""
    return float(cfg.resolved().seconds)


@dataclasses.dataclass(frozen=True)
class SlopeSweepConfig:
    """Walk a policy on slopes from slope_min to slope_max from several start positions."""

    robot: str = ROBOTS[0]
    """robot: one of lmpc_jax.robots.ROBOTS"""
    policy: str | None = None
    """policy file (.json); None: policies/<robot>_slopes.json, or the seed if it is absent"""
    slope_min: float | None = None
    """lowest slope (deg, negative: decline); None: the robot's (-20)"""
    slope_max: float | None = None
    """highest slope (deg); None: the robot's (20)"""
    slope_step: float | None = None
    """step between slopes (deg; at most 1000 slopes); None: the robot's (1)"""
    run_ups: tuple[float, ...] | None = None
    """flat run-up lengths before the slope, one walk each (m: 0, or 0.01..100; at most 100
    of them, and 10000 walks in all); 0: start on the slope; None: the robot's (0.5, 1.5,
    3 m)"""
    slope_length_m: float | None = None
    """length of the sloped segment (m, along the slope, 0.01..500); None: the robot's
    (5 m)"""
    seconds: float | None = None
    """length of each walk (s); None: the robot's own (20 s Rabbit; 40 s Digit, whose slower
    gait needs them to get past the end of the slope)"""
    backend: str = "mujoco"
    """mujoco (CPU runtime, one walk at a time) or mjx (all walks in one vmapped call)"""
    terrain: str = "patches"
    """patches (a support plane under each foot) or geometry (the track's real pieces as
    boxes, every body colliding: lmpc_jax.world.terrain_window; the walks are batched)"""
    out: str | None = None
    """output path without extension; None: results/slope_sweep_<robot>"""

    def resolved(self) -> SlopeSweepConfig:
        """This config with every unset (None) setting the robot's
        (`RobotSpec.experiments`)."""
        from lmpc_jax.robots import get_robot

        ex = get_robot(self.robot).experiments
        lo, hi, step = ex.slope_range_deg
        own = {
            "slope_min": float(lo),
            "slope_max": float(hi),
            "slope_step": float(step),
            "run_ups": tuple(ex.slope_run_ups_m),
            "slope_length_m": float(ex.slope_length_m),
            "seconds": float(ex.slope_sweep_seconds),
        }
        return dataclasses.replace(
            self, **{k: v for k, v in own.items() if getattr(self, k) is None}
        )

    def validate(self):
        from lmpc_jax.evaluate import BACKENDS, check_seconds
        from lmpc_jax.terrain import MAX_SLOPE_DEG, MIN_SEGMENT_M

        check_results_prefix(self.out)
        c = self.resolved()  # also checks the robot's name
        if c.policy is not None:
            load_policy_or_seed(c.robot, c.policy)
        for name in ("slope_min", "slope_max"):
            v = getattr(c, name)
            if not math.isfinite(v) or abs(v) > MAX_SLOPE_DEG:
                raise ValueError(f"{name}={v!r} must be within +-{MAX_SLOPE_DEG:g} deg")
        if c.slope_min > c.slope_max:
            raise ValueError(f"slope_min={c.slope_min!r} exceeds slope_max={c.slope_max!r}")
        if not math.isfinite(c.slope_step) or c.slope_step <= 0:
            raise ValueError(f"slope_step={c.slope_step!r} must be a number > 0 deg")
        n = n_slopes(c.slope_min, c.slope_max, c.slope_step)
        if n > MAX_SLOPES:
            raise ValueError(
                f"slope_step={c.slope_step!r} makes {n:.3g} slopes from {c.slope_min:g} to "
                f"{c.slope_max:g} deg; at most {MAX_SLOPES} are allowed (a step of at least "
                f"{(c.slope_max - c.slope_min) / (MAX_SLOPES - 1):.4g} deg)"
            )
        if not c.run_ups or len(c.run_ups) > MAX_RUN_UPS:
            raise ValueError(
                f"run_ups has {len(c.run_ups or ())} values; give 1..{MAX_RUN_UPS} of them"
            )
        for r in c.run_ups:
            if not (r == 0 or MIN_SEGMENT_M <= r <= 100):  # (nan, inf: not in the range)
                raise ValueError(
                    f"run_ups: {r!r} m is not allowed; use 0 (start on the slope) or "
                    f"{MIN_SEGMENT_M:g}..100 m"
                )
        if n * len(c.run_ups) > MAX_WALKS:
            raise ValueError(
                f"{n:.0f} slopes x {len(c.run_ups)} run-ups is {n * len(c.run_ups):.0f} walks; "
                f"at most {MAX_WALKS} are allowed (a larger slope_step or fewer run_ups)"
            )
        L = c.slope_length_m
        if not (math.isfinite(L) and MIN_SEGMENT_M <= L <= 500):
            raise ValueError(f"slope_length_m={L!r} is not allowed; use {MIN_SEGMENT_M:g}..500 m")
        check_seconds(c.seconds)
        if c.terrain not in ("patches", "geometry"):
            raise ValueError(f"terrain {c.terrain!r} is not allowed; use patches or geometry")
        if c.backend not in BACKENDS:
            raise ValueError(
                f"backend {c.backend!r} is unknown; choose one of: {', '.join(BACKENDS)}"
            )

    def slopes(self) -> list[float]:
        """The slopes walked (deg), slope_min to slope_max by slope_step."""
        if None in (self.slope_min, self.slope_max, self.slope_step):
            return self.resolved().slopes()
        n = n_slopes(self.slope_min, self.slope_max, self.slope_step)
        if n > MAX_SLOPES:  # (validate() says so in one line)
            raise ValueError(f"slope_step={self.slope_step!r}: more than {MAX_SLOPES} slopes")
        return [round(self.slope_min + k * self.slope_step, 6) for k in range(int(n))]


def n_slopes(lo: float, hi: float, step: float) -> float:
    """How many slopes lo, lo + step, ... up to hi are (a float: inf or huge for a tiny
    step, which is counted before any list is made)."""
    k = (hi - lo) / step + 1e-9
    return float(math.floor(k) + 1) if math.isfinite(k) else math.inf


def track_spec(slope: float, run_up: float, length: float) -> str:
    """The sweep's track: run-up flat, then the slope, then flat (spec string)."""
    seg = f"{slope:g}:{length:g}"
    return f"0:{run_up:g},{seg}" if run_up > 0 else seg


def slope_end_x(slope: float, run_up: float, length: float) -> float:
    """Horizontal position of the end of the sloped segment (m)."""
    return run_up + length * math.cos(math.radians(slope))


def walk_all(robot, params, cfg: SlopeSweepConfig, jobs):
    """The sweep's walks: a metrics dict per (slope, run_up) job in the configured backend
    (MJX: `evaluate.evaluate_mjx_batch`, all walks at once; mujoco: `deploy.Runner`)."""
    cfg = cfg.resolved()
    from lmpc_jax import evaluate as ev
    from lmpc_jax.terrain import parse_track

    if cfg.terrain == "geometry":
        from lmpc_jax.experiments.acceptance import _walks_c, _walks_mjx

        tracks = [parse_track(track_spec(s, r, cfg.slope_length_m)) for s, r in jobs]
        walks = _walks_mjx if cfg.backend == "mjx" else _walks_c
        return walks(robot, params, tracks, seconds_for(cfg), "geometry")
    if cfg.backend == "mjx":
        tracks = [parse_track(track_spec(s, r, cfg.slope_length_m)) for s, r in jobs]
        batch = getattr(ev, "evaluate_mjx_batch", None)
        if batch is not None:
            return batch(robot, params, tracks, seconds_for(cfg))
        return [ev.evaluate_mjx(robot, params, t, seconds_for(cfg)) for t in tracks]
    from lmpc_jax.deploy import Runner

    runner = Runner(robot, params)
    secs = seconds_for(cfg)
    return [runner.run(track_spec(s, r, cfg.slope_length_m), secs).summary() for s, r in jobs]


def sweep(robot, params, cfg: SlopeSweepConfig, log=print) -> dict:
    """Walk every (slope, run-up) of `cfg` (unset settings: the robot's); returns the walks,
    the per-slope summary and the range where every walk succeeds."""
    cfg = cfg.resolved()
    t0 = time.time()
    slopes = cfg.slopes()
    jobs = [(s, r) for s in slopes for r in cfg.run_ups]
    results = walk_all(robot, params, cfg, jobs)
    walks = []
    for (s, r), m in zip(jobs, results, strict=True):
        end = slope_end_x(s, r, cfg.slope_length_m)
        ok = (not m["fell"]) and m["distance_m"] >= end
        walks.append(
            {
                "slope_deg": s,
                "run_up_m": r,
                "track": track_spec(s, r, cfg.slope_length_m),
                "fell": bool(m["fell"]),
                "time_s": m["time_s"],
                "distance_m": m["distance_m"],
                "slope_end_m": round(end, 4),
                "success": bool(ok),
                "max_abs_pitch_deg": m["max_abs_pitch_deg"],
            }
        )
    per_slope = []
    for s in slopes:
        mine = [w for w in walks if w["slope_deg"] == s]
        d = np.array([w["distance_m"] for w in mine])
        per_slope.append(
            {
                "slope_deg": s,
                "walks": len(mine),
                "success_rate": round(float(np.mean([w["success"] for w in mine])), 4),
                "falls": int(sum(w["fell"] for w in mine)),
                "distance_mean_m": round(float(d.mean()), 4),
                "distance_min_m": round(float(d.min()), 4),
                "distance_max_m": round(float(d.max()), 4),
                "max_abs_pitch_deg": round(max(w["max_abs_pitch_deg"] for w in mine), 3),
            }
        )
    full = [p["slope_deg"] for p in per_slope if p["success_rate"] == 1.0]
    log(f"slope sweep: {len(walks)} walks in {time.time() - t0:.0f} s")
    return {
        "walks": walks,
        "per_slope": per_slope,
        "all_succeed_range_deg": contiguous_range(per_slope),
        "slopes_all_succeed": full,
        "wall_s": round(time.time() - t0, 1),
    }


def contiguous_range(per_slope) -> list[float] | None:
    """The widest run of consecutive slopes around 0 where every walk succeeded."""
    slopes = [p["slope_deg"] for p in per_slope]
    ok = [p["success_rate"] == 1.0 for p in per_slope]
    if not slopes:
        return None
    i0 = int(np.argmin(np.abs(np.asarray(slopes))))
    if not ok[i0]:
        return None
    lo = hi = i0
    while lo > 0 and ok[lo - 1]:
        lo -= 1
    while hi < len(ok) - 1 and ok[hi + 1]:
        hi += 1
    return [slopes[lo], slopes[hi]]


def command_line(cfg: SlopeSweepConfig) -> str:
    extra = "" if cfg.terrain == "patches" else f" --terrain {cfg.terrain}"
    return f"python -m experiments.slope_sweep --robot {cfg.robot}{extra}"


def run(cfg: SlopeSweepConfig, log=print) -> dict:
    """Walk the sweep, save `<out>.json`, then draw `<out>.md` and `<out>.png` from it
    (`present.slope_sweep.write`). Returns the saved document."""
    from lmpc_jax.experiments.present import slope_sweep as present

    robot, params, label = load_policy_or_seed(cfg.robot, cfg.policy)
    cfg = cfg.resolved()
    out = cfg.out or os.path.join("results", f"slope_sweep_{robot.name}")
    os.makedirs(os.path.dirname(os.path.abspath(out)), exist_ok=True)
    log(
        f"slope sweep of {robot.name} with {label}: {len(cfg.slopes())} slopes x "
        f"{len(cfg.run_ups)} starts"
    )
    res = sweep(robot, params, cfg, log)
    doc = {
        "robot": robot.name,
        "policy": label,
        "command": command_line(cfg),
        "config": dataclasses.asdict(cfg),
        **res,
    }
    write_json(out + ".json", doc, indent=2)
    files = present.write(read_json(out + ".json"), out)
    log(f"wrote {out}.json, " + ", ".join(files))
    return doc


def main(argv=None):
    from lmpc_jax import config_cli

    cfg = config_cli.parse(SlopeSweepConfig, argv, prog="python -m experiments.slope_sweep")
    run(cfg)
    return 0


if __name__ == "__main__":
    sys.exit(main())
