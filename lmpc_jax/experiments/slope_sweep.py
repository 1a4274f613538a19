"""Slope sweep: success rate and distance walked on every slope from -20 to +20 deg.

    python -m experiments.slope_sweep --robot rabbit [--slope-step 2 --run-ups 1.0 ...]

Each slope is walked from several start positions: the track is a flat run-up of
`run_ups` metres, then `slope_length_m` of the slope (positive: incline), then flat
ground; the robot starts at x = 0. A walk succeeds when the robot does not fall for
`seconds` and its hip has passed the end of the sloped segment. Written to
results/slope_sweep_<robot>.{json,md,png} (distance in m along x, slopes in deg).
The paper (Sec. V-A) trained on +-{7, 11, 13} deg and reports -15 to +20 deg zero-shot.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import sys
import time

import numpy as np

PAPER_RANGE_DEG = (-15.0, 20.0)  #: the paper's zero-shot range
TRAINING_SLOPES_DEG = (7.0, 11.0, 13.0)  #: the paper's training set, +- each


#: default walk length (s) per robot
DEFAULT_SECONDS = {"rabbit": 20.0, "digit": 40.0}


def seconds_for(cfg) -> float:
    """The walk length of a sweep (s): cfg.seconds, or the robot's default."""
    return float(cfg.seconds) if cfg.seconds is not None else DEFAULT_SECONDS.get(cfg.robot, 20.0)


@dataclasses.dataclass(frozen=True)
class SlopeSweepConfig:
    """Walk a policy on slopes from slope_min to slope_max from several start positions."""

    robot: str = "rabbit"
    """robot: rabbit or digit"""
    policy: str | None = None
    """policy file (.json); None: policies/<robot>_slopes.json, or the seed if it is absent"""
    slope_min: float = -20.0
    """lowest slope (deg, negative: decline)"""
    slope_max: float = 20.0
    """highest slope (deg)"""
    slope_step: float = 1.0
    """step between slopes (deg)"""
    run_ups: tuple[float, ...] = (0.5, 1.5, 3.0)
    """flat run-up lengths before the slope, one walk each (m); 0: start on the slope"""
    slope_length_m: float = 5.0
    """length of the sloped segment (m, along the slope)"""
    seconds: float | None = None
    """length of each walk (s); None: the robot's own (20 s Rabbit; 40 s Digit, whose slower
    gait needs them to get past the end of the slope)"""
    backend: str = "mujoco"
    """mujoco (CPU runtime, one walk at a time) or mjx (all walks in one vmapped call)"""
    out: str | None = None
    """output path without extension; None: results/slope_sweep_<robot>"""

    def validate(self):
        from lmpc_jax.evaluate import BACKENDS, check_seconds
        from lmpc_jax.experiments.push_recovery import load_policy_or_seed
        from lmpc_jax.robots import get_robot
        from lmpc_jax.terrain import MAX_SLOPE_DEG

        get_robot(self.robot)
        if self.policy is not None:
            load_policy_or_seed(self.robot, self.policy)
        for name in ("slope_min", "slope_max"):
            v = getattr(self, name)
            if not math.isfinite(v) or abs(v) > MAX_SLOPE_DEG:
                raise ValueError(f"{name}={v!r} must be within +-{MAX_SLOPE_DEG:g} deg")
        if self.slope_min > self.slope_max:
            raise ValueError(f"slope_min={self.slope_min!r} exceeds slope_max={self.slope_max!r}")
        if not math.isfinite(self.slope_step) or self.slope_step <= 0:
            raise ValueError(f"slope_step={self.slope_step!r} must be a number > 0 deg")
        if not self.run_ups or any(not math.isfinite(r) or not 0 <= r <= 100 for r in self.run_ups):
            raise ValueError(f"run_ups={self.run_ups!r} must be numbers in [0, 100] m")
        if not math.isfinite(self.slope_length_m) or not 0 < self.slope_length_m <= 500:
            raise ValueError(f"slope_length_m={self.slope_length_m!r} must be in (0, 500] m")
        if self.seconds is not None:
            check_seconds(self.seconds)
        if self.backend not in BACKENDS:
            raise ValueError(
                f"backend {self.backend!r} is unknown; choose one of: {', '.join(BACKENDS)}"
            )

    def slopes(self) -> list[float]:
        n = int(math.floor((self.slope_max - self.slope_min) / self.slope_step + 1e-9)) + 1
        return [round(self.slope_min + k * self.slope_step, 6) for k in range(n)]


