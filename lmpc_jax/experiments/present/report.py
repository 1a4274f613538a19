"""The report, presented: its figures and results/README.md (the paper's claims and ours)
from the saved JSON only; no simulation.

    python -m experiments.report --from-results [--out-dir results]

Reads `<out_dir>/report.json` (the report's numbers), `<out_dir>/report_traces_<robot>.json`
(its recorded walks, for the figures) and, where they exist, the experiments' results
`<out_dir>/{behaviours,push_recovery,slope_sweep}_<robot>.json`; writes the figures
(`present.report_figures`) and `<out_dir>/README.md`.
"""

from __future__ import annotations

import os

import numpy as np

from lmpc_jax.experiments._common import is_planar, read_json, write_text
from lmpc_jax.experiments.present import report_figures
from lmpc_jax.experiments.present.push_recovery import num

PAPER_SLOPES_DEG = (-15, 20)  #: the paper's zero-shot range


def _fmt_range(r):
    return f"{r[0]:+.1f} to {r[1]:+.1f}"


def slope_rows(robot, facts, rep) -> list[tuple[str, str, str]]:
    """Fig. 3 rows: the report's own slope walks."""
    rows = []
    for label, f in facts.get("slopes", {}).items():
        sp = ", ".join(f"{k} {v:.2f} m/s" for k, v in f["speed_mps"].items())
        ours = (
            f"{'FELL at ' + str(f['time_s']) + ' s' if f['fell'] else 'walked'} "
            f"{f['distance_m']:.1f} m; pitch {_fmt_range(f['pitch_range_deg'])} deg"
            + ("" if is_planar(robot) else f", roll {_fmt_range(f['roll_range_deg'])} deg")
            + f" (after 1 s); hip {f['hip_above_terrain_m'][0]:.2f}-"
            f"{f['hip_above_terrain_m'][1]:.2f} m above terrain; speed {sp}"
        )
        paper = robot.experiments.report_slope_claim.format(label=label)
        rows.append((paper, ours, f"{rep} (fig3_slopes_{robot.name}.png)"))
    return rows


def slope_sweep_rows(robot_name, sw) -> list[tuple[str, str, str]]:
    """Rows of the slope sweep's results (results/slope_sweep_<robot>.json)."""
    cmd = f"python -m experiments.slope_sweep --robot {robot_name}"
    if not sw:
        return [("Zero-shot slopes from -15 to +20 deg", "not run", cmd)]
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
    lo, hi = PAPER_SLOPES_DEG
    paper = [p["success_rate"] for p in per if lo <= p["slope_deg"] <= hi]
    if paper:
        ours += f"; mean success rate over -15..+20 deg: {np.mean(paper):.2f}"
    ours += f" ({len(sw['walks'])} walks, {len(sw['config']['run_ups'])} starts per slope)"
    rows = [("Zero-shot slopes from -15 to +20 deg (trained on +-7, 11, 13)", ours, cmd)]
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
    return rows


def _push_test_ours(t, planar) -> str:
    rec = ", ".join(f"{be}: {'recovered' if ok else 'FELL'}" for be, ok in t["recovered"].items())
    ours = (
        f"{rec}; peak pitch deviation {num(t['peak_pitch_dev_deg'])} deg, "
        f"{num(t['settled_pitch_dev_deg'])} deg in the last second"
    )
    if t.get("min_step_length_after_m") is not None:
        ours += (
            f"; smallest step length after the push {num(t['min_step_length_after_m'])} m "
            f"(before: {num(t['step_length_before_m'])} m)"
        )
        if t["min_step_length_after_m"] < 0 <= (t["step_length_before_m"] or 0):
            ours += " - back-steps"
    if not planar:
        ours += f"; roll {num(t['peak_roll_dev_deg'])} / {num(t['settled_roll_dev_deg'])} deg"
    return ours


def push_rows(robot, pr) -> list[tuple[str, str, str]]:
    """Rows of the push-recovery results (results/push_recovery_<robot>.json)."""
    cmd = f"python -m experiments.push_recovery --robot {robot.name}"
    if not pr:
        return [("Push recovery (Sec. V-B)", "not run", cmd)]
    rows = []
    for t in pr["paper_tests"]:
        p = t["push"]
        paper = (
            f"Push fx {p['fx']:g} N, fy {p['fy']:g} N for {p['dur']:g} s at t = {p['t']:g} "
            f"s on `{t['track']}`: {t['paper']}"
        )
        rows.append((paper, _push_test_ours(t, is_planar(robot)), cmd))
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
    return rows


def matched_push_rows(robot_name, facts, rep) -> list[tuple[str, str, str]]:
    """The report's push matched to the paper's ~12 deg of torso pitch (Fig. 4 right)."""
    rows = []
    for name, f in facts.get("pushes", {}).items():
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
    return rows


def behaviour_rows(robot_name, beh) -> list[tuple[str, str, str]]:
    """Rows of the behaviours' results (results/behaviours_<robot>.json)."""
    cmd = f"python -m lmpc_jax.experiments.behaviours --robot {robot_name}"
    rows = []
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
    return rows


