"""Training curves of a run: reward, distance and falls against iteration and wall time."""

from __future__ import annotations

import math
import os

from lmpc_jax.runlog import read_metrics


def check_out(out: str, what: str = "--out") -> str:
    """ValueError (one line) unless `out` is a .png file path that can be written in a
    folder that exists (not empty, not a folder, not ending in '/'); creates nothing."""
    from lmpc_jax.safeio import check_output_file

    return check_output_file(out, what, (".png",), "curves.png")


def plot_run(run_dir: str, out: str | None = None) -> str:
    """Write the training curves of `run_dir` as a PNG (`out`, default RUN_DIR/curves.png);
    returns its path. Its errors are one line naming --out and the path."""
    rows = read_metrics(run_dir)
    what = "--out" if out is not None else "default --out"
    if out is None:
        out = os.path.join(run_dir, "curves.png")
        if os.path.isdir(out):
            raise ValueError(f"{what} {out!r} is a folder; give --out FILE.png")
    check_out(out, what)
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
                ax.plot(x, [r.get(key, math.nan) for r in rows], label=name)
            ax.set_ylabel(label)
            ax.grid(alpha=0.3)
            if row == 0:
                ax.legend(fontsize=8)
    axes[-1, 0].set_xlabel("iteration")
    axes[-1, 1].set_xlabel("wall time (min)")
    fig.suptitle(f"ARS training: {os.path.basename(os.path.normpath(run_dir))}")
    fig.tight_layout()
    import io

    from lmpc_jax.safeio import atomic_write

    buf = io.BytesIO()
    fig.savefig(buf, dpi=110, format="png")
    plt.close(fig)
    atomic_write(out, buf.getvalue(), fsync=False, what=what)
    return out
