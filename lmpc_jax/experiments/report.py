"""The paper's figures and claims, ours side by side: PNGs and results/README.md.

    python -m experiments.report [--robots rabbit digit] [--all] [--from-results]

Figures (CPU runtime, one walk each; the robot's policy is policies/<robot>_slopes.json):
  fig3_slopes_<robot>.png     torso pitch (and roll) and hip height against time on incline
                              and decline (paper Fig. 3: the robot's
                              `RobotSpec.experiments.report_slope_walks`)
  fig4_pushes_<robot>.png     torso pitch (and roll) response to the paper's pushes, against
                              the same walk without a push (paper Figs. 4 and 5)
  behaviours_<robot>.png      x and torso pitch against time walking forwards, backwards and
                              in place (for the behaviour policies that exist)
README.md collects the paper's claims and our figures, each with the command that produced
it: numbers of this report, and those of results/behaviours_<robot>.json,
results/push_recovery_<robot>.json and results/slope_sweep_<robot>.json when they exist.
`--all` first regenerates those (behaviours, push recovery, slope sweep) with their defaults;
a sub-experiment's failed check (the behaviours' criteria; push recovery and the slope sweep
have none) does not stop the report: it writes everything, then prints one line naming each
failure and exits 1 (`report.json`'s "failed_checks" keeps them).

Compute and presentation: this module runs the report's walks (`record_walks`) and saves
their numbers to `<out_dir>/report.json` and the recorded walks the figures show to
`<out_dir>/report_traces_<robot>.json`; `lmpc_jax.experiments.present.report` then draws
the figures and README.md from those files (and the experiments' JSON) alone.
`--from-results` skips the walks and only redraws (no simulation).
"""

from __future__ import annotations

import dataclasses
import json
import os
import sys
import time

import numpy as np

from lmpc_jax.experiments._common import is_planar, write_text
from lmpc_jax.robots import ROBOTS


@dataclasses.dataclass(frozen=True)
class ReportConfig:
    """Write the paper-style figures and the results table."""

    robots: tuple[str, ...] = ROBOTS
    """robots to report; a robot without policies/<robot>_slopes.json is listed as missing"""
    out_dir: str = "results"
    """folder of the figures, README.md and the experiments' results read back"""
    policy_dir: str = "policies"
    """folder of the policy files"""
    all: bool = False
    """first rerun the behaviours, push-recovery and slope-sweep experiments (defaults)"""
    seconds: float = 20.0
    """length of the slope walks of Fig. 3 (s)"""
    from_results: bool = False
    """only redraw the figures and README.md from the saved JSON in out_dir (no walks)"""

    def validate(self):
        from lmpc_jax.evaluate import check_seconds
        from lmpc_jax.robots import get_robot

        if not self.robots:
            raise ValueError(f"robots is empty; give at least one of {', '.join(ROBOTS)}")
        for r in self.robots:
            get_robot(r)
        check_seconds(self.seconds)
        if self.all and self.from_results:
            raise ValueError("--all reruns the experiments; --from-results runs none: pick one")
        from lmpc_jax.safeio import check_writable_folder

        check_writable_folder(self.out_dir, "--out-dir")  # a file there: one line, now


def record_walks(robot, params, jobs) -> list:
    """The report's walks: one recorded CPU-runtime walk (`deploy.Runner`) per (track,
    seconds, pushes) job; returns their `deploy.Result`s with the traces."""
    from lmpc_jax.deploy import Runner

    runner = Runner(robot, params)
    return [runner.run(tr, secs, pushes=p, record=True) for tr, secs, p in jobs]


def _saved(trace, keys) -> dict:
    """The columns `keys` of a recorded walk for the traces file (full precision: the
    figures redrawn from the file are the figures drawn from the walk, bit for bit)."""
    return {k: np.asarray(trace[k], np.float64).tolist() for k in keys}


def slope_walks(robot) -> list[tuple[str, str]]:
    """(label, track) of the Fig. 3 walks of `robot` (its experiments.report_slope_walks)."""
    return [(label, track) for label, track in robot.experiments.report_slope_walks]