def readme_rows(robot_name, facts, out_dir) -> list[tuple[str, str, str]]:
    """(paper, ours, command) rows for one robot: the report's facts and the experiments'
    saved results in `out_dir`."""
    from lmpc_jax.robots import get_robot

    robot = get_robot(robot_name)
    rep = "python -m experiments.report"
    rows = slope_rows(robot, facts, rep)

    def saved(name):
        return read_json(os.path.join(out_dir, f"{name}_{robot_name}.json"))

    rows += slope_sweep_rows(robot_name, saved("slope_sweep"))
    rows += push_rows(robot, saved("push_recovery"))
    rows += matched_push_rows(robot_name, facts, rep)
    beh = saved("behaviours")
    if beh:
        rows += behaviour_rows(robot_name, beh)
    n_par = robot.experiments.paper_n_params or "?"
    if "n_params" in facts:
        rows.append(
            (f"Parameters: {n_par}", f"{facts['n_params']} in M (plus a0, normalisation)", f"{rep}")
        )
    return rows


HEADER = [
    "# Results: the paper's claims and ours",
    "",
    "Produced by `python -m experiments.report` (figures: CPU runtime, MuJoCo C) from the",
    "policies in `policies/` and the results of the experiments in this folder. Every number",
    "comes from the command in its row; regenerate everything with",
    "`python -m experiments.report --all` (34 min on 2 CPU cores on 2026-12-22: Rabbit and",
    "Digit, both backends for the paper's tests; the time of this run is at the end).",
    "",
    "The figures, the tables and this page are drawn only from the JSON files here",
    "(`report.json`, the walks of the figures in `report_traces_<robot>.json`, and each",
    "experiment's `<experiment>_<robot>.json`): `python -m experiments.report --from-results`",
    "redraws them without simulating, and `python -m experiments.present` also redraws",
    "each experiment's own `.md` and `.png`.",
    "",
]


def write_readme(out_dir, robots, all_facts: dict, missing: dict, wall, what: str) -> str:
    """`<out_dir>/README.md`; wall: the seconds the run took (None: unknown)."""
    lines = list(HEADER)
    for robot_name in robots:
        lines += [f"## {robot_name}", ""]
        if robot_name in missing:
            lines += [f"Not reported: {missing[robot_name]}", ""]
            continue
        facts = all_facts[robot_name]
        trained = facts.get("training_slopes_deg")
        on = (
            f" (the slopes of its training pool: +-{', '.join(f'{v:g}' for v in trained)} deg,"
            " besides any random tracks its meta.recipe names)"
            if trained
            else ""
        )
        lines += [f"Policy: `{facts['policy']}`{on}", ""]
        lines += ["| paper (figure / claim) | ours | command |", "|---|---|---|"]
        for paper, ours, cmd in readme_rows(robot_name, facts, out_dir):
            lines.append(f"| {paper} | {ours} | `{cmd}` |")
        lines.append("")
        figs = [f for f in facts.get("figures", []) if f]
        lines += [
            "Figures: "
            + ", ".join(f"[{os.path.basename(f)}]({os.path.basename(f)})" for f in figs),
            "",
        ]
    if wall is not None:
        lines += [f"This run ({what}) took {wall:.0f} s.", ""]
    path = os.path.join(out_dir, "README.md")
    write_text(path, "\n".join(lines))
    return path


def write(out_dir: str = "results", robots=None, log=print) -> dict:
    """The report's figures and README.md from `<out_dir>/report.json` and the traces.
    robots: the robots to present, in order (None: those of report.json). Returns
    {facts, missing, readme, figures}."""
    doc = read_json(os.path.join(out_dir, "report.json"))
    if doc is None:
        raise FileNotFoundError(
            f"no {os.path.join(out_dir, 'report.json')}: run python -m experiments.report first"
        )
    all_facts, missing = doc["robots"], dict(doc.get("missing", {}))
    robots = list(robots) if robots is not None else [*all_facts, *missing]
    figures = []
    for r in robots:
        if r not in all_facts:
            missing.setdefault(r, f"not in {os.path.join(out_dir, 'report.json')}")
            continue
        figures += draw_figures(r, all_facts[r], out_dir)
    what = "experiments and report" if doc.get("all") else "report only (figures and table)"
    readme = write_readme(out_dir, robots, all_facts, missing, doc.get("wall_s"), what)
    log(f"wrote {readme} and " + ", ".join(figures))
    return {"facts": all_facts, "missing": missing, "readme": readme, "figures": figures}


def draw_figures(robot_name: str, facts: dict, out_dir: str) -> list[str]:
    """The robot's figures (those listed in its facts) from report_traces_<robot>.json."""
    from lmpc_jax.robots import get_robot

    path = os.path.join(out_dir, f"report_traces_{robot_name}.json")
    traces = read_json(path)
    if traces is None:
        raise FileNotFoundError(f"no {path}: run python -m experiments.report first")
    planar = is_planar(get_robot(robot_name))
    out = []
    for f in facts.get("figures", []):
        name = os.path.basename(f)
        p = os.path.join(out_dir, name)
        if name.startswith("fig3_slopes_"):
            out.append(report_figures.fig_slopes(robot_name, traces["slopes"], p, planar))
        elif name.startswith("fig4_pushes_"):
            out.append(report_figures.fig_pushes(robot_name, traces["pushes"], p))
        elif name.startswith("behaviours_"):
            drawn = report_figures.fig_behaviours(robot_name, traces["behaviours"], p)
            out += [drawn] if drawn else []
    return out
