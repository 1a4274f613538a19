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
   magnitude reached without a fall is the threshold of that cell. Written as a Markdown
   and JSON table and a heat map PNG under `out` (default results/push_recovery_<robot>).

Forces are world-frame forces on the torso (N), durations in s, phases in [0, 1) of the
gait cycle (0: the left leg touches down).
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import sys
import time

import numpy as np

#: direction name -> unit force (fx, fy)
DIRECTIONS = {"+x": (1.0, 0.0), "-x": (-1.0, 0.0), "+y": (0.0, 1.0), "-y": (0.0, -1.0)}


@dataclasses.dataclass(frozen=True)
class PushRecoveryConfig:
    """Push tests of the paper and a push sweep (force x duration x gait phase)."""

    robot: str = "rabbit"
    """robot: rabbit or digit"""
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
    """increasing force magnitudes tried in each cell (N); None: the robot's default grid"""
    durations: tuple[float, ...] | None = None
    """push durations (s); None: the robot's default (0.05, 0.1, 0.25, 0.5 s for Rabbit;
    0.1, 0.2, 0.3 s for Digit, the paper's range)"""
    phases: int | None = None
    """push start phases per cell row, equally spaced over one gait cycle; None: the
    robot's default (8 for Rabbit, 4 for Digit)"""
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
        from lmpc_jax.scenario import MAX_PUSH_N

        get_robot(self.robot)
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


def load_policy_or_seed(robot_name: str, path: str | None = None):
    """(robot, params, label): the policy file, policies/<robot>_slopes.json by default, or
    the robot's seed when no path is given and that file does not exist."""
    from lmpc_jax import policy
    from lmpc_jax.policy_file import load_policy
    from lmpc_jax.robots import get_robot

    robot = get_robot(robot_name)
    if path is None:
        default = os.path.join("policies", f"{robot.name}_slopes.json")
        if not os.path.exists(default):
            return robot, policy.seed_params(robot), "seed (no trained policy file)"
        path = default
    pol = load_policy(path)
    if pol.robot != robot.name:
        raise ValueError(f"policy {path!r} is for robot {pol.robot!r}, not {robot.name!r}")
    return robot, pol.params, path


def is_planar(robot) -> bool:
    return "roll" not in " ".join(robot.obs_names)


def default_directions(robot) -> tuple[str, ...]:
    return ("+x", "-x") if is_planar(robot) else ("+x", "-x", "+y", "-y")


def default_durations(robot) -> tuple[float, ...]:
    """Push durations (s) of the sweep: the paper's 0.1-0.3 s for Digit, wider for Rabbit."""
    return (0.1, 0.2, 0.3) if robot.name == "digit" else (0.05, 0.1, 0.25, 0.5)


def default_phases(robot) -> int:
    """Gait phases per sweep row (Digit's walks cost more: 4)."""
    return 4 if robot.name == "digit" else 8


def default_forces(robot) -> tuple[float, ...]:
    """Force magnitudes (N) tried in each cell: a coarse grid up to about 10 body weights
    per second of push for Rabbit (32 kg) and Digit (48 kg)."""
    if robot.name == "digit":
        return (20, 40, 60, 80, 100, 120, 150, 200, 250, 300, 400, 500, 650, 800)
    return (5, 10, 20, 30, 40, 60, 80, 100, 130, 160, 200, 250, 300, 400, 500, 650, 800, 1000)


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
    """The paper's push tests for `robot` (Sec. V-B)."""
    if robot.name == "digit":
        tests = []
        for fx, fy, claim in (
            (-120.0, 0.0, "pitch settles within ~0.5 deg (backward push)"),
            (100.0, 0.0, "pitch settles within ~2 deg (forward push)"),
            (0.0, -40.0, "roll settles within ~0.5 deg"),
            (0.0, 40.0, "roll settles within ~0.5 deg"),
        ):
            for dur in (0.1, 0.2, 0.3):
                tests.append(
                    PushTest(f"fx{fx:+g}_fy{fy:+g}_dur{dur:g}", "0:1", 1.5, fx, fy, dur, 8.0, claim)
                )
        return tests
    slope = "0:1,7:30"
    claim = "recovers by taking back-steps (Fig. 4 left/centre)"
    return [
        PushTest("+5N_0.25s_7deg", slope, 4.0, 5.0, 0.0, 0.25, 10.0, claim),
        PushTest("-5N_0.25s_7deg", slope, 4.0, -5.0, 0.0, 0.25, 10.0, claim),
        PushTest(
            "10N_impulse_flat",
            "0:1",
            4.0,
            10.0,
            0.0,
            0.1,
            10.0,
            "recovers from ~12 deg of torso pitch (Fig. 4 right)",
        ),
        PushTest(
            "-100N_0.25s_7deg",
            slope,
            4.0,
            -100.0,
            0.0,
            0.25,
            10.0,
            "(not the paper's: a backward push large enough for back-steps)",
        ),
    ]