def segment_speeds(trace, track: str) -> dict:
    """Mean forward speed (m/s) of the hip while over inclines, flats and declines."""
    from lmpc_jax import terrain

    bp = terrain.breakpoints(terrain.parse_track(track))
    x = np.asarray(trace["x"])
    t = np.asarray(trace["t"])
    slope = np.degrees(terrain.slope_at(bp, x))
    out = {}
    for name, sel in (
        ("incline", slope > 0.5),
        ("flat", np.abs(slope) <= 0.5),
        ("decline", slope < -0.5),
    ):
        idx = np.flatnonzero(sel)
        if idx.size > 1:
            out[name] = round(float((x[idx[-1]] - x[idx[0]]) / (t[idx[-1]] - t[idx[0]])), 3)
    return out


def slopes(robot, params, seconds: float) -> tuple[dict, list]:
    """Fig. 3: the slope walks' facts (by label) and their traces."""
    walks = slope_walks(robot)
    results = record_walks(robot, params, [(track, seconds, ()) for _, track in walks])
    facts, traces = {}, []
    for (label, track), res in zip(walks, results, strict=True):
        tr = res.trace
        t = np.asarray(tr["t"])
        pitch = np.degrees(tr["pitch"])
        z = np.asarray(tr["z"])
        g = np.asarray(tr["ground"])
        settled = t > 1.0
        facts[label] = {
            "track": track,
            "fell": bool(res.fell),
            "time_s": round(float(res.time_s), 3),
            "distance_m": round(float(res.distance_m), 3),
            "pitch_range_deg": [
                round(float(pitch[settled].min()), 2),
                round(float(pitch[settled].max()), 2),
            ],
            "roll_range_deg": [
                round(float(np.degrees(np.min(np.asarray(tr["roll"])[settled]))), 2),
                round(float(np.degrees(np.max(np.asarray(tr["roll"])[settled]))), 2),
            ],
            "hip_above_terrain_m": [round(float((z - g).min()), 3), round(float((z - g).max()), 3)],
            "speed_mps": segment_speeds(tr, track),
        }
        keys = ("t", "x", "z", "ground", "pitch", "roll")
        traces.append({"label": label, "track": track, "fell": bool(res.fell), **_saved(tr, keys)})
    return facts, traces


def matched_push(
    robot,
    params,
    target_deg: float = 12.0,
    dur: float = 0.1,
    forces=(10, 20, 40, 60, 80, 100, 130, 160, 200, 250, 300),
):
    """The smallest forward push (N, `dur` s, on flat ground at t = 4 s) whose peak torso
    pitch deviation from the unpushed walk reaches `target_deg` without a fall; else the
    recovered push of largest deviation. Returns (force, deviation deg, next_fell): whether
    the next force of `forces` made the robot fall."""
    from lmpc_jax.experiments.push_recovery import deviation
    from lmpc_jax.world.pushes import Push

    (base,) = record_walks(robot, params, [("0:1", 10.0, ())])
    best = (0.0, 0.0, False)
    for f in forces:
        (res,) = record_walks(robot, params, [("0:1", 10.0, (Push(4.0, float(f), 0.0, dur),))])
        dev = deviation(res.trace, base.trace, 4.0, 6.0 + dur, "pitch")
        if res.fell:
            return best[0], best[1], True
        best = (float(f), dev, False)
        if dev >= target_deg:
            break
    return best


def push_tests(robot, params) -> list:
    """The pushes of Figs. 4 / 5: the paper's tests, and for a robot with
    experiments.report_matched_push_deg the forward push matched to that deviation."""
    from lmpc_jax.experiments.push_recovery import PushTest, paper_tests

    tests = paper_tests(robot)
    target = robot.experiments.report_matched_push_deg
    if target is not None:
        f, dev, next_fell = matched_push(robot, params, target)
        if f > 0:
            note = "next force fell" if next_fell else ""
            name = f"{f:g}N_0.1s_flat (~{dev:.0f} deg)"
            tests = [*tests, PushTest(name, "0:1", 4.0, f, 0.0, 0.1, 10.0, note)]
    return tests


