"""Pushes: world-frame forces on the torso (N) for a while (s).

`Push` and its spec parser (`parse_push`) for evaluation scenarios; padded push rows
(t0 s, fx N, fy N, dur s), the form every episode takes (`push_rows`, `push_rows_force`,
array API); random pushes of training episodes (`PushConfig`, `sample_pushes`, jax).
"""

from __future__ import annotations

import dataclasses
import math
import re
from dataclasses import dataclass

import numpy as np

#: padded number of pushes an MJX episode can carry
MAX_PUSHES = 4


class PushSpecError(ValueError):
    """A malformed or out-of-range push specification."""


#: largest push magnitude accepted (N); far beyond what either robot can recover from.
MAX_PUSH_N = 5000.0


@dataclass(frozen=True)
class Push:
    """A force (N) on the torso, in the world frame, from time t (s) for dur seconds."""

    t: float
    fx: float = 0.0
    fy: float = 0.0
    dur: float = 0.25

    def __post_init__(self):
        for name in ("t", "fx", "fy", "dur"):
            v = getattr(self, name)
            if not isinstance(v, (int, float)) or not math.isfinite(v):
                raise PushSpecError(f"push {name}={v!r} must be a finite number")
        if self.t < 0:
            raise PushSpecError(f"push t={self.t!r} must be >= 0 s")
        if self.dur <= 0 or self.dur > 60:
            raise PushSpecError(f"push dur={self.dur!r} must be in (0, 60] s")
        if max(abs(self.fx), abs(self.fy)) > MAX_PUSH_N:
            raise PushSpecError(f"push force ({self.fx}, {self.fy}) N exceeds +-{MAX_PUSH_N:g} N")

    def force_at(self, time: float) -> tuple[float, float]:
        if self.t <= time < self.t + self.dur:
            return self.fx, self.fy
        return 0.0, 0.0


_KEYS = {"t", "fx", "fy", "dur"}
_FIELD_RE = re.compile(r"^[ \t]*(\w+)[ \t]*=[ \t]*(\S+)[ \t]*$", re.ASCII)
_NUMBER_RE = re.compile(r"^[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?$", re.ASCII)


def parse_push(spec: str) -> Push:
    """Parse ``"t=2.0,fx=10,fy=0,dur=0.25"``; t is required, the rest default to 0, 0, 0.25;
    fx and fy may not both be 0 (a push without force never acts)."""
    if not isinstance(spec, str) or not spec.strip():
        raise PushSpecError(
            f"push spec {spec!r} is empty; expected e.g. 't=2.0,fx=10,fy=0,dur=0.25'"
        )
    values = {}
    if spec.count(",") >= len(_KEYS):
        raise PushSpecError(f"push spec {spec[:60]!r} has more fields than t, fx, fy, dur")
    for part in spec.split(","):
        m = _FIELD_RE.match(part)
        if m is None:
            raise PushSpecError(
                f"push field {part[:40]!r} is malformed; expected key=value with keys t, fx, "
                "fy, dur"
            )
        key, val = m.group(1), m.group(2)
        if key not in _KEYS:
            raise PushSpecError(f"push key {key!r} is unknown; allowed: t, fx, fy, dur")
        if key in values:
            raise PushSpecError(f"push key {key!r} given twice in {spec[:60]!r}")
        if not _NUMBER_RE.match(val):  # ASCII decimal only (float() also takes '١', '1_0')
            raise PushSpecError(
                f"push {key}={val[:40]!r} is not a number; use a finite ASCII decimal, "
                "e.g. t=2.0,fx=10,fy=0,dur=0.25"
            )
        values[key] = float(val)
    if "t" not in values:
        raise PushSpecError(f"push spec {spec[:60]!r} needs a start time t=...")
    if values.get("fx", 0.0) == 0.0 and values.get("fy", 0.0) == 0.0:
        raise PushSpecError(
            f"push spec {spec[:60]!r} has no force (fx and fy are 0): it would never act; "
            f"give fx=N and/or fy=N, nonzero, within +-{MAX_PUSH_N:g} N"
        )
    return Push(**values)


