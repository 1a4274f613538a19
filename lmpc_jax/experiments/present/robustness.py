"""Robustness, presented: the Markdown table and the figure from the saved JSON.

    python -m experiments.present --experiments robustness [--robots rabbit]

Reads `<out>.json` written by `lmpc_jax.experiments.robustness` and writes `<out>.md`
(rows: conditions, columns: policies, cells "success rate [95 % interval]") and `<out>.png`
(a panel per factor: success rate against the value with its interval as a band, one line
per policy; and a panel of bars for the nominal condition and the presets); no simulation.
"""

from __future__ import annotations

from lmpc_jax.experiments._common import write_text
from lmpc_jax.experiments.present import pyplot

COLOURS = ("tab:gray", "tab:blue", "tab:green", "tab:orange", "tab:purple", "tab:red")


def cell(r: dict | None) -> str:
    """ "0.97 [0.94, 0.99]" of one result (a dash when there is none)."""
    if r is None:
        return "-"
    lo, hi = r["success_ci95"]
    return f"{r['success_rate']:.2f} [{lo:.2f}, {hi:.2f}]"


def markdown(doc: dict) -> str:
    pols = doc["policies"]
    prot = doc["protocol"]
    lines = [
        f"# Robustness ({doc['robot']})",
        "",
        f"`{doc['command']}`",
        "",
        f"Success rate (no fall in {doc['seconds']:g} s) of {doc['episodes']} episodes per cell "
        f"with its Wilson 95 % interval; backend {doc['backend']}; {prot['note']}.",
        f"Conditions other than the slopes walk random tracks `{doc['tracks']}` (each "
        "episode its own; the same tracks and initial states for every condition and "
        "policy); each factor is swept alone, the others nominal; pushes "
        f"act for {doc['push']['dur_s']:g} s from t = {doc['push']['t_s']:g} s.",
        "",
        "Policies: "
        + "; ".join(
            f"`{p['key']}`: {p['label']} (`{p['path'] or 'policy.seed_params'}`)" for p in pols
        )
        + ".",
    ]
    if doc.get("skipped_policies"):
        lines.append(
            "Skipped (missing): "
            + ", ".join(f"`{s['key']}` (`{s['path']}`)" for s in doc["skipped_policies"])
            + "."
        )
    lines.append("")
    for check in doc.get("learning_checks") or [doc["learning_check"]]:
        lines += [f"**Learning check:** {check['text']}.", ""]
    lines.append("| condition | " + " | ".join(p["label"] for p in pols) + " |")
    lines.append("|---" * (len(pols) + 1) + "|")
    for c in doc["conditions"]:
        row = [cell(c["results"].get(p["key"])) for p in pols]
        lines.append(f"| {c['label']} | " + " | ".join(row) + " |")
    lines += ["", f"{doc['episodes_run']} episodes in {doc['wall_s']:.0f} s."]
    return "\n".join(lines) + "\n"


def plot(doc: dict, path: str) -> str:
    """A panel per factor (success vs value, CI bands) and one of the presets (bars)."""
    import numpy as np

    plt = pyplot()
    by_id = {c["id"]: c for c in doc["conditions"]}
    pols = doc["policies"]
    n = len(doc["factors"]) + 1
    cols = min(3, n)
    rows = -(-n // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 3.2 * rows), squeeze=False)
    flat = list(axes.ravel())
    for ax, f in zip(flat, doc["factors"], strict=False):
        x = np.asarray(f["values"], float)
        for i, p in enumerate(pols):
            rs = [by_id[cid]["results"].get(p["key"]) for cid in f["conditions"]]
            if any(r is None for r in rs):
                continue
            y = [r["success_rate"] for r in rs]
            lo = [r["success_ci95"][0] for r in rs]
            hi = [r["success_ci95"][1] for r in rs]
            col = COLOURS[i % len(COLOURS)]
            ax.plot(x, y, "o-", ms=3, color=col, label=p["label"])
            ax.fill_between(x, lo, hi, color=col, alpha=0.2, lw=0)
        ax.axvline(f["nominal"], color="k", lw=0.6, ls=":")
        ax.set_title(f["label"], fontsize=9)
        ax.set_xlabel(f"{f['name']} ({f['unit']})" if f["unit"] else f["name"], fontsize=8)
        ax.set_ylabel("success rate", fontsize=8)
        ax.set_ylim(-0.03, 1.03)
        ax.grid(alpha=0.3)
    ax = flat[len(doc["factors"])]
    groups = ["nominal"] + [p["condition"] for p in doc["presets"]]
    names = ["nominal"] + [p["name"] for p in doc["presets"]]
    width = 0.8 / max(1, len(pols))
    for i, p in enumerate(pols):
        rs = [by_id[g]["results"].get(p["key"]) for g in groups]
        xs = np.arange(len(groups)) + (i - (len(pols) - 1) / 2) * width
        y = np.array([r["success_rate"] if r else np.nan for r in rs])
        err = np.array(
            [
                [r["success_rate"] - r["success_ci95"][0], r["success_ci95"][1] - r["success_rate"]]
                if r
                else [0.0, 0.0]
                for r in rs
            ]
        ).T
        col = COLOURS[i % len(COLOURS)]
        ax.bar(xs, y, width, yerr=err, capsize=3, color=col, alpha=0.8, label=p["label"])
    ax.set_xticks(np.arange(len(groups)), names, fontsize=8)
    ax.set_title("randomisation presets", fontsize=9)
    ax.set_ylabel("success rate", fontsize=8)
    ax.set_ylim(0, 1.05)
    ax.grid(alpha=0.3, axis="y")
    ax.legend(fontsize=7, loc="lower left")
    for extra in flat[n:]:
        extra.set_visible(False)
    check = doc["learning_check"]
    fig.suptitle(
        f"{doc['robot']}: success rate, {doc['episodes']} episodes x {doc['seconds']:g} s, "
        f"seed {doc['protocol']['seed']} ({doc['protocol']['set']}); "
        f"learning check: {'shows' if check.get('shows') else 'not shown'}",
        fontsize=10,
    )
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def write(doc: dict, out: str) -> list[str]:
    """`<out>.md` and `<out>.png` from the saved results `doc` (the JSON of
    `lmpc_jax.experiments.robustness.run`). Returns the paths."""
    write_text(out + ".md", markdown(doc))
    return [out + ".md", plot(doc, out + ".png")]
