"""Training tracks: incline / plateau / decline from the paper's slope set, and start positions.

A pool of tracks is built once (numpy, seeded); each ARS iteration samples tracks from it
and a start position along each (inside the jitted iteration).
"""

from __future__ import annotations

import dataclasses
import functools
import math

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
    """start position along the track, relative to the beginning of the run-up (m; at most
    where the pool's shortest track ends: shortest_end_m)"""
    include_flat: bool = False
    """also train on flat ground (the paper does not)"""
    random_tracks: str | None = None
    """also train on random tracks 'random:SLOPE_MAX_DEG:SEG_MIN_M:SEG_MAX_M[:KEY=VALUE...]'
    (a 1 m run-up, then slopes and lengths uniform in the ranges; keys stairs=P, rough=P,
    roll=DEG, rise=M, run=M, steps=N, amp=M mix in stairs, rough ground and cross-slopes;
    see lmpc_jax.stats.RandomTracks), drawn with `seed`"""
    random_count: int = 24
    """how many random tracks join the pool (only with random_tracks)"""
    random_cover_s: float = 12.0
    """random tracks cover a walk of this long at 2 m/s (s; only with random_tracks)"""
    seed: int = 0
    terrain: str = "patches"
    """how the robot touches the tracks: patches (a support plane under each foot) or
    geometry (the tracks' real pieces as boxes, every body colliding: world.terrain_window)"""

    def __post_init__(self):
        # limits no real use reaches (the recipes: 3 slopes x 2 orders x 4 variants)
        max_slopes, max_variants, max_pool = 100, 1000, 10_000
        if self.terrain not in ("patches", "geometry"):
            raise ValueError(f"terrain={self.terrain!r} is not allowed; use patches or geometry")
        if len(self.slopes_deg) > max_slopes:
            raise ValueError(
                f"tracks.slopes_deg has {len(self.slopes_deg)} values; at most {max_slopes}"
            )
        for s in self.slopes_deg:
            if not np.isfinite(s) or not 0 <= s <= terrain.MAX_SLOPE_DEG:
                raise ValueError(
                    f"training slope {s!r} deg must be within 0..{terrain.MAX_SLOPE_DEG:g} "
                    "(a magnitude: each slope is walked incline-first and decline-first)"
                )
        if not self.slopes_deg and not self.include_flat:
            raise ValueError("training needs at least one slope in slopes_deg or include_flat=True")
        lo_m = terrain.MIN_SEGMENT_M
        r = self.run_up_m
        if not (isinstance(r, (int, float, np.number)) and np.isfinite(r) and r >= lo_m):
            raise ValueError(
                f"tracks.run_up_m={r!r} is not allowed; use a finite length >= {lo_m:g} m"
            )
        for name in ("slope_length_m", "plateau_length_m"):
            lo, hi = getattr(self, name)
            if not (np.isfinite(lo) and np.isfinite(hi) and lo_m <= lo <= hi):
                raise ValueError(
                    f"tracks.{name}={(lo, hi)!r} is not allowed; use finite "
                    f"{lo_m:g} <= low <= high m"
                )
        longest = r + 2 * self.slope_length_m[1] + self.plateau_length_m[1] + TAIL_M
        if longest > terrain.MAX_TRACK_LENGTH_M:
            raise ValueError(
                f"training tracks of up to {longest:g} m (run_up_m + 2 x slope_length_m high "
                f"+ plateau_length_m high + 20 m of flat) exceed the maximum track length of "
                f"{terrain.MAX_TRACK_LENGTH_M:g} m"
            )
        lo, hi = self.start_range_m
        first, last = -terrain.MAX_START_BEFORE_M, terrain.MAX_TRACK_LENGTH_M
        if not (np.isfinite(lo) and np.isfinite(hi) and first <= lo <= hi <= last):
            raise ValueError(
                f"tracks.start_range_m={(lo, hi)!r} is not allowed; use finite "
                f"{first:g} <= low <= high <= {last:g} m (from the run-up's beginning)"
            )
        v = self.variants
        if isinstance(v, bool) or not isinstance(v, int) or not 1 <= v <= max_variants:
            raise ValueError(
                f"tracks.variants={v!r} is not allowed; use an integer in [1, {max_variants}]"
            )
        v = self.seed
        if isinstance(v, bool) or not isinstance(v, int) or not 0 <= v < 2**32:
            raise ValueError(f"tracks.seed={v!r} is not allowed; use an integer in [0, 2**32)")
        pool = 2 * len(self.slopes_deg) * self.variants + int(self.include_flat)
        if self.random_tracks is None:  # random_count / random_cover_s set: a no-op
            defaults = {f.name: f.default for f in dataclasses.fields(self)}
            for name in ("random_count", "random_cover_s"):
                v = getattr(self, name)
                if v != defaults[name]:
                    raise ValueError(
                        f"tracks.{name}={v!r} does nothing without tracks.random_tracks; give "
                        "--tracks.random-tracks random:SLOPE_MAX_DEG:SEG_MIN_M:SEG_MAX_M too, "
                        f"or leave it at its default {defaults[name]!r}"
                    )
        else:
            _random_spec(self.random_tracks)  # (its errors first: one line naming the part)
            n = self.random_count
            if isinstance(n, bool) or not isinstance(n, int) or not 1 <= n <= 1000:
                raise ValueError(
                    f"tracks.random_count={n!r} is not allowed; use an integer in [1, 1000]"
                )
            if not 1.0 <= self.random_cover_s <= 600.0:
                raise ValueError(
                    f"tracks.random_cover_s={self.random_cover_s!r} is not allowed; use [1, 600] s"
                )
            pool += self.random_count
        if pool > max_pool:
            raise ValueError(
                f"the training pool would hold {pool} tracks (2 x {len(self.slopes_deg)} "
                f"slopes x {self.variants} variants + flat + random_count); at most {max_pool}"
            )
        end = math.floor(shortest_end_m(self) * 1000) / 1000  # to the mm, as printed
        if self.start_range_m[1] > end:
            raise ValueError(
                f"tracks.start_range_m={self.start_range_m!r} reaches beyond the training "
                f"tracks; use {first:g} <= low <= high <= {end:g} m (the end of the shortest, "
                "from the run-up's beginning)"
            )


