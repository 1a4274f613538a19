"""The report's figures, drawn from the recorded walks saved by `lmpc_jax.experiments.report`
(results/report_traces_<robot>.json); no simulation.

  fig3_slopes_<robot>.png     torso pitch (and roll) and hip height against time on incline
                              and decline (paper Fig. 3)
  fig4_pushes_<robot>.png     torso pitch (or roll) response to the paper's pushes, against
                              the same walk without a push (paper Figs. 4 and 5)
  behaviours_<robot>.png      x and torso pitch against time walking forwards, backwards and
                              in place
"""

from __future__ import annotations

import os

import numpy as np

from lmpc_jax.experiments.present import pyplot


def _shade(ax, trace, track):
    """Red under inclines, blue under declines (of the track under the hip)."""
    from lmpc_jax import terrain

    bp = terrain.breakpoints(terrain.parse_track(track))
    t = np.asarray(trace["t"])
    s = np.degrees(terrain.slope_at(bp, np.asarray(trace["x"])))
    for sign, colour in ((1, "tab:red"), (-1, "tab:blue")):
        on = sign * s > 0.5
        ax.fill_between(
            t, 0, 1, where=on, color=colour, alpha=0.08, transform=ax.get_xaxis_transform(), lw=0
        )


def fig_slopes(robot_name: str, walks: list[dict], path: str, planar: bool) -> str:
    """Fig. 3: torso angles and hip height against time on the slope walks; walks: the
    traces' "slopes" (label, track, fell, t, x, z, ground, pitch, roll)."""
    plt = pyplot()
    fig, axes = plt.subplots(
        2, len(walks), figsize=(6.5 * len(walks), 5.5), squeeze=False, sharex="col"
    )
    for j, tr in enumerate(walks):
        t = np.asarray(tr["t"])
        ax = axes[0, j]
        ax.plot(t, np.degrees(tr["pitch"]), label="torso pitch")
        if not planar:
            ax.plot(t, np.degrees(tr["roll"]), label="torso roll")
        ax.set_ylabel("angle (deg)")
        ax.set_title(f"{robot_name}: {tr['label']}" + (" - FELL" if tr["fell"] else ""))
        ax.legend(fontsize=8)
        _shade(ax, tr, tr["track"])
        ax = axes[1, j]
        z = np.asarray(tr["z"])
        g = np.asarray(tr["ground"])
        ax.plot(t, z, label="hip height z")
        ax.plot(t, g, color="0.4", lw=0.8, label="terrain under the hip")
        ax.plot(t, z - g, label="hip above terrain")
        ax.set_ylabel("height (m)")
        ax.set_xlabel("time (s)")
        ax.legend(fontsize=8)
        _shade(ax, tr, tr["track"])
        for a in axes[:, j]:
            a.grid(alpha=0.3)
    fig.suptitle("Fig. 3 (ours): red = incline, blue = decline under the hip", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def fig_pushes(robot_name: str, pushes: dict, path: str) -> str:
    """Figs. 4 / 5: torso response to the pushes, with the unpushed walk; one panel per
    push force, its durations overlaid. pushes: the traces' "pushes" (baselines, tests)."""
    plt = pyplot()
    bases = {(b["track"], b["seconds"]): b for b in pushes["baselines"]}
    panels = {}
    for test in pushes["tests"]:
        p = test["push"]
        key = (test["track"], p["fx"], p["fy"], p["t"], test["seconds"])
        panels.setdefault(key, []).append(test)
    n = len(panels)
    fig, axes = plt.subplots(1, n, figsize=(4.2 * n, 3.6), squeeze=False)
    for ax, group in zip(axes[0], panels.values(), strict=True):
        first = group[0]
        p0 = first["push"]
        base = bases[(first["track"], first["seconds"])]
        angle = first["angle"]
        ax.plot(base["t"], np.degrees(base[angle]), color="0.6", lw=0.8, label="no push")
        n_fell = 0
        for test in group:
            n_fell += int(test["fell"])
            label = f"{test['push']['dur']:g} s push" + (" (fell)" if test["fell"] else "")
            ax.plot(test["t"], np.degrees(test[angle]), label=label)
        longest = max(t["push"]["dur"] for t in group)
        ax.axvspan(p0["t"], p0["t"] + longest, color="tab:red", alpha=0.15, label="push")
        ax.set_xlim(max(0.0, p0["t"] - 1.5), min(first["seconds"], p0["t"] + 4.0))
        name = first["name"] if len(group) == 1 else f"fx {p0['fx']:+g} N, fy {p0['fy']:+g} N"
        if n_fell:
            name += " - FELL" if len(group) == 1 else f" - {n_fell}/{len(group)} fell"
        ax.set_title(name, fontsize=9)
        ax.set_xlabel("time (s)")
        ax.set_ylabel(f"torso {angle} (deg)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle(f"Figs. 4/5 (ours): {robot_name} torso response to pushes", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def fig_behaviours(robot_name: str, walks: list[dict], path: str) -> str | None:
    """x and torso pitch against time for the behaviour policies; walks: the traces'
    "behaviours" (name, policy, t, x, pitch). None (no file) when there are none."""
    if not walks:
        return None
    plt = pyplot()
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(8, 5.5), sharex=True)
    for w in walks:
        x = np.asarray(w["x"])
        a1.plot(w["t"], x - x[0], label=f"{w['name']} ({os.path.basename(w['policy'])})")
        a2.plot(w["t"], np.degrees(w["pitch"]), label=w["name"])
    a1.set_ylabel("x - x_start (m)")
    a2.set_ylabel("torso pitch (deg)")
    a2.set_xlabel("time (s)")
    for a in (a1, a2):
        a.grid(alpha=0.3)
        a.legend(fontsize=8)
    fig.suptitle(
        f"{robot_name}: forward, backward and in place on flat ground (CPU runtime)", fontsize=10
    )
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
