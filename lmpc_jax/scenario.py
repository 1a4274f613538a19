"""Evaluation scenarios: pushes (and their spec parser) and episode metrics.

numpy only, except `push_rows_force`, which is array-API generic (the MJX environment and
the batched CPU rollouts both use it)."""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

import numpy as np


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


def parse_push(spec: str) -> Push:
    """Parse ``"t=2.0,fx=10,fy=0,dur=0.25"``; t is required, the rest default to 0, 0, 0.25."""
    if not isinstance(spec, str) or not spec.strip():
        raise PushSpecError(
            f"push spec {spec!r} is empty; expected e.g. 't=2.0,fx=10,fy=0,dur=0.25'"
        )
    values = {}
    for part in spec.split(","):
        m = re.match(r"^\s*(\w+)\s*=\s*(\S+)\s*$", part)
        if m is None:
            raise PushSpecError(
                f"push field {part!r} is malformed; expected key=value with keys t, fx, fy, dur"
            )
        key, val = m.group(1), m.group(2)
        if key not in _KEYS:
            raise PushSpecError(f"push key {key!r} is unknown; allowed: t, fx, fy, dur")
        if key in values:
            raise PushSpecError(f"push key {key!r} given twice in {spec!r}")
        try:
            values[key] = float(val)
        except ValueError:
            raise PushSpecError(f"push {key}={val!r} is not a number") from None
    if "t" not in values:
        raise PushSpecError(f"push spec {spec!r} needs a start time t=...")
    return Push(**values)


def push_rows_force(pushes, time):
    """World-frame force (fx, fy) (N), shape (..., 2), at `time` (s) of push rows
    (..., P, 4) = (t0 s, fx N, fy N, dur s); rows with t0 = inf never act."""
    from lmpc_jax._xp import namespace

    xp = namespace(pushes)
    active = (time >= pushes[..., 0]) & (time < pushes[..., 0] + pushes[..., 3])
    return xp.sum(xp.where(active[..., None], pushes[..., 1:3], 0.0), axis=-2)


def push_force(pushes, time: float) -> np.ndarray:
    """Total world-frame force (fx, fy, 0) of the pushes acting at `time`."""
    f = np.zeros(3)
    for p in pushes:
        fx, fy = p.force_at(time)
        f[0] += fx
        f[1] += fy
    return f