N_SEGMENTS = 5  # run-up, slope, plateau, slope, flat
#: the flat after a slope track's last slope, and the flat track (include_flat) (m)
TAIL_M, FLAT_M = 20.0, 50.0


def shortest_end_m(cfg: TrackConfig) -> float:
    """Where (m, from the run-up's beginning) the shortest track of the pool can end: a
    slope track of the steepest slope with every length at its low end, the flat track,
    the random tracks as drawn."""
    ends = [FLAT_M] if cfg.include_flat else []
    if cfg.slopes_deg:
        slopes = 2 * cfg.slope_length_m[0] * math.cos(math.radians(max(cfg.slopes_deg)))
        ends.append(cfg.run_up_m + slopes + cfg.plateau_length_m[0] + TAIL_M)
    ends += [t.end_x for t in _random_tracks(cfg)]
    return min(ends)


@functools.lru_cache(maxsize=16)
def _random_spec(spec: str):
    """`stats.parse_random_tracks` of tracks.random_tracks (parsed once per spec)."""
    from lmpc_jax.stats import parse_random_tracks

    return parse_random_tracks(spec, "tracks.random_tracks")


def _random_tracks(cfg: TrackConfig) -> tuple[terrain.Track, ...]:
    """The pool's random tracks (none without random_tracks), drawn with `seed`."""
    if cfg.random_tracks is None:
        return ()
    return _drawn(cfg.random_tracks, cfg.seed, cfg.random_cover_s, cfg.random_count)


@functools.lru_cache(maxsize=16)
def _drawn(spec: str, seed: int, cover_s: float, count: int) -> tuple[terrain.Track, ...]:
    """`count` random tracks of `spec` drawn with `seed`, once: TrackConfig's check of
    start_range_m (`shortest_end_m`) and `training_tracks` share them (the same draws)."""
    rng_r = np.random.default_rng([seed, 1])  # the TRAIN set (lmpc_jax.protocol)
    return tuple(_random_spec(spec).sample(rng_r, cover_s) for _ in range(count))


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
                            (0.0, TAIL_M),
                        )
                    )
                )
    if cfg.include_flat:
        tracks.append(terrain.Track(((0.0, FLAT_M),)))
    return [*tracks, *_random_tracks(cfg)]


def track_pool(cfg: TrackConfig) -> dict[str, np.ndarray]:
    """Stacked breakpoints (P, K+1) / (P, K) of the training tracks."""
    tracks = training_tracks(cfg)
    return terrain.stack_tracks(tracks, max(N_SEGMENTS, *(len(t.segments) for t in tracks)))


def steepest(pool) -> np.ndarray:
    """The steepest |slope| (rad) of each pool track, (P,) (risers excluded: pi/2)."""
    a = np.abs(np.asarray(pool["slope"], np.float64))
    return np.max(np.where(a < 0.5 * np.pi - 1e-9, a, 0.0), axis=-1)


def sample_tracks(key, pool, shape, start_range, slope_limit=None):
    """Sample tracks from the pool with random start positions: breakpoints of `shape`.

    The robot always starts at x = 0: a start position u along the track is the track
    shifted by -u. slope_limit (rad, may be traced): draw only tracks whose steepest
    segment is within it, uniformly (the gentlest tracks when none is); None: every
    track, the draws of a run without a curriculum.
    """
    import jax
    import jax.numpy as jnp

    k1, k2 = jax.random.split(key)
    n_pool = pool["x"].shape[0]
    if slope_limit is None:
        idx = jax.random.randint(k1, shape, 0, n_pool)
    else:
        steep = jnp.asarray(steepest(pool), jnp.float32)
        allowed = steep <= jnp.maximum(jnp.asarray(slope_limit, jnp.float32), jnp.min(steep))
        logits = jnp.where(allowed, 0.0, -jnp.inf)
        idx = jax.random.categorical(k1, logits, shape=tuple(shape))
    start = jax.random.uniform(k2, shape, minval=start_range[0], maxval=start_range[1])
    x = jnp.asarray(pool["x"])[idx] - start[..., None]
    # every array of the pool (z, slope; roll where the pool has cross-slopes)
    return {"x": x, **{k: jnp.asarray(v)[idx] for k, v in pool.items() if k != "x"}}
