"""Training tracks: incline / plateau / decline from the paper's slope set, and start positions.

A pool of tracks is built once (numpy, seeded); each ARS iteration samples tracks from it
and a start position along each (inside the jitted iteration).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from lmpc_jax import terrain


@dataclasses.dataclass(frozen=True)
class TrackConfig:
    """How training tracks are made."""

    slopes_deg: tuple[float, ...] = (7.0, 11.0, 13.0)
    """slope magnitudes (deg); each is used incline-first and decline-first"""
    run_up_m: float = 1.5
    """flat run-up before the first slope (m)"""
    slope_length_m: tuple[float, float] = (2.0, 4.0)
    """range of each sloped segment's length (m)"""
    plateau_length_m: tuple[float, float] = (1.5, 3.0)
    """range of the plateau's length (m)"""
    variants: int = 4
    """tracks per (slope, order) with different lengths"""
    start_range_m: tuple[float, float] = (-1.0, 1.2)
    """start position along the track, relative to the beginning of the run-up (m)"""
    include_flat: bool = False
    """also train on flat ground (the paper does not)"""
    seed: int = 0

    def __post_init__(self):
        for s in self.slopes_deg:
            if not np.isfinite(s) or not 0 <= abs(s) <= terrain.MAX_SLOPE_DEG:
                raise ValueError(
                    f"training slope {s!r} deg must be within 0..{terrain.MAX_SLOPE_DEG:g}"
                )
        if not self.slopes_deg and not self.include_flat:
            raise ValueError("training needs at least one slope in slopes_deg or include_flat=True")
        for name in ("slope_length_m", "plateau_length_m"):
            lo, hi = getattr(self, name)
            if not (np.isfinite(lo) and np.isfinite(hi) and 0 < lo <= hi):
                raise ValueError(f"{name}={(lo, hi)!r} must be 0 < low <= high (m)")
        if self.variants < 1:
            raise ValueError(f"variants={self.variants!r} must be >= 1")


N_SEGMENTS = 5  # run-up, slope, plateau, slope, flat


def training_tracks(cfg: TrackConfig) -> list[terrain.Track]:
    rng = np.random.default_rng(cfg.seed)
    tracks = []
    for s in cfg.slopes_deg:
        for sign in (1.0, -1.0):
            for _ in range(cfg.variants):
                l1 = rng.uniform(*cfg.slope_length_m)
                lp = rng.uniform(*cfg.plateau_length_m)
                l2 = rng.uniform(*cfg.slope_length_m)
                tracks.append(
                    terrain.Track(
                        (
                            (0.0, cfg.run_up_m),
                            (sign * s, l1),
                            (0.0, lp),
                            (-sign * s, l2),
                            (0.0, 20.0),
                        )
                    )
                )
    if cfg.include_flat:
        tracks.append(terrain.Track(((0.0, 50.0),)))
    return tracks


def track_pool(cfg: TrackConfig) -> dict[str, np.ndarray]:
    """Stacked breakpoints (P, K+1) / (P, K) of the training tracks."""
    return terrain.stack_tracks(training_tracks(cfg), N_SEGMENTS)


def sample_tracks(key, pool, shape, start_range):
    """Sample tracks from the pool with random start positions: breakpoints of `shape`.

    The robot always starts at x = 0: a start position u along the track is the track
    shifted by -u.
    """
    import jax
    import jax.numpy as jnp

    k1, k2 = jax.random.split(key)
    n_pool = pool["x"].shape[0]
    idx = jax.random.randint(k1, shape, 0, n_pool)
    start = jax.random.uniform(k2, shape, minval=start_range[0], maxval=start_range[1])
    x = jnp.asarray(pool["x"])[idx] - start[..., None]
    return {"x": x, "z": jnp.asarray(pool["z"])[idx], "slope": jnp.asarray(pool["slope"])[idx]}