def pushes(robot, params) -> tuple[dict, dict]:
    """Figs. 4 / 5: the pushes' facts (by test name) and the traces (baselines, tests)."""
    from lmpc_jax.experiments.push_recovery import deviation, rounded
    from lmpc_jax.world.pushes import Push

    planar = is_planar(robot)
    panels = {}  # one panel per push force; its durations overlaid
    for test in push_tests(robot, params):
        panels.setdefault((test.track, test.fx, test.fy, test.t, test.seconds), []).append(test)
    ordered = [test for group in panels.values() for test in group]
    base_keys = list(dict.fromkeys((t.track, t.seconds) for t in ordered))
    jobs = [(tr, secs, ()) for tr, secs in base_keys]
    jobs += [(t.track, t.seconds, (Push(t.t, t.fx, t.fy, t.dur),)) for t in ordered]
    walked = record_walks(robot, params, jobs)
    bases = dict(zip(base_keys, walked[: len(base_keys)], strict=True))
    pushed = iter(walked[len(base_keys) :])  # in the order of `ordered`
    facts = {}
    angles = ("t", "pitch", "roll")
    traces = {
        "baselines": [
            {"track": tr, "seconds": secs, **_saved(bases[(tr, secs)].trace, angles)}
            for tr, secs in base_keys
        ],
        "tests": [],
    }
    for group in panels.values():
        first = group[0]
        angle = "roll" if (first.fy != 0 and not planar) else "pitch"
        for test in group:
            res = next(pushed)
            base = bases[(test.track, test.seconds)]
            push = Push(test.t, test.fx, test.fy, test.dur)
            facts[test.name] = {
                "fell": bool(res.fell),
                "note": test.claim if "~" in test.name else "",
                "push": dataclasses.asdict(push),
                "track": test.track,
                f"peak_{angle}_dev_deg": rounded(
                    deviation(res.trace, base.trace, test.t, test.t + test.dur + 2.0, angle), 3
                ),
                f"settled_{angle}_dev_deg": rounded(
                    deviation(res.trace, base.trace, test.seconds - 1.0, test.seconds, angle), 3
                ),
            }
            traces["tests"].append(
                {
                    "name": test.name,
                    "track": test.track,
                    "seconds": test.seconds,
                    "push": dataclasses.asdict(push),
                    "fell": bool(res.fell),
                    "angle": angle,
                    **_saved(res.trace, ("t", angle)),
                }
            )
    return facts, traces


def behaviours(robot, policy_dir: str, seconds: float = 20.0) -> tuple[dict, list]:
    """The robot's behaviour policies on flat ground: facts (by behaviour) and traces."""
    from lmpc_jax.policy_file import load_policy, robot_of

    found = []
    for name in ("slopes", "backward", "in_place"):
        p = os.path.join(policy_dir, f"{robot.name}_{name}.json")
        if os.path.exists(p):
            found.append(("forward" if name == "slopes" else name, p))
    facts, traces = {}, []
    for name, p in found:
        pol = load_policy(p)  # walked with the file's own controller constants
        (res,) = record_walks(robot_of(pol), pol.params, [("0:1", seconds, ())])
        x = np.asarray(res.trace["x"])
        facts[name] = {
            "policy": p,
            "fell": bool(res.fell),
            "distance_m": round(float(res.distance_m), 3),
            "excursion_m": round(float(np.max(np.abs(x - x[0]))), 3),
        }
        traces.append({"name": name, "policy": p, **_saved(res.trace, ("t", "x", "pitch"))})
    return facts, traces


def run_all(cfg: ReportConfig, log=print) -> list[str]:
    """Regenerate the experiments' results with their default settings. Returns the
    failed checks, one 'EXPERIMENT of ROBOT: WHAT FAILED' each (empty: all passed); only
    the behaviours experiment has a verdict (push recovery and the slope sweep measure)."""
    from lmpc_jax import behaviours as lmpc_behaviours
    from lmpc_jax.experiments import behaviours as behaviours_exp
    from lmpc_jax.experiments import push_recovery, slope_sweep
    from lmpc_jax.robots import get_robot

    failed = []
    for r in cfg.robots:
        get_robot(r)
        if not os.path.exists(os.path.join(cfg.policy_dir, f"{r}_slopes.json")):
            continue
        if r in lmpc_behaviours.TABLE:
            rows = behaviours_exp.run(
                behaviours_exp.BehavioursConfig(
                    robot=r,
                    out_dir=cfg.policy_dir,
                    results=os.path.join(cfg.out_dir, f"behaviours_{r}"),
                    ship=False,  # check the shipped files; never rewrite them
                ),
                log=log,
            )
            why = behaviours_exp.failed_checks(rows)
            if why is not None:
                failed.append(f"behaviours of {r}: {why}")
        else:
            log(f"behaviours of {r}: no settings in lmpc_jax.behaviours, skipped")
        policy = os.path.join(cfg.policy_dir, f"{r}_slopes.json")
        push_recovery.run(
            push_recovery.PushRecoveryConfig(
                robot=r, policy=policy, out=os.path.join(cfg.out_dir, f"push_recovery_{r}")
            ),
            log=log,
        )
        slope_sweep.run(
            slope_sweep.SlopeSweepConfig(
                robot=r, policy=policy, out=os.path.join(cfg.out_dir, f"slope_sweep_{r}")
            ),
            log=log,
        )
    return failed


