"""The paper's figures and claims, ours side by side: PNGs and results/README.md.

    python -m experiments.report [--robots rabbit digit] [--all]

Figures (CPU runtime, one walk each; the robot's policy is policies/<robot>_slopes.json):
  fig3_slopes_<robot>.png     torso pitch (and roll) and hip height against time on incline
                              and decline (paper Fig. 3: Rabbit on 11 deg, Digit on 15 deg)
  fig4_pushes_<robot>.png     torso pitch (and roll) response to the paper's pushes, against
                              the same walk without a push (paper Figs. 4 and 5)
  behaviours_<robot>.png      x and torso pitch against time walking forwards, backwards and
                              in place (for the behaviour policies that exist)
README.md collects the paper's claims and our figures, each with the command that produced
it: numbers of this report, and those of results/behaviours_<robot>.json,
results/push_recovery_<robot>.json and results/slope_sweep_<robot>.json when they exist.
`--all` first regenerates those (behaviours, push recovery, slope sweep) with their defaults.
"""

from __future__ import annotations

import dataclasses
import json
import os
import sys
import time

import numpy as np

RABBIT_TRACK_11 = "0:1,11:3,0:2,-11:3,0:3"  #: the paper's Fig. 3 left: incline, plateau, decline


@dataclasses.dataclass(frozen=True)
class ReportConfig:
    """Write the paper-style figures and the results table."""

    robots: tuple[str, ...] = ("rabbit", "digit")
    """robots to report; a robot without policies/<robot>_slopes.json is listed as missing"""
    out_dir: str = "results"
    """folder of the figures, README.md and the experiments' results read back"""
    policy_dir: str = "policies"
    """folder of the policy files"""
    all: bool = False
    """first rerun the behaviours, push-recovery and slope-sweep experiments (defaults)"""
    seconds: float = 20.0
    """length of the slope walks of Fig. 3 (s)"""

    def validate(self):
        from lmpc_jax.evaluate import check_seconds
        from lmpc_jax.robots import get_robot

        if not self.robots:
            raise ValueError("robots is empty; give at least one of rabbit, digit")
        for r in self.robots:
            get_robot(r)
        check_seconds(self.seconds)


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def slope_walks(robot) -> list[tuple[str, str]]:
    """(label, track) of the Fig. 3 walks of `robot`."""
    if robot.name == "digit":
        return [("15 deg incline", "0:1,15:4,0:10"), ("15 deg decline", "0:1,-15:4,0:10")]
    return [("11 deg incline, plateau, decline", RABBIT_TRACK_11)]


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


def _shade(ax, trace, track):
    from lmpc_jax import terrain

    bp = terrain.breakpoints(terrain.parse_track(track))
    t = np.asarray(trace["t"])
    s = np.degrees(terrain.slope_at(bp, np.asarray(trace["x"])))
    for sign, colour in ((1, "tab:red"), (-1, "tab:blue")):
        on = sign * s > 0.5
        ax.fill_between(
            t, 0, 1, where=on, color=colour, alpha=0.08, transform=ax.get_xaxis_transform(), lw=0
        )


