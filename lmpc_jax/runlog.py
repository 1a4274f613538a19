"""A run's record: the metrics log (JSONL + CSV), the closing validation check and the
closing summary of `lmpc train`."""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from lmpc_jax.train import TrainConfig

import csv
import io
import json
import os


class MetricsLog:
    """Append-only JSONL + CSV metrics; on resume, rows past the checkpoint are dropped."""

    def __init__(self, run_dir: str, resume_from: int | None):
        self.jsonl = os.path.join(run_dir, "metrics.jsonl")
        self.csv = os.path.join(run_dir, "metrics.csv")
        rows = []
        if resume_from is not None and os.path.exists(self.jsonl):
            with open(self.jsonl) as f:
                for line in f:
                    try:
                        row = json.loads(line)
                    except json.JSONDecodeError:
                        break  # a torn last line from a killed run
                    if row.get("iteration", 0) <= resume_from:
                        rows.append(row)
        self.rows = rows
        self._rewrite()

    def _rewrite(self):
        from lmpc_jax.safeio import atomic_write

        atomic_write(self.jsonl, "".join(json.dumps(r) + "\n" for r in self.rows))
        self._write_csv()

    def _write_csv(self):
        from lmpc_jax.safeio import atomic_write

        text = io.StringIO()
        if self.rows:
            w = csv.DictWriter(text, fieldnames=list(self.rows[0]), extrasaction="ignore")
            w.writeheader()
            w.writerows(self.rows)
        atomic_write(self.csv, text.getvalue(), fsync=False)

    def append(self, row: dict):
        self.rows.append(row)
        with open(self.jsonl, "a") as f:
            f.write(json.dumps(row) + "\n")
        self._write_csv()


def validation_check(cfg: TrainConfig, robot, params) -> dict:
    """Success rate and mean distance of `params` on the run's validation worlds: held out
    from training (the TUNE seed of lmpc_jax.protocol), random tracks up to the steepest
    training slope with segments of 1-3 m, the run's randomisation, episodes of the
    training length, MuJoCo C."""
    from lmpc_jax import protocol
    from lmpc_jax.stats import evaluate_many

    slope = max([abs(s) for s in cfg.tracks.slopes_deg] + [0.0])
    out = evaluate_many(
        robot,
        params,
        cfg.validation_episodes,
        protocol.tune_seed(),
        cfg.ars.episode_seconds,
        random_tracks=(slope, 1.0, 3.0),
        randomize=cfg.randomize,
    )
    return {k: out[k] for k in ("success_rate", "success_ci95", "mean_distance_m", "episodes")}


def summary(cfg: TrainConfig, rows: list[dict], policy_path: str, wall_s: float, check=None) -> str:
    """The closing lines of a training: the seed's (iteration 1) and the final iteration's
    unperturbed policy (reward, distance, falls from metrics.jsonl), their success on the
    held-out validation worlds (`check`, from `validation_check`), time, where things are."""
    lines = [f"trained {cfg.robot} in {wall_s:.0f} s: {cfg.run_dir}"]
    if rows:
        first, last = rows[0], rows[-1]

        def line(label, r):
            return (
                f"  {label:<22} reward {r.get('reward_policy', float('nan')):9.1f}   "
                f"distance {r.get('distance_policy', float('nan')):6.2f} m   "
                f"falls {r.get('falls_policy', float('nan')):4.2f}"
            )

        lines.append(line("seed (iteration 1):", first))
        lines.append(line(f"final (iteration {last['iteration']}):", last))
        lines.append(
            f"  (unperturbed policy on {cfg.ars.tracks_per_direction} training track(s) per "
            f"iteration of {cfg.ars.episode_seconds:g} s)"
        )
    if check:
        n = check["seed"]["episodes"]
        lines.append(
            f"  validation ({n} held-out episodes of {cfg.ars.episode_seconds:g} s, random "
            f"tracks, {cfg.randomize or 'nominal'} world):"
        )
        for k in ("seed", "final"):
            c = check[k]
            lo, hi = c["success_ci95"]
            lines.append(
                f"    {k:<6} success {c['success_rate']:.2f} [{lo:.2f}, {hi:.2f}]   "
                f"mean distance {c['mean_distance_m']:.2f} m"
            )
    curves = os.path.join(cfg.run_dir, "metrics.csv")
    lines.append(f"  curves: {curves} (lmpc plot {cfg.run_dir} draws them)")
    lines.append(f"policy exported to {policy_path}")
    return "\n".join(lines)
