"""Slope sweep, presented: the Markdown table and the figure from the saved JSON.

    python -m experiments.present --experiments slope_sweep [--robots rabbit]

Reads `<out>.json` written by `lmpc_jax.experiments.slope_sweep` (its "config",
"per_slope" and "all_succeed_range_deg") and writes `<out>.md` and `<out>.png`; no simulation.
"""

from __future__ import annotations

import numpy as np

from lmpc_jax.experiments._common import write_text
from lmpc_jax.experiments.present import pyplot

PAPER_RANGE_DEG = (-15.0, 20.0)  #: the paper's zero-shot range
TRAINING_SLOPES_DEG = (7.0, 11.0, 13.0)  #: the paper's training set, +- each


def markdown(robot_name, label, config: dict, res, command) -> str:
    """The results page; config: the sweep's settings as saved (run_ups, slope_length_m,
    seconds, backend); res: the saved results (per_slope, all_succeed_range_deg)."""
    rng = res["all_succeed_range_deg"]
    lines = [
        f"# Slope sweep ({robot_name})",
        "",
        f"Policy: `{label}`. `{command}`",
        "",
        f"Track: flat run-up of {list(config['run_ups'])} m, {config['slope_length_m']:g} m of "
        f"the slope, then flat; {config['seconds']:g} s per walk, backend {config['backend']}. "
        "Success: no fall and past the end of the slope.",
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
    """Success rate and distance walked against the slope (PNG)."""
    plt = pyplot()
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


def write(doc: dict, out: str) -> list[str]:
    """`<out>.md` and `<out>.png` from the saved results `doc` (the JSON of
    `lmpc_jax.experiments.slope_sweep.run`). Returns the paths."""
    write_text(
        out + ".md", markdown(doc["robot"], doc["policy"], doc["config"], doc, doc["command"])
    )
    return [out + ".md", plot(doc, out + ".png", f"{doc['robot']}: {doc['policy']}")]
