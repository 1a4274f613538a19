"""A slope curriculum for ARS training: begin on the gentler tracks of the pool and widen
the slope range as the policy succeeds.

The limit is data (`ARSHyper.slope_limit`, rad), so the compiled iteration is the same at
every level: the world sampler draws only pool tracks whose steepest segment is within it
(`tracks.sample_tracks`). After each iteration the limit grows by `step_deg` when the
share of the iteration's perturbed rollouts that did not fall reaches `success`. The
limit of every iteration is logged (`slope_limit_deg` in metrics.jsonl), and a resumed run
takes it from the last logged row, so a resume goes on exactly.
"""

from __future__ import annotations

import dataclasses
import math


@dataclasses.dataclass(frozen=True)
class CurriculumConfig:
    """Slope curriculum (off unless start_deg is given)."""

    start_deg: float | None = None
    """slope limit of the first iteration (deg): only pool tracks whose steepest segment
    is within it are drawn; None: no curriculum, every track from the start"""
    step_deg: float = 2.0
    """how much the limit widens after an iteration that succeeds (deg)"""
    success: float = 0.9
    """an iteration succeeds when this share of its perturbed rollouts did not fall"""

    def __post_init__(self):
        s = self.start_deg
        ok = isinstance(s, (int, float)) and math.isfinite(s) and 0 <= s <= 90
        if s is not None and not ok:
            raise ValueError(f"curriculum.start_deg={s!r} must be a number in [0, 90] deg or None")
        if not (math.isfinite(self.step_deg) and 0 < self.step_deg <= 90):
            raise ValueError(f"curriculum.step_deg={self.step_deg!r} must be in (0, 90] deg")
        if not (math.isfinite(self.success) and 0 < self.success <= 1):
            raise ValueError(f"curriculum.success={self.success!r} must be in (0, 1]")

    @property
    def on(self) -> bool:
        return self.start_deg is not None


def first_limit(cfg: CurriculumConfig, rows=(), cap_deg: float = 90.0) -> float:
    """The slope limit (deg) of the next iteration of a run whose metric rows so far are
    `rows` (a resumed run: the last row's limit, widened by its outcome); inf when off.
    cap_deg: the steepest track of the pool (the limit never goes past it)."""
    if not cfg.on:
        return math.inf
    limit = min(float(cfg.start_deg), cap_deg)
    if rows and "slope_limit_deg" in rows[-1]:
        last = rows[-1]
        limit = next_limit(cfg, float(last["slope_limit_deg"]), last, cap_deg)
    return limit


def next_limit(cfg: CurriculumConfig, limit_deg: float, metrics: dict, cap_deg=90.0) -> float:
    """The limit (deg) after an iteration at `limit_deg` with these metrics (the
    iteration's logged row: `falls_perturbed`, the share of perturbed rollouts that fell,
    rounded as logged, so that a resumed run decides as the uninterrupted one did), at
    most cap_deg."""
    if not cfg.on:
        return math.inf
    ok = 1.0 - float(metrics["falls_perturbed"]) >= cfg.success - 1e-6
    return min(limit_deg + cfg.step_deg, cap_deg) if ok else limit_deg
