"""Push recovery: the paper's push tests, and a sweep of force x duration x gait phase.

    python -m experiments.push_recovery --robot rabbit [--durations 0.1 0.25 --phases 4 ...]

1. The paper's tests (Sec. V-B), in both backends (the CPU runtime and MJX): Rabbit, +-5 N
   for 0.25 s on a 7 deg incline and a 10 N impulse on flat ground; Digit, longitudinal
   -120 N and +100 N and lateral -40 N and +40 N at t = 1.5 s for 0.1, 0.2 and 0.3 s. Each
   test reports whether the robot fell, the largest torso pitch / roll deviation from the
   same walk without the push, and the deviation left in the last second (settling).
2. Beyond them (CPU runtime only, where a walk costs a fraction of a second): for every
   direction (+x, -x; and +y, -y for a 3D robot), push duration and gait phase at the
   push (start time within one gait cycle after `warmup_s`), the force magnitude is raised
   along `forces` until the robot falls within `settle_s` after the push; the largest
   magnitude reached without a fall is the threshold of that cell.

The robot's defaults (its paper tests and the sweep's forces, durations and phases) are
its `RobotSpec.experiments` (`robots.base.ExperimentDefaults`: push_tests, push_forces_n,
push_durations_s, push_phases).

Compute and presentation: this module runs the walks and saves `<out>.json` (default
results/push_recovery_<robot>); `lmpc_jax.experiments.present.push_recovery` then draws
`<out>.md` and the heat map `<out>_heatmap.png` from that file alone. Redraw them without
simulating: `python -m experiments.present --experiments push_recovery --robots <robot>`.
The walks run in `walks_mujoco`, `walks_mjx` and `fell_mujoco` (the sweep's episodes).

Forces are world-frame forces on the torso (N), durations in s, phases in [0, 1) of the
gait cycle (0: the left leg touches down).
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import sys

import numpy as np

from lmpc_jax.experiments._common import (
    check_results_prefix,
    load_policy_or_seed,
    read_json,
    write_json,
)
from lmpc_jax.experiments._push_sweep import (  # noqa: F401  (the sweep's API, re-exported)
    DIRECTIONS,
    check_sweep_size,
    default_directions,
    default_durations,
    default_forces,
    default_phases,
    fell_mujoco,
    push_times,
    summarise,
    sweep,
    threshold,
)
from lmpc_jax.robots import ROBOTS


@dataclasses.dataclass(frozen=True)
class PushRecoveryConfig:
    """Push tests of the paper and a push sweep (force x duration x gait phase)."""

    robot: str = ROBOTS[0]
    """robot: one of lmpc_jax.robots.ROBOTS"""
    policy: str | None = None
    """policy file (.json); None: policies/<robot>_slopes.json, or the seed if it is absent"""
    paper_tests: bool = True
    """run the paper's push tests"""
    backends: tuple[str, ...] = ("mujoco", "mjx")
    """backends the paper's tests run in"""
    sweep: bool = True
    """run the force x duration x phase sweep (CPU runtime)"""
    directions: tuple[str, ...] | None = None
    """push directions among +x, -x, +y, -y; None: +-x for a planar robot, all four in 3D"""
    forces: tuple[float, ...] | None = None
    """increasing force magnitudes tried in each cell (N); None: the robot's grid
    (RobotSpec.experiments.push_forces_n)"""
    durations: tuple[float, ...] | None = None
    """push durations (s); None: the robot's (experiments.push_durations_s: 0.05, 0.1,
    0.25, 0.5 s for Rabbit; 0.1, 0.2, 0.3 s for Digit, the paper's range)"""
    phases: int | None = None
    """push start phases per cell row, equally spaced over one gait cycle; None: the
    robot's (experiments.push_phases: 8 for Rabbit, 4 for Digit)"""
    warmup_s: float = 2.0
    """walking time before the first push phase (s); pushes start at warmup + phase / f"""
    settle_s: float = 3.0
    """the robot must not fall for this long after the push ends (s)"""
    track: str = "0:1"
    """terrain of the sweep, 'slope_deg:length_m,...' (default flat)"""
    out: str | None = None
    """output path without extension; None: results/push_recovery_<robot>"""

    def validate(self):
        from lmpc_jax import terrain
        from lmpc_jax.evaluate import BACKENDS
        from lmpc_jax.robots import get_robot
        from lmpc_jax.world.pushes import MAX_PUSH_N

        check_results_prefix(self.out)
        robot = get_robot(self.robot)
        if self.policy is not None:
            load_policy_or_seed(self.robot, self.policy)
        terrain.parse_track(self.track)
        for be in self.backends:
            if be not in BACKENDS:
                raise ValueError(f"backend {be!r} is unknown; choose from: {', '.join(BACKENDS)}")
        for d in self.directions or ():
            if d not in DIRECTIONS:
                names = ", ".join(DIRECTIONS)
                raise ValueError(f"direction {d!r} is unknown; choose from: {names}")
        if self.forces is not None:
            f = list(self.forces)
            if not f or any(not math.isfinite(v) or v <= 0 or v > MAX_PUSH_N for v in f):
                raise ValueError(f"forces {self.forces!r} must be numbers in (0, {MAX_PUSH_N:g}] N")
            if f != sorted(set(f)):
                raise ValueError(f"forces {self.forces!r} must be strictly increasing")
        if self.durations is not None and (
            not self.durations
            or any(not math.isfinite(d) or not 0 < d <= 5 for d in self.durations)
        ):
            raise ValueError(f"durations {self.durations!r} must be numbers in (0, 5] s")
        if self.phases is not None and (
            not isinstance(self.phases, int) or not 1 <= self.phases <= 64
        ):
            raise ValueError(f"phases={self.phases!r} must be an integer in 1..64")
        for name in ("warmup_s", "settle_s"):
            v = getattr(self, name)
            if not math.isfinite(v) or not 0 < v <= 60:
                raise ValueError(f"{name}={v!r} must be a number in (0, 60] s")
        if self.sweep:
            check_sweep_size(robot, self)  # _common.MAX_GRID_WALKS