def fig_slopes(robot, params, cfg: ReportConfig, path: str) -> dict:
    """Fig. 3: torso angles and hip height against time on the slope walks."""
    from lmpc_jax.deploy import Runner

    plt = _plt()
    runner = Runner(robot, params)
    walks = slope_walks(robot)
    planar = robot.name == "rabbit"
    fig, axes = plt.subplots(
        2, len(walks), figsize=(6.5 * len(walks), 5.5), squeeze=False, sharex="col"
    )
    facts = {}
    for j, (label, track) in enumerate(walks):
        res = runner.run(track, cfg.seconds, record=True)
        tr = res.trace
        t = np.asarray(tr["t"])
        pitch = np.degrees(tr["pitch"])
        ax = axes[0, j]
        ax.plot(t, pitch, label="torso pitch")
        if not planar:
            ax.plot(t, np.degrees(tr["roll"]), label="torso roll")
        ax.set_ylabel("angle (deg)")
        ax.set_title(f"{robot.name}: {label}" + (" - FELL" if res.fell else ""))
        ax.legend(fontsize=8)
        _shade(ax, tr, track)
        ax = axes[1, j]
        z = np.asarray(tr["z"])
        g = np.asarray(tr["ground"])
        ax.plot(t, z, label="hip height z")
        ax.plot(t, g, color="0.4", lw=0.8, label="terrain under the hip")
        ax.plot(t, z - g, label="hip above terrain")
        ax.set_ylabel("height (m)")
        ax.set_xlabel("time (s)")
        ax.legend(fontsize=8)
        _shade(ax, tr, track)
        for a in axes[:, j]:
            a.grid(alpha=0.3)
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
    fig.suptitle("Fig. 3 (ours): red = incline, blue = decline under the hip", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return facts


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
    from lmpc_jax.deploy import Runner
    from lmpc_jax.experiments.push_recovery import _deviation
    from lmpc_jax.scenario import Push

    runner = Runner(robot, params)
    base = runner.run("0:1", 10.0, record=True)
    best = (0.0, 0.0, False)
    for f in forces:
        res = runner.run("0:1", 10.0, pushes=(Push(4.0, float(f), 0.0, dur),), record=True)
        dev = _deviation(res.trace, base.trace, 4.0, 6.0 + dur, "pitch")
        if res.fell:
            return best[0], best[1], True
        best = (float(f), dev, False)
        if dev >= target_deg:
            break
    return best


def fig_pushes(robot, params, path: str) -> dict:
    """Figs. 4 / 5: torso response to the paper's pushes, with the unpushed walk."""
    from lmpc_jax.deploy import Runner
    from lmpc_jax.experiments.push_recovery import PushTest, _deviation, _rounded, paper_tests
    from lmpc_jax.scenario import Push

    plt = _plt()
    runner = Runner(robot, params)
    tests = paper_tests(robot)
    if robot.name != "digit":
        f, dev, next_fell = matched_push(robot, params)
        if f > 0:
            tests = [
                *tests,
                PushTest(
                    f"{f:g}N_0.1s_flat (~{dev:.0f} deg)",
                    "0:1",
                    4.0,
                    f,
                    0.0,
                    0.1,
                    10.0,
                    "next force fell" if next_fell else "",
                ),
            ]
    planar = robot.name == "rabbit"
    panels = {}  # one panel per push force; its durations overlaid
    for test in tests:
        panels.setdefault((test.track, test.fx, test.fy, test.t, test.seconds), []).append(test)
    n = len(panels)
    fig, axes = plt.subplots(1, n, figsize=(4.2 * n, 3.6), squeeze=False)
    facts = {}
    bases = {}
    for ax, group in zip(axes[0], panels.values(), strict=True):
        first = group[0]
        key = (first.track, first.seconds)
        if key not in bases:
            bases[key] = runner.run(first.track, first.seconds, record=True)
        base = bases[key]
        angle = "roll" if (first.fy != 0 and not planar) else "pitch"
        ax.plot(
            base.trace["t"], np.degrees(base.trace[angle]), color="0.6", lw=0.8, label="no push"
        )
        n_fell = 0
        for test in group:
            push = Push(test.t, test.fx, test.fy, test.dur)
            res = runner.run(test.track, test.seconds, pushes=(push,), record=True)
            n_fell += int(res.fell)
            label = f"{test.dur:g} s push" + (" (fell)" if res.fell else "")
            ax.plot(res.trace["t"], np.degrees(res.trace[angle]), label=label)
            facts[test.name] = {
                "fell": bool(res.fell),
                "note": test.claim if "~" in test.name else "",
                "push": dataclasses.asdict(push),
                "track": test.track,
                f"peak_{angle}_dev_deg": _rounded(
                    _deviation(res.trace, base.trace, test.t, test.t + test.dur + 2.0, angle), 3
                ),
                f"settled_{angle}_dev_deg": _rounded(
                    _deviation(res.trace, base.trace, test.seconds - 1.0, test.seconds, angle),
                    3,
                ),
            }
        longest = max(t.dur for t in group)
        ax.axvspan(first.t, first.t + longest, color="tab:red", alpha=0.15, label="push")
        ax.set_xlim(max(0.0, first.t - 1.5), min(first.seconds, first.t + 4.0))
        name = first.name if len(group) == 1 else f"fx {first.fx:+g} N, fy {first.fy:+g} N"
        if n_fell:
            name += " - FELL" if len(group) == 1 else f" - {n_fell}/{len(group)} fell"
        ax.set_title(name, fontsize=9)
        ax.set_xlabel("time (s)")
        ax.set_ylabel(f"torso {angle} (deg)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle(f"Figs. 4/5 (ours): {robot.name} torso response to pushes", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return facts


def fig_behaviours(robot, policy_dir: str, path: str, seconds: float = 20.0) -> dict:
    """x and torso pitch against time for the robot's behaviour policies."""
    from lmpc_jax.deploy import Runner
    from lmpc_jax.policy_file import load_policy

    plt = _plt()
    found = []
    for name in ("slopes", "backward", "in_place"):
        p = os.path.join(policy_dir, f"{robot.name}_{name}.json")
        if os.path.exists(p):
            found.append(("forward" if name == "slopes" else name, p))
    if not found:
        return {}
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(8, 5.5), sharex=True)
    facts = {}
    for name, p in found:
        res = Runner(robot, load_policy(p).params).run("0:1", seconds, record=True)
        t = np.asarray(res.trace["t"])
        x = np.asarray(res.trace["x"])
        a1.plot(t, x - x[0], label=f"{name} ({os.path.basename(p)})")
        a2.plot(t, np.degrees(res.trace["pitch"]), label=name)
        facts[name] = {
            "policy": p,
            "fell": bool(res.fell),
            "distance_m": round(float(res.distance_m), 3),
            "excursion_m": round(float(np.max(np.abs(x - x[0]))), 3),
        }
    a1.set_ylabel("x - x_start (m)")
    a2.set_ylabel("torso pitch (deg)")
    a2.set_xlabel("time (s)")
    for a in (a1, a2):
        a.grid(alpha=0.3)
        a.legend(fontsize=8)
    fig.suptitle(
        f"{robot.name}: forward, backward and in place on flat ground (CPU runtime)", fontsize=10
    )
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return facts


def _read(path):
    if not os.path.exists(path):
        return None
    with open(path) as f:
        return json.load(f)


def _fmt_range(r):
    return f"{r[0]:+.1f} to {r[1]:+.1f}"


def readme_rows(robot_name, facts, out_dir) -> list[tuple[str, str, str]]:
    """(paper, ours, command) rows for one robot."""
    from lmpc_jax.experiments.push_recovery import _num

    rep = "python -m experiments.report"
    rows = []
    slopes = facts.get("slopes", {})
    for label, f in slopes.items():
        paper = (
            "Fig. 3 left: Rabbit on an 11 deg track (incline, plateau, decline) keeps its "
            "torso regulated; slower up-slope, faster down-slope"
            if robot_name == "rabbit"
            else f"Fig. 3: Digit on {label}: torso within about +-3 deg"
        )
        sp = ", ".join(f"{k} {v:.2f} m/s" for k, v in f["speed_mps"].items())
        ours = (
            f"{'FELL at ' + str(f['time_s']) + ' s' if f['fell'] else 'walked'} "
            f"{f['distance_m']:.1f} m; pitch {_fmt_range(f['pitch_range_deg'])} deg"
            + ("" if robot_name == "rabbit" else f", roll {_fmt_range(f['roll_range_deg'])} deg")
            + f" (after 1 s); hip {f['hip_above_terrain_m'][0]:.2f}-"
            f"{f['hip_above_terrain_m'][1]:.2f} m above terrain; speed {sp}"
        )
        rows.append((paper, ours, f"{rep} (fig3_slopes_{robot_name}.png)"))
    sw = _read(os.path.join(out_dir, f"slope_sweep_{robot_name}.json"))
    cmd = f"python -m experiments.slope_sweep --robot {robot_name}"
    if sw:
        rng = sw["all_succeed_range_deg"]
        per = sw["per_slope"]
        fails = [p["slope_deg"] for p in per if p["success_rate"] < 1.0]
        full = [p["slope_deg"] for p in per if p["success_rate"] == 1.0]
        ours = (
            f"every walk succeeds from {rng[0]:g} to {rng[1]:g} deg"
            if rng
            else "not every walk succeeds even at 0 deg"
        )
        if not fails:
            ours += "; no failures"
        elif len(fails) <= len(full):
            ours += "; slopes with failures: " + ", ".join(f"{v:g}" for v in fails)
        else:
            ours += "; slopes where every walk succeeds: " + (
                ", ".join(f"{v:g}" for v in full) or "none"
            )
        paper = [p["success_rate"] for p in per if -15 <= p["slope_deg"] <= 20]
        if paper:
            ours += f"; mean success rate over -15..+20 deg: {np.mean(paper):.2f}"
        ours += f" ({len(sw['walks'])} walks, {len(sw['config']['run_ups'])} starts per slope)"
        rows.append(("Zero-shot slopes from -15 to +20 deg (trained on +-7, 11, 13)", ours, cmd))
        flat = [p for p in sw["per_slope"] if p["slope_deg"] == 0]
        if flat:
            p = flat[0]
            rows.append(
                (
                    "Walks on flat ground without training on it",
                    f"success rate {p['success_rate']:.2f} on 0 deg, "
                    f"{p['distance_mean_m']:.1f} m in {sw['config']['seconds']:g} s",
                    cmd,
                )
            )
    else:
        rows.append(("Zero-shot slopes from -15 to +20 deg", "not run", cmd))
    pr = _read(os.path.join(out_dir, f"push_recovery_{robot_name}.json"))
    cmd = f"python -m experiments.push_recovery --robot {robot_name}"
    if pr:
        for t in pr["paper_tests"]:
            rec = ", ".join(
                f"{be}: {'recovered' if ok else 'FELL'}" for be, ok in t["recovered"].items()
            )
            p = t["push"]
            rows.append(
                (
                    f"Push fx {p['fx']:g} N, fy {p['fy']:g} N for {p['dur']:g} s at t = {p['t']:g} "
                    f"s on `{t['track']}`: {t['paper']}",
                    f"{rec}; peak pitch deviation {_num(t['peak_pitch_dev_deg'])} deg, "
                    f"{_num(t['settled_pitch_dev_deg'])} deg in the last second"
                    + (
                        f"; smallest step length after the push "
                        f"{_num(t['min_step_length_after_m'])} m (before: "
                        f"{_num(t['step_length_before_m'])} m)"
                        + (
                            " - back-steps"
                            if t["min_step_length_after_m"] < 0 <= (t["step_length_before_m"] or 0)
                            else ""
                        )
                        if t.get("min_step_length_after_m") is not None
                        else ""
                    )
                    + (
                        ""
                        if robot_name == "rabbit"
                        else f"; roll {_num(t['peak_roll_dev_deg'])} / "
                        f"{_num(t['settled_roll_dev_deg'])} deg"
                    ),
                    cmd,
                )
            )
        if pr.get("sweep"):
            s = pr["sweep"]
            parts = []
            for d, v in s["summary"].items():
                worst = min(x["worst_phase_n"] for x in v["per_duration"].values())
                parts.append(
                    f"{d}: {'>= ' if v.get('censored') else ''}"
                    f"{v['largest_recovered_n']:g} N (at {v['at_duration_s']:g} s;"
                    f" {worst:g} N at the worst duration and phase)"
                )
            rows.append(
                (
                    "Recovers from pushes of up to 120 N (abstract; Digit)",
                    "largest force recovered per direction: "
                    + "; ".join(parts)
                    + f" (durations {s['durations_s']} s, {len(s['phases'])} phases)",
                    cmd,
                )
            )
    else:
        rows.append(("Push recovery (Sec. V-B)", "not run", cmd))
    pushes = facts.get("pushes", {})
    for name, f in pushes.items():
        if "~" in name:
            rows.append(
                (
                    "10 N impulse: recovers from ~12 deg of torso pitch",
                    f"our torso tilts {f['peak_pitch_dev_deg']:.1f} deg under "
                    f"{f['push']['fx']:g} N for {f['push']['dur']:g} s and "
                    + ("FELL" if f["fell"] else "recovers")
                    + (
                        "; the next larger force tried falls before reaching 12 deg"
                        if f.get("note") == "next force fell"
                        else ""
                    ),
                    f"{rep} (fig4_pushes_{robot_name}.png)",
                )
            )
    beh = _read(os.path.join(out_dir, f"behaviours_{robot_name}.json"))
    cmd = f"python -m lmpc_jax.experiments.behaviours --robot {robot_name}"
    if beh:
        for name, paper in (("backward", "Walks backwards"), ("in_place", "Steps in place")):
            mine = [r for r in beh["rows"] if r["behaviour"] == name and r["robot"] == robot_name]
            if not mine:
                continue
            ok = all(r["passed"] for r in mine)
            det = "; ".join(
                f"{r['backend']}{'' if r['seed'] is None else ' seed ' + str(r['seed'])}: "
                f"{r['distance_m']:+.2f} m (max excursion {r['excursion_m']:.2f} m)"
                + (" FELL" if r["fell"] else "")
                for r in mine
                if r["seed"] in (None, 1)
            )
            crit = (
                "at least 2 m backwards in 20 s"
                if name == "backward"
                else "within 0.3 m of the start for 20 s"
            )
            rows.append((paper, f"{'passes' if ok else 'FAILS'} ({crit}): {det}", cmd))
    n_par = {"rabbit": "9 (3x3)", "digit": "80 (10x8)"}.get(robot_name, "?")
    if "n_params" in facts:
        rows.append(
            (f"Parameters: {n_par}", f"{facts['n_params']} in M (plus a0, normalisation)", f"{rep}")
        )
    return rows


def write_readme(cfg: ReportConfig, all_facts: dict, missing: dict, wall: float) -> str:
    lines = [
        "# Results: the paper's claims and ours",
        "",
        "Produced by `python -m experiments.report` (figures: CPU runtime, MuJoCo C) from the",
        "policies in `policies/` and the results of the experiments in this folder. Every number",
        "comes from the command in its row; regenerate everything with",
        "`python -m experiments.report --all` (within 15 minutes on 2 CPU cores: Rabbit and",
        "Digit, both backends for the paper's tests; the time of this run is at the end).",
        "",
    ]
    for robot_name in cfg.robots:
        lines += [f"## {robot_name}", ""]
        if robot_name in missing:
            lines += [f"Not reported: {missing[robot_name]}", ""]
            continue
        facts = all_facts[robot_name]
        lines += [f"Policy: `{facts['policy']}`", ""]
        lines += ["| paper (figure / claim) | ours | command |", "|---|---|---|"]
        for paper, ours, cmd in readme_rows(robot_name, facts, cfg.out_dir):
            lines.append(f"| {paper} | {ours} | `{cmd}` |")
        lines.append("")
        figs = [f for f in facts.get("figures", []) if f]
        lines += [
            "Figures: "
            + ", ".join(f"[{os.path.basename(f)}]({os.path.basename(f)})" for f in figs),
            "",
        ]
    what = "experiments and report" if cfg.all else "report only (figures and table)"
    lines += [f"This run ({what}) took {wall:.0f} s.", ""]
    path = os.path.join(cfg.out_dir, "README.md")
    with open(path, "w") as f:
        f.write("\n".join(lines))
    return path


def run_all(cfg: ReportConfig, log=print):
    """Regenerate the experiments' results with their default settings."""
    from lmpc_jax import behaviours as lmpc_behaviours
    from lmpc_jax.experiments import behaviours, push_recovery, slope_sweep
    from lmpc_jax.robots import get_robot

    for r in cfg.robots:
        get_robot(r)
        if not os.path.exists(os.path.join(cfg.policy_dir, f"{r}_slopes.json")):
            continue
        if r in lmpc_behaviours.TABLE:
            behaviours.run(
                behaviours.BehavioursConfig(
                    robot=r,
                    out_dir=cfg.policy_dir,
                    results=os.path.join(cfg.out_dir, f"behaviours_{r}"),
                ),
                log=log,
            )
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


def run(cfg: ReportConfig, log=print) -> dict:
    from lmpc_jax.policy_file import load_policy
    from lmpc_jax.robots import get_robot

    t0 = time.time()
    os.makedirs(cfg.out_dir, exist_ok=True)
    if cfg.all:
        run_all(cfg, log)
    all_facts, missing = {}, {}
    for r in cfg.robots:
        robot = get_robot(r)
        path = os.path.join(cfg.policy_dir, f"{r}_slopes.json")
        if not os.path.exists(path):
            missing[r] = f"no policy file {path}"
            log(f"{r}: {missing[r]}")
            continue
        params = load_policy(path).params
        facts = {"policy": path, "n_params": int(np.asarray(params["M"]).size)}
        figs = [
            os.path.join(cfg.out_dir, f"fig3_slopes_{r}.png"),
            os.path.join(cfg.out_dir, f"fig4_pushes_{r}.png"),
            os.path.join(cfg.out_dir, f"behaviours_{r}.png"),
        ]
        facts["slopes"] = fig_slopes(robot, params, cfg, figs[0])
        facts["pushes"] = fig_pushes(robot, params, figs[1])
        facts["behaviours"] = fig_behaviours(robot, cfg.policy_dir, figs[2])
        facts["figures"] = [f for f in figs if os.path.exists(f)]
        all_facts[r] = facts
        log(f"{r}: wrote " + ", ".join(facts["figures"]))
    readme = write_readme(cfg, all_facts, missing, time.time() - t0)
    with open(os.path.join(cfg.out_dir, "report.json"), "w") as f:
        json.dump(
            {"command": "python -m experiments.report", "robots": all_facts, "missing": missing},
            f,
            indent=2,
            default=float,
        )
    log(f"wrote {readme} ({time.time() - t0:.0f} s)")
    return {"facts": all_facts, "missing": missing, "readme": readme}


def main(argv=None):
    from lmpc_jax import config_cli

    cfg = config_cli.parse(ReportConfig, argv, prog="python -m experiments.report")
    run(cfg)
    return 0


if __name__ == "__main__":
    sys.exit(main())