def _deviation(trace, base, t0: float, t1: float, key: str) -> float:
    """Largest |trace[key] - base[key]| (deg) over t0 <= t < t1 (both traces share t)."""
    n = min(len(trace["t"]), len(base["t"]))
    t = np.asarray(trace["t"][:n])
    d = np.abs(np.asarray(trace[key][:n]) - np.asarray(base[key][:n]))
    sel = (t >= t0) & (t < t1)
    return float(np.degrees(d[sel].max())) if sel.any() else float("nan")


def _rounded(v: float, nd: int = 3):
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


def run_paper_tests(robot, params, backends=("mujoco", "mjx"), log=print) -> list[dict]:
    """The paper's tests: fell, distance and extreme angles in each backend; deviations
    from the unpushed walk (CPU runtime traces)."""
    from lmpc_jax import evaluate as ev
    from lmpc_jax.deploy import Runner
    from lmpc_jax.scenario import Push

    runner = Runner(robot, params)
    tests = paper_tests(robot)
    rows = []
    baselines = {}
    for test in tests:
        key = (test.track, test.seconds)
        if key not in baselines:
            baselines[key] = runner.run(test.track, test.seconds, record=True)
        base = baselines[key]
        push = Push(test.t, test.fx, test.fy, test.dur)
        res = runner.run(test.track, test.seconds, pushes=(push,), record=True)
        end = test.t + test.dur
        row = {
            "test": test.name,
            "track": test.track,
            "push": dataclasses.asdict(push),
            "seconds": test.seconds,
            "paper": test.claim,
            "baseline_fell": bool(base.fell),
            "peak_pitch_dev_deg": _rounded(
                _deviation(res.trace, base.trace, test.t, end + 2.0, "pitch"), 3
            ),
            "peak_roll_dev_deg": _rounded(
                _deviation(res.trace, base.trace, test.t, end + 2.0, "roll"), 3
            ),
            "settled_pitch_dev_deg": _rounded(
                _deviation(res.trace, base.trace, test.seconds - 1.0, test.seconds, "pitch"), 3
            ),
            "settled_roll_dev_deg": _rounded(
                _deviation(res.trace, base.trace, test.seconds - 1.0, test.seconds, "roll"), 3
            ),
            "peak_abs_pitch_deg": round(float(res.max_abs_pitch_deg), 3),
            "step_length_before_m": _rounded(
                step_length_range(robot, base.trace, test.t - 1.0, test.t)
            ),
            "min_step_length_after_m": _rounded(
                step_length_range(robot, res.trace, test.t, end + 2.0, low=True)
            ),
            "backends": {"mujoco": res.summary()},
        }
        rows.append(row)
    if "mjx" in backends:
        from lmpc_jax.terrain import parse_track

        groups = {}
        for i, test in enumerate(tests):
            groups.setdefault(test.seconds, []).append(i)
        for seconds, idx in groups.items():
            tracks = [parse_track(tests[i].track) for i in idx]
            pushes = [(Push(tests[i].t, tests[i].fx, tests[i].fy, tests[i].dur),) for i in idx]
            batch = getattr(ev, "evaluate_mjx_batch", None)
            if batch is not None:
                outs = batch(robot, params, tracks, seconds, pushes)
            else:
                outs = [
                    ev.evaluate_mjx(robot, params, tr, seconds, p)
                    for tr, p in zip(tracks, pushes, strict=True)
                ]
            for i, out in zip(idx, outs, strict=True):
                rows[i]["backends"]["mjx"] = out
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


# -- the sweep ------------------------------------------------------------------------------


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


def sweep(robot, params, cfg: PushRecoveryConfig, simulate=None, log=print) -> dict:
    """The force x duration x phase sweep; returns {cells: [...], summary: {...}}.

    simulate(track, seconds, push) -> fell (bool) replaces the CPU runtime (for tests).
    """
    from lmpc_jax.scenario import Push

    if simulate is None:
        from lmpc_jax.deploy import Runner

        runner = Runner(robot, params)

        def simulate(track, seconds, push):
            return runner.run(track, seconds, pushes=() if push is None else (push,)).fell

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


# -- outputs --------------------------------------------------------------------------------


def _num(v) -> str:
    """A deviation (deg) for a table: '-' when undefined (the robot fell before)."""
    return "-" if v is None or not math.isfinite(v) else f"{v:.2f}"


