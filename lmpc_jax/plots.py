"""Training curves of a run: reward, distance and falls against iteration and wall time."""

from __future__ import annotations

import json
import os


def read_metrics(run_dir: str) -> list[dict]:
    path = os.path.join(run_dir, "metrics.jsonl")
    if not os.path.isdir(run_dir):
        raise FileNotFoundError(f"run folder {run_dir!r} does not exist")
    if not os.path.exists(path):
        raise FileNotFoundError(f"{run_dir!r} has no metrics.jsonl (is it a training run?)")
    if not os.path.isfile(path):
        raise ValueError(f"{path!r} is not a regular file")
    rows = []
    with open(path) as f:
        for line in f:
            try:
                rows.append(json.loads(line))
            except json.JSONDecodeError:
                break
    if not rows:
        raise ValueError(f"{path!r} holds no iterations yet")
    return rows


def plot_run(run_dir: str, out: str | None = None) -> str:
    """Write the training curves of `run_dir` as a PNG; returns its path."""
    rows = read_metrics(run_dir)
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError as e:
        from lmpc_jax.safeio import EnvironmentUnavailableError

        raise EnvironmentUnavailableError(
            f"lmpc plot needs matplotlib ({e}); pip install matplotlib, or the plot extra: "
            "pip install -e '.[plot]'"
        ) from None
    it = [r["iteration"] for r in rows]
    wall = [r["wall_s"] / 60 for r in rows]
    panels = [
        (
            "reward",
            [
                ("reward_policy", "policy"),
                ("reward_mean", "perturbed mean"),
                ("reward_max", "perturbed max"),
            ],
        ),
        ("distance (m)", [("distance_policy", "policy"), ("distance_mean", "perturbed mean")]),
        ("falls (share)", [("falls_policy", "policy"), ("falls_perturbed", "perturbed")]),
    ]
    fig, axes = plt.subplots(len(panels), 2, figsize=(11, 8), sharex="col")
    for row, (label, series) in enumerate(panels):
        for col, x in enumerate((it, wall)):
            ax = axes[row, col]
            for key, name in series:
                ax.plot(x, [r[key] for r in rows], label=name)
            ax.set_ylabel(label)
            ax.grid(alpha=0.3)
            if row == 0:
                ax.legend(fontsize=8)
    axes[-1, 0].set_xlabel("iteration")
    axes[-1, 1].set_xlabel("wall time (min)")
    fig.suptitle(f"ARS training: {os.path.basename(os.path.normpath(run_dir))}")
    fig.tight_layout()
    out = out or os.path.join(run_dir, "curves.png")
    import io

    from lmpc_jax.safeio import atomic_write

    buf = io.BytesIO()
    fig.savefig(buf, dpi=110, format="png")
    plt.close(fig)
    atomic_write(out, buf.getvalue(), fsync=False)
    return out