def track_spec(slope: float, run_up: float, length: float) -> str:
    """The sweep's track: run-up flat, then the slope, then flat (spec string)."""
    seg = f"{slope:g}:{length:g}"
    return f"0:{run_up:g},{seg}" if run_up > 0 else seg


def slope_end_x(slope: float, run_up: float, length: float) -> float:
    """Horizontal position of the end of the sloped segment (m)."""
    return run_up + length * math.cos(math.radians(slope))


def walk_all(robot, params, cfg: SlopeSweepConfig, jobs):
    """Metrics dict per (slope, run_up) job in the configured backend."""
    from lmpc_jax import evaluate as ev
    from lmpc_jax.terrain import parse_track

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


def markdown(robot_name, label, cfg, res, command) -> str:
    rng = res["all_succeed_range_deg"]
    lines = [
        f"# Slope sweep ({robot_name})",
        "",
        f"Policy: `{label}`. `{command}`",
        "",
        f"Track: flat run-up of {list(cfg.run_ups)} m, {cfg.slope_length_m:g} m of the slope, "
        f"then flat; {seconds_for(cfg):g} s per walk, backend {cfg.backend}. Success: no fall and "
        "past the end of the slope.",
        "",
        (
            f"Every walk succeeds from {rng[0]:g} to {rng[1]:g} deg (contiguous around 0)."
            if rng
            else "Walks fail already on flat ground."
        )
        + f" The paper reports {PAPER_RANGE_DEG[0]:g} to {PAPER_RANGE_DEG[1]:g} deg zero-shot.",
        "",
        "| slope (deg) | success rate | falls | distance mean (m) | min | max | max pitch (deg) |",
        "|---|---|---|---|---|---|---|",
    ]
    for p in res["per_slope"]:
        lines.append(
            f"| {p['slope_deg']:g} | {p['success_rate']:.2f} | {p['falls']}/{p['walks']} "
            f"| {p['distance_mean_m']:.2f} | {p['distance_min_m']:.2f} "
            f"| {p['distance_max_m']:.2f} | {p['max_abs_pitch_deg']:.1f} |"
        )
    return "\n".join(lines) + "\n"


def plot(res, path: str, title: str) -> str:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ps = res["per_slope"]
    s = np.array([p["slope_deg"] for p in ps])
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    width = 0.8 * (np.min(np.diff(s)) if len(s) > 1 else 1.0)
    a1.bar(s, [p["success_rate"] for p in ps], width=width, color="tab:green")
    a1.set_ylabel("success rate")
    a1.set_ylim(0, 1.05)
    d = np.array([p["distance_mean_m"] for p in ps])
    lo = d - np.array([p["distance_min_m"] for p in ps])
    hi = np.array([p["distance_max_m"] for p in ps]) - d
    a2.errorbar(s, d, yerr=[lo, hi], fmt="o-", ms=3, capsize=2, label="mean (min-max)")
    a2.set_ylabel("distance walked (m)")
    a2.set_xlabel("slope (deg, + incline)")
    for ax in (a1, a2):
        ax.axvspan(*PAPER_RANGE_DEG, color="tab:blue", alpha=0.07, label="paper zero-shot range")
        for t in TRAINING_SLOPES_DEG:
            for sign in (1, -1):
                ax.axvline(sign * t, color="tab:orange", lw=0.8, ls="--")
        ax.grid(alpha=0.3)
    a2.plot([], [], color="tab:orange", ls="--", lw=0.8, label="paper training slopes")
    a2.legend(fontsize=8)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def command_line(cfg: SlopeSweepConfig) -> str:
    return f"python -m experiments.slope_sweep --robot {cfg.robot}"


def run(cfg: SlopeSweepConfig, log=print) -> dict:
    from lmpc_jax.experiments.push_recovery import load_policy_or_seed

    robot, params, label = load_policy_or_seed(cfg.robot, cfg.policy)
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
        "config": {**dataclasses.asdict(cfg), "seconds": seconds_for(cfg)},
        **res,
    }
    with open(out + ".json", "w") as f:
        json.dump(doc, f, indent=2)
    with open(out + ".md", "w") as f:
        f.write(markdown(robot.name, label, cfg, res, command_line(cfg)))
    png = plot(res, out + ".png", f"{robot.name}: {label}")
    log(f"wrote {out}.json, {out}.md, {png}")
    return doc


def main(argv=None):
    from lmpc_jax import config_cli

    cfg = config_cli.parse(SlopeSweepConfig, argv, prog="python -m experiments.slope_sweep")
    run(cfg)
    return 0


if __name__ == "__main__":
    sys.exit(main())