# -- the paper's tests ----------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class PushTest:
    """One of the paper's push tests: a push on a track, walked for `seconds`."""

    name: str
    track: str
    t: float  #: push start (s)
    fx: float  #: N
    fy: float  #: N
    dur: float  #: s
    seconds: float  #: length of the walk (s)
    claim: str  #: what the paper reports for it


def paper_tests(robot) -> list[PushTest]:
    """The paper's push tests for `robot` (Sec. V-B): its experiments.push_tests."""
    return [PushTest(**t) for t in robot.experiments.push_tests]


def deviation(trace, base, t0: float, t1: float, key: str) -> float:
    """Largest |trace[key] - base[key]| (deg) over t0 <= t < t1 (both traces share t)."""
    n = min(len(trace["t"]), len(base["t"]))
    t = np.asarray(trace["t"][:n])
    d = np.abs(np.asarray(trace[key][:n]) - np.asarray(base[key][:n]))
    sel = (t >= t0) & (t < t1)
    return float(np.degrees(d[sel].max())) if sel.any() else float("nan")


def rounded(v: float, nd: int = 3):
    """v rounded, or None when undefined (NaN: the walk ended before the window)."""
    return None if not math.isfinite(v) else round(v, nd)


def step_length_range(robot, trace, t0: float, t1: float, low: bool = True) -> float:
    """Smallest (low) or largest step-length action (m, any leg) over t0 <= t < t1 of a
    recorded walk; a negative one is a back-step. NaN when the window is empty."""
    cols = [i for i, n in enumerate(robot.act_names) if n.endswith("step_length")]
    t = np.asarray(trace["t"])
    sel = (t >= t0) & (t < t1)
    if not cols or not sel.any():
        return float("nan")
    a = np.asarray(trace["action"])[sel][:, cols]
    return float(a.min() if low else a.max())


def walks_mujoco(robot, params, jobs, record: bool = False) -> list:
    """CPU-runtime walks (`deploy.Runner`), one per (track, seconds, pushes) job; returns
    their `deploy.Result`s (with the traces when `record`)."""
    from lmpc_jax.deploy import Runner

    runner = Runner(robot, params)
    return [runner.run(tr, secs, pushes=p, record=record) for tr, secs, p in jobs]


def walks_mjx(robot, params, jobs) -> list[dict]:
    """MJX walks, one per (track, seconds, pushes) job (`evaluate.evaluate_mjx_batch`, one
    batch per walk length); returns their metrics dicts in the order of `jobs`."""
    from lmpc_jax import evaluate as ev
    from lmpc_jax.terrain import parse_track

    outs = [None] * len(jobs)
    groups = {}
    for i, (_, secs, _) in enumerate(jobs):
        groups.setdefault(secs, []).append(i)
    for secs, idx in groups.items():
        tracks = [parse_track(jobs[i][0]) for i in idx]
        pushes = [jobs[i][2] for i in idx]
        batch = getattr(ev, "evaluate_mjx_batch", None)
        if batch is not None:
            res = batch(robot, params, tracks, secs, pushes)
        else:
            res = [
                ev.evaluate_mjx(robot, params, tr, secs, p)
                for tr, p in zip(tracks, pushes, strict=True)
            ]
        for i, out in zip(idx, res, strict=True):
            outs[i] = out
    return outs