def markdown(robot_name, label, tests, sw, command) -> str:
    lines = [f"# Push recovery ({robot_name})", "", f"Policy: `{label}`", "", f"`{command}`", ""]
    if tests:
        lines += [
            "## The paper's tests",
            "",
            "| test | push (t s, fx N, fy N, dur s) | recovered (mujoco / mjx) | peak pitch dev "
            "(deg) | settled pitch dev, last 1 s (deg) | peak roll dev (deg) | step length "
            "before / smallest after the push (m) | paper |",
            "|---|---|---|---|---|---|---|---|",
        ]
        for r in tests:
            p = r["push"]
            rec = " / ".join(("yes" if r["recovered"][be] else "**fell**") for be in r["recovered"])
            lines.append(
                f"| {r['test']} | {p['t']:g}, {p['fx']:g}, {p['fy']:g}, {p['dur']:g} | {rec} "
                f"| {_num(r['peak_pitch_dev_deg'])} | {_num(r['settled_pitch_dev_deg'])} "
                f"| {_num(r['peak_roll_dev_deg'])} | {_num(r.get('step_length_before_m'))} / "
                f"{_num(r.get('min_step_length_after_m'))} | {r['paper']} |"
            )
        lines.append("")
    if sw:
        lines += [
            "## Sweep: largest force recovered",
            "",
            f"Track `{sw['track']}`; pushes at phases {sw['phases']} of the gait cycle "
            f"(t = {sw['push_times_s']} s); recovered = no fall within {sw['settle_s']:g} s "
            f"after the push; forces tried {sw['forces_n']} N, in increasing order until the "
            f"first fall ({sw['walks']} walks, {sw['wall_s']:g} s). A value equal to the "
            "largest force tried is a lower bound (censored).",
            "",
        ]
        if sw["baseline_fell"]:
            lines += ["**The unpushed walk itself falls on this track.**", ""]
        head = (
            "| direction | largest recovered (N) | at duration (s), phase | largest impulse (N s) |"
        )
        for dur in sw["durations_s"]:
            head += f" {dur:g} s: worst / best phase (N) |"
        lines += [head, "|" + "---|" * (4 + len(sw["durations_s"]))]
        for d, s in sw["summary"].items():
            row = (
                f"| {d} | {'>= ' if s.get('censored') else ''}{s['largest_recovered_n']:g} "
                f"| {s['at_duration_s']}, {s['at_phase']} "
                f"| {s['largest_impulse_ns']:g} |"
            )
            for dur in sw["durations_s"]:
                pd = s["per_duration"].get(f"{dur:g}")
                row += f" {pd['worst_phase_n']:g} / {pd['best_phase_n']:g} |" if pd else " - |"
            lines.append(row)
        lines.append("")
    return "\n".join(lines) + "\n"


def heatmap(sw, path: str, title: str) -> str:
    """Heat map PNG: per direction, the threshold force (N) over gait phase x duration."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    dirs, durs, phases = sw["directions"], sw["durations_s"], sw["phases"]
    vmax = max([c["threshold_n"] for c in sw["cells"]] + [1.0])
    fig, axes = plt.subplots(1, len(dirs), figsize=(3.6 * len(dirs) + 1.2, 3.4), squeeze=False)
    im = None
    for ax, d in zip(axes[0], dirs, strict=True):
        grid = np.zeros((len(durs), len(phases)))
        cens = np.zeros_like(grid, bool)
        for c in sw["cells"]:
            if c["direction"] != d:
                continue
            i, j = durs.index(c["duration_s"]), phases.index(c["phase"])
            grid[i, j] = c["threshold_n"]
            cens[i, j] = c["censored"]
        im = ax.imshow(grid, origin="lower", aspect="auto", cmap="viridis", vmin=0, vmax=vmax)
        for i in range(len(durs)):
            for j in range(len(phases)):
                txt = f"{grid[i, j]:g}" + ("+" if cens[i, j] else "")
                ax.text(
                    j,
                    i,
                    txt,
                    ha="center",
                    va="center",
                    fontsize=8,
                    color="white" if grid[i, j] < 0.6 * vmax else "black",
                )
        ax.set_xticks(range(len(phases)), [f"{p:.2f}" for p in phases], rotation=45)
        ax.set_yticks(range(len(durs)), [f"{v:g}" for v in durs])
        ax.set_xlabel("gait phase at push")
        ax.set_title(f"push {d}")
    axes[0, 0].set_ylabel("push duration (s)")
    fig.colorbar(im, ax=axes[0].tolist(), label="largest force recovered (N)")
    fig.suptitle(title, fontsize=10)
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return path


def command_line(cfg: PushRecoveryConfig) -> str:
    return f"python -m experiments.push_recovery --robot {cfg.robot}"


def run(cfg: PushRecoveryConfig, log=print) -> dict:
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
    with open(out + ".json", "w") as f:
        json.dump(doc, f, indent=2)
    with open(out + ".md", "w") as f:
        f.write(markdown(robot.name, label, tests, sw, command_line(cfg)))
    files = [out + ".json", out + ".md"]
    if sw:
        files.append(heatmap(sw, out + "_heatmap.png", f"{robot.name}: {label}"))
    log("wrote " + ", ".join(files))
    return doc


def main(argv=None):
    from lmpc_jax import config_cli

    cfg = config_cli.parse(PushRecoveryConfig, argv, prog="python -m experiments.push_recovery")
    run(cfg)
    return 0


if __name__ == "__main__":
    sys.exit(main())