def compute(cfg: ReportConfig, log=print) -> dict:
    """The report's walks (after the experiments, `run_all`, with cfg.all): writes
    `<out_dir>/report.json` and the traces files; returns the saved report document (with
    cfg.all, its "failed_checks": those of `run_all`)."""
    from lmpc_jax.policy_file import load_policy, robot_of
    from lmpc_jax.robots import get_robot

    t0 = time.time()
    os.makedirs(cfg.out_dir, exist_ok=True)
    failed = run_all(cfg, log) if cfg.all else None
    all_facts, missing = {}, {}
    for r in cfg.robots:
        get_robot(r)  # (an unknown robot is an error)
        path = os.path.join(cfg.policy_dir, f"{r}_slopes.json")
        if not os.path.exists(path):
            missing[r] = f"no policy file {path}"
            log(f"{r}: {missing[r]}")
            continue
        pol = load_policy(path)
        robot, params = robot_of(pol), pol.params  # the file's own controller constants
        facts = {"policy": path, "n_params": int(np.asarray(params["M"]).size)}
        facts["training_slopes_deg"] = pol.meta.get("training_slopes_deg")
        traces = {"robot": r, "command": "python -m experiments.report"}
        facts["slopes"], traces["slopes"] = slopes(robot, params, cfg.seconds)
        facts["pushes"], traces["pushes"] = pushes(robot, params)
        facts["behaviours"], traces["behaviours"] = behaviours(robot, cfg.policy_dir)
        facts["figures"] = [
            os.path.join(cfg.out_dir, f"fig3_slopes_{r}.png"),
            os.path.join(cfg.out_dir, f"fig4_pushes_{r}.png"),
        ] + ([os.path.join(cfg.out_dir, f"behaviours_{r}.png")] if facts["behaviours"] else [])
        write_text(
            os.path.join(cfg.out_dir, f"report_traces_{r}.json"),
            json.dumps(traces, separators=(",", ":")),
        )
        all_facts[r] = facts
        log(f"{r}: walked the report's walks ({time.time() - t0:.0f} s)")
    doc = {
        "command": "python -m experiments.report",
        "robots": all_facts,
        "missing": missing,
        "all": bool(cfg.all),
        "wall_s": round(time.time() - t0, 1),
    }
    if failed is not None:
        doc["failed_checks"] = failed
    write_text(os.path.join(cfg.out_dir, "report.json"), json.dumps(doc, indent=2, default=float))
    return doc


def run(cfg: ReportConfig, log=print) -> dict:
    """Compute (unless cfg.from_results) and present: the figures and README.md, drawn
    from the saved JSON only. Returns {facts, missing, readme, figures, failed_checks}:
    the experiments' failed checks of this run (`run_all`; empty without cfg.all)."""
    from lmpc_jax.experiments.present import report as present

    failed = [] if cfg.from_results else compute(cfg, log).get("failed_checks", [])
    res = present.write(cfg.out_dir, cfg.robots, log=lambda *a: None)
    log(f"wrote {res['readme']} and " + ", ".join(res["figures"]))
    return {**res, "failed_checks": failed}


def main(argv=None):
    from lmpc_jax import config_cli

    prog = "python -m experiments.report"
    cfg = config_cli.parse(ReportConfig, argv, prog=prog)
    failed = run(cfg)["failed_checks"]
    if not failed:
        return 0
    # (after every file is written: a failed check of --all's experiments is not silent)
    print(f"{config_cli._prog(prog)}: check failed: {'; '.join(failed)}", file=sys.stderr)
    return 1


if __name__ == "__main__":
    sys.exit(main())