def run_paper_tests(robot, params, backends=("mujoco", "mjx"), log=print) -> list[dict]:
    """The paper's tests: fell, distance and extreme angles in each backend; deviations
    from the unpushed walk (CPU runtime traces)."""
    from lmpc_jax.world.pushes import Push

    tests = paper_tests(robot)
    pushes = [(Push(t.t, t.fx, t.fy, t.dur),) for t in tests]
    base_keys = list(dict.fromkeys((t.track, t.seconds) for t in tests))
    jobs = [(tr, secs, ()) for tr, secs in base_keys]
    jobs += [(t.track, t.seconds, p) for t, p in zip(tests, pushes, strict=True)]
    walked = walks_mujoco(robot, params, jobs, record=True)
    baselines = dict(zip(base_keys, walked[: len(base_keys)], strict=True))
    rows = []
    for test, (push,), res in zip(tests, pushes, walked[len(base_keys) :], strict=True):
        base = baselines[(test.track, test.seconds)]
        end = test.t + test.dur
        row = {
            "test": test.name,
            "track": test.track,
            "push": dataclasses.asdict(push),
            "seconds": test.seconds,
            "paper": test.claim,
            "baseline_fell": bool(base.fell),
            "peak_pitch_dev_deg": rounded(
                deviation(res.trace, base.trace, test.t, end + 2.0, "pitch"), 3
            ),
            "peak_roll_dev_deg": rounded(
                deviation(res.trace, base.trace, test.t, end + 2.0, "roll"), 3
            ),
            "settled_pitch_dev_deg": rounded(
                deviation(res.trace, base.trace, test.seconds - 1.0, test.seconds, "pitch"), 3
            ),
            "settled_roll_dev_deg": rounded(
                deviation(res.trace, base.trace, test.seconds - 1.0, test.seconds, "roll"), 3
            ),
            "peak_abs_pitch_deg": round(float(res.max_abs_pitch_deg), 3),
            "step_length_before_m": rounded(
                step_length_range(robot, base.trace, test.t - 1.0, test.t)
            ),
            "min_step_length_after_m": rounded(
                step_length_range(robot, res.trace, test.t, end + 2.0, low=True)
            ),
            "backends": {"mujoco": res.summary()},
        }
        rows.append(row)
    if "mjx" in backends:
        mjx_jobs = [(t.track, t.seconds, p) for t, p in zip(tests, pushes, strict=True)]
        for row, out in zip(rows, walks_mjx(robot, params, mjx_jobs), strict=True):
            row["backends"]["mjx"] = out
    for row in rows:
        row["recovered"] = {be: not r["fell"] for be, r in row["backends"].items()}
        log(
            json.dumps(
                {
                    k: row[k]
                    for k in ("test", "recovered", "peak_pitch_dev_deg", "settled_pitch_dev_deg")
                }
            )
        )
    return rows


def command_line(cfg: PushRecoveryConfig) -> str:
    return f"python -m experiments.push_recovery --robot {cfg.robot}"


def run(cfg: PushRecoveryConfig, log=print) -> dict:
    """Run the tests and the sweep, save `<out>.json`, then draw `<out>.md` and the heat
    map from it (`present.push_recovery.write`). Returns the saved document."""
    from lmpc_jax.experiments.present import push_recovery as present

    robot, params, label = load_policy_or_seed(cfg.robot, cfg.policy)
    out = cfg.out or os.path.join("results", f"push_recovery_{robot.name}")
    os.makedirs(os.path.dirname(os.path.abspath(out)), exist_ok=True)
    log(f"push recovery of {robot.name} with {label}")
    tests = run_paper_tests(robot, params, cfg.backends, log) if cfg.paper_tests else []
    sw = sweep(robot, params, cfg, log=log) if cfg.sweep else None
    doc = {
        "robot": robot.name,
        "policy": label,
        "command": command_line(cfg),
        "config": dataclasses.asdict(cfg),
        "paper_tests": tests,
        "sweep": sw,
    }
    write_json(out + ".json", doc, indent=2)
    files = [out + ".json", *present.write(read_json(out + ".json"), out)]
    log("wrote " + ", ".join(files))
    return doc


def main(argv=None):
    from lmpc_jax import config_cli

    cfg = config_cli.parse(PushRecoveryConfig, argv, prog="python -m experiments.push_recovery")
    run(cfg)
    return 0


if __name__ == "__main__":
    sys.exit(main())