def push_rows_force(pushes, time):
    """World-frame force (fx, fy) (N), shape (..., 2), at `time` (s) of push rows
    (..., P, 4) = (t0 s, fx N, fy N, dur s); rows with t0 = inf never act. time: a scalar
    or (..., 1) (one time per batch entry)."""
    from lmpc_jax._xp import namespace

    xp = namespace(pushes)
    active = (time >= pushes[..., 0]) & (time < pushes[..., 0] + pushes[..., 3])
    return xp.sum(xp.where(active[..., None], pushes[..., 1:3], 0.0), axis=-2)


def push_rows(pushes, n_rows: int | None = None) -> np.ndarray:
    """Rows (P, 4) = (t0 s, fx N, fy N, dur s) of a tuple of `Push`, padded to n_rows
    (default: max(1, len(pushes))) with rows that never act (t0 = inf)."""
    pushes = tuple(pushes)
    n = max(1, len(pushes)) if n_rows is None else n_rows
    if len(pushes) > n:
        raise ValueError(f"at most {n} pushes per episode, got {len(pushes)}")
    rows = np.zeros((n, 4))
    rows[:, 0] = np.inf
    for i, p in enumerate(pushes):
        rows[i] = (p.t, p.fx, p.fy, p.dur)
    return rows


def _check_range(name, rng, lo, hi, unit):
    a, b = rng
    if not (all(isinstance(v, (int, float)) for v in rng) and lo <= a <= b <= hi):
        raise ValueError(
            f"{name}={tuple(rng)!r} must be low <= high within [{lo:g}, {hi:g}] {unit}"
        )


@dataclasses.dataclass(frozen=True)
class PushConfig:
    """Random pushes in training episodes (domain randomisation against disturbances).

    A pushed episode gets one world-frame force on the torso, (fx, fy) uniform in the
    ranges, lasting `duration_s`, starting at `start_s` (uniform). The +/- rollouts of a
    direction share their pushes, as they share tracks and initial states."""

    probability: float = 0.0
    """share of training episodes that get a push (0: none, the paper's training)"""
    fx_n: tuple[float, float] = (-150.0, 130.0)
    """range of the longitudinal force (N)"""
    fy_n: tuple[float, float] = (-50.0, 50.0)
    """range of the lateral force (N)"""
    duration_s: tuple[float, float] = (0.1, 0.3)
    """range of the push duration (s)"""
    start_s: tuple[float, float] = (1.0, 5.0)
    """range of the push start time (s)"""

    def __post_init__(self):
        if not (isinstance(self.probability, (int, float)) and 0.0 <= self.probability <= 1.0):
            raise ValueError(f"pushes.probability={self.probability!r} must be in [0, 1]")
        _check_range("pushes.fx_n", self.fx_n, -1000.0, 1000.0, "N")
        _check_range("pushes.fy_n", self.fy_n, -1000.0, 1000.0, "N")
        _check_range("pushes.duration_s", self.duration_s, 1e-3, 60.0, "s")
        _check_range("pushes.start_s", self.start_s, 0.0, 600.0, "s")
        if self.probability > 0.0 and not any(self.fx_n) and not any(self.fy_n):
            raise ValueError(
                f"pushes.probability={self.probability!r} with pushes.fx_n and pushes.fy_n "
                "both (0, 0): the pushes would have no force and never act; give a nonzero "
                "range (within [-1000, 1000] N) or leave pushes.probability at 0"
            )


def sample_pushes(cfg: PushConfig, key, shape):
    """Pushes (*shape, 1, 4) rows (t0 s, fx N, fy N, dur s); t0 = inf where none (jax)."""
    import jax
    import jax.numpy as jnp

    k_on, k_t, k_f, k_d = jax.random.split(key, 4)
    on = jax.random.uniform(k_on, shape) < cfg.probability
    t0 = jax.random.uniform(k_t, shape, minval=cfg.start_s[0], maxval=cfg.start_s[1])
    u = jax.random.uniform(k_f, shape + (2,))
    lo = jnp.asarray([cfg.fx_n[0], cfg.fy_n[0]])
    hi = jnp.asarray([cfg.fx_n[1], cfg.fy_n[1]])
    f = lo + u * (hi - lo)
    dur = jax.random.uniform(k_d, shape, minval=cfg.duration_s[0], maxval=cfg.duration_s[1])
    row = jnp.concatenate([jnp.where(on, t0, jnp.inf)[..., None], f, dur[..., None]], -1)
    return row[..., None, :]
