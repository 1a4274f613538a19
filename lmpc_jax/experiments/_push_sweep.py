"""The push sweep of `lmpc_jax.experiments.push_recovery`: force x duration x gait phase.

For every direction, push duration and gait phase at the push, the force is raised along
the grid until the robot falls within `settle_s` after the push; the largest force
recovered is the cell's threshold. The grid defaults to the robot's
(`RobotSpec.experiments`: push_forces_n, push_durations_s, push_phases); the walks run in
`fell_mujoco`.
"""

from __future__ import annotations

import math
import time
from typing import TYPE_CHECKING

from lmpc_jax.experiments._common import check_grid_walks, counted, is_planar

if TYPE_CHECKING:
    from lmpc_jax.experiments.push_recovery import PushRecoveryConfig

#: direction name -> unit force (fx, fy)
DIRECTIONS = {"+x": (1.0, 0.0), "-x": (-1.0, 0.0), "+y": (0.0, 1.0), "-y": (0.0, -1.0)}


def default_directions(robot) -> tuple[str, ...]:
    return ("+x", "-x") if is_planar(robot) else ("+x", "-x", "+y", "-y")


def default_durations(robot) -> tuple[float, ...]:
    """Push durations (s) of the sweep: the robot's experiments.push_durations_s."""
    return tuple(robot.experiments.push_durations_s)


def default_phases(robot) -> int:
    """Gait phases per sweep row: the robot's experiments.push_phases."""
    return int(robot.experiments.push_phases)


def default_forces(robot) -> tuple[float, ...]:
    """Force magnitudes (N) tried in each cell: the robot's experiments.push_forces_n."""
    return tuple(robot.experiments.push_forces_n)


def check_sweep_size(robot, cfg: PushRecoveryConfig) -> int:
    """The most walks the sweep of `cfg` runs (one unpushed walk, then every force of every
    direction x duration x phase cell when none falls); ValueError (one line) above
    `_common.MAX_GRID_WALKS`."""
    counts = (
        (len(cfg.directions or default_directions(robot)), "directions"),
        (len(cfg.durations or default_durations(robot)), "durations"),
        (cfg.phases or default_phases(robot), "phases"),
        (len(cfg.forces or default_forces(robot)), "forces"),
    )
    total = 1 + math.prod(n for n, _ in counts)
    how = "the push sweep runs up to 1 + " + " x ".join(counted(n, what) for n, what in counts)
    check_grid_walks(total, how, "--directions, --durations, --phases or --forces")
    return total


def push_times(robot, warmup_s: float, phases: int) -> list[tuple[float, float]]:
    """(phase, start time s) of the pushes: `phases` equally spaced over one gait cycle
    after `warmup_s` (the gait clock starts at phase 0 at t = 0)."""
    period = 1.0 / robot.gait.frequency
    out = []
    for k in range(phases):
        phase = k / phases
        t = math.ceil(warmup_s / period - 1e-9) * period + phase * period
        out.append((phase, round(t, 6)))
    return out


def threshold(outcomes) -> float:
    """Largest force of a cell's increasing scan recovered before the first fall
    (0 when the first one already fell). outcomes: [(force, recovered), ...] ascending."""
    best = 0.0
    for f, ok in outcomes:
        if not ok:
            break
        best = float(f)
    return best


def fell_mujoco(robot, params):
    """The sweep's walks: simulate(track, seconds, push) -> fell (bool), one CPU-runtime
    walk (`deploy.Runner`) per call; push None: no push."""
    from lmpc_jax.deploy import Runner

    runner = Runner(robot, params)

    def simulate(track, seconds, push):
        return runner.run(track, seconds, pushes=() if push is None else (push,)).fell

    return simulate


def sweep(robot, params, cfg: PushRecoveryConfig, simulate=None, log=print) -> dict:
    """The force x duration x phase sweep; returns {cells: [...], summary: {...}}.

    simulate(track, seconds, push) -> fell (bool) replaces the CPU runtime (for tests);
    None: `fell_mujoco`. The grid: cfg's directions, forces, durations and phases, or the
    robot's (`default_*`: RobotSpec.experiments).
    """
    from lmpc_jax.world.pushes import Push

    check_sweep_size(robot, cfg)  # before any walk
    if simulate is None:
        simulate = fell_mujoco(robot, params)
    directions = cfg.directions or default_directions(robot)
    forces = cfg.forces or default_forces(robot)
    durations = cfg.durations or default_durations(robot)
    phases = cfg.phases or default_phases(robot)
    times = push_times(robot, cfg.warmup_s, phases)
    base_seconds = max(t for _, t in times) + max(durations) + cfg.settle_s
    baseline_fell = simulate(cfg.track, base_seconds, None)
    cells = []
    n_runs = 0
    t0 = time.time()
    for d in directions:
        ux, uy = DIRECTIONS[d]
        for dur in durations:
            for phase, t in times:
                seconds = t + dur + cfg.settle_s
                outcomes = []
                for f in forces:
                    push = Push(t, ux * f, uy * f, dur)
                    ok = not simulate(cfg.track, seconds, push)
                    n_runs += 1
                    outcomes.append((float(f), ok))
                    if not ok:
                        break
                thr = threshold(outcomes)
                cells.append(
                    {
                        "direction": d,
                        "duration_s": dur,
                        "phase": phase,
                        "t_s": t,
                        "threshold_n": thr,
                        "impulse_ns": round(thr * dur, 4),
                        "censored": bool(outcomes[-1][1]),
                        "tried": [[f, ok] for f, ok in outcomes],
                    }
                )
        log(f"sweep {d}: done ({n_runs} walks, {time.time() - t0:.0f} s)")
    return {
        "directions": list(directions),
        "forces_n": [float(f) for f in forces],
        "durations_s": list(durations),
        "phases": [p for p, _ in times],
        "push_times_s": [t for _, t in times],
        "settle_s": cfg.settle_s,
        "track": cfg.track,
        "baseline_fell": bool(baseline_fell),
        "walks": n_runs,
        "wall_s": round(time.time() - t0, 1),
        "cells": cells,
        "summary": summarise(cells, directions, durations),
    }


def summarise(cells, directions, durations) -> dict:
    """Per direction: the largest force recovered (any duration, phase), and per duration
    the worst and best phase."""
    out = {}
    for d in directions:
        mine = [c for c in cells if c["direction"] == d]
        per_dur = {}
        for dur in durations:
            thr = [c["threshold_n"] for c in mine if c["duration_s"] == dur]
            if thr:
                per_dur[f"{dur:g}"] = {"worst_phase_n": min(thr), "best_phase_n": max(thr)}
        best = max(mine, key=lambda c: c["threshold_n"]) if mine else None
        out[d] = {
            "largest_recovered_n": best["threshold_n"] if best else 0.0,
            "censored": bool(best["censored"]) if best else False,
            "at_duration_s": best["duration_s"] if best else None,
            "at_phase": best["phase"] if best else None,
            "largest_impulse_ns": max((c["impulse_ns"] for c in mine), default=0.0),
            "per_duration": per_dur,
        }
    return out
