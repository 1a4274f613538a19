"""Push recovery, presented: the Markdown table and the heat map from the saved JSON.

    python -m experiments.present --experiments push_recovery [--robots digit]

Reads `<out>.json` written by `lmpc_jax.experiments.push_recovery` (its "paper_tests" and
"sweep") and writes `<out>.md` and, when the sweep ran, `<out>_heatmap.png`; no simulation.
"""

from __future__ import annotations

import math

import numpy as np

from lmpc_jax.experiments._common import write_text
from lmpc_jax.experiments.present import pyplot


def num(v) -> str:
    """A deviation (deg) for a table: '-' when undefined (the robot fell before)."""
    return "-" if v is None or not math.isfinite(v) else f"{v:.2f}"


def markdown(robot_name, label, tests, sw, command) -> str:
    """The results page: the paper's tests (rows of the JSON's "paper_tests") and the
    sweep's summary (the JSON's "sweep")."""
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
                f"| {num(r['peak_pitch_dev_deg'])} | {num(r['settled_pitch_dev_deg'])} "
                f"| {num(r['peak_roll_dev_deg'])} | {num(r.get('step_length_before_m'))} / "
                f"{num(r.get('min_step_length_after_m'))} | {r['paper']} |"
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
    plt = pyplot()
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


def write(doc: dict, out: str) -> list[str]:
    """`<out>.md` (and `<out>_heatmap.png` when the sweep ran) from the saved results
    `doc` (the JSON of `lmpc_jax.experiments.push_recovery.run`). Returns the paths."""
    tests, sw = doc.get("paper_tests") or [], doc.get("sweep")
    write_text(out + ".md", markdown(doc["robot"], doc["policy"], tests, sw, doc["command"]))
    files = [out + ".md"]
    if sw:
        files.append(heatmap(sw, out + "_heatmap.png", f"{doc['robot']}: {doc['policy']}"))
    return files
