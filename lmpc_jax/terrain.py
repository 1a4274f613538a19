"""Terrain tracks: piecewise-planar slopes along x, as arrays the controller and physics share.

A track is a sequence of segments ``(slope_deg, length_m)`` starting at x = 0, z = 0, flat
before x = 0 and after the last segment. Positive slopes rise in +x (incline).

Contact model: each foot touches its own *support patch*, a plane geom on a mocap body
that is placed, every physics substep, on the track's tangent plane under that foot
(for flat soles spanning a kink, the plane the sole rests on: `support_plane`).
For point feet on a piecewise-planar track this is the track itself (up to the foot
radius at a kink), costs one plane contact per foot whatever the track's length, and
lets one compiled model simulate any number of different tracks at once: a track is
data (breakpoint arrays), not model geometry. Rendering models add the track's boxes
as visual-only geoms (`add_track_visual`).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

import numpy as np

from lmpc_jax._xp import namespace

#: largest slope a track may have (deg); beyond this the support-plane model and the
#: gait constants are meaningless (and a 45 deg face is a wall for these robots).
MAX_SLOPE_DEG = 35.0
#: largest total length of a track's segments (m).
MAX_TRACK_LENGTH_M = 1000.0
#: most segments a track may have.
MAX_SEGMENTS = 64


class TrackSpecError(ValueError):
    """A malformed or out-of-range track specification."""


@dataclass(frozen=True)
class Track:
    """A terrain track: segments of (slope_deg, length_m) from x = 0; flat beyond."""

    segments: tuple[tuple[float, float], ...]

    def __post_init__(self):
        validate_segments(self.segments)

    @property
    def length(self) -> float:
        return float(sum(L for _, L in self.segments))

    def spec(self) -> str:
        return ",".join(f"{s:g}:{L:g}" for s, L in self.segments)


def validate_segments(segments) -> None:
    if len(segments) == 0:
        raise TrackSpecError("a track needs at least one segment 'slope_deg:length_m'")
    if len(segments) > MAX_SEGMENTS:
        raise TrackSpecError(f"a track has at most {MAX_SEGMENTS} segments, got {len(segments)}")
    total = 0.0
    for i, seg in enumerate(segments):
        if len(seg) != 2:
            raise TrackSpecError(f"segment {i} must be (slope_deg, length_m), got {seg!r}")
        s, L = float(seg[0]), float(seg[1])
        if not math.isfinite(s) or abs(s) > MAX_SLOPE_DEG:
            raise TrackSpecError(
                f"segment {i}: slope {seg[0]!r} deg is not allowed; use a finite slope "
                f"within +-{MAX_SLOPE_DEG:g} deg"
            )
        if not math.isfinite(L) or L <= 0:
            raise TrackSpecError(
                f"segment {i}: length {seg[1]!r} m is not allowed; use a finite length > 0"
            )
        total += L
    if total > MAX_TRACK_LENGTH_M:
        raise TrackSpecError(
            f"track length {total:g} m exceeds the maximum of {MAX_TRACK_LENGTH_M:g} m"
        )


_NUM = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?"
# ASCII only: Python's \d and float() also take other scripts' digits ("１３:４")
_SEG_RE = re.compile(rf"^[ \t]*({_NUM})[ \t]*:[ \t]*({_NUM})[ \t]*$", re.ASCII)


def parse_track(spec: str) -> Track:
    """Parse ``"0:2,13:4,0:3,-13:4,0:3"`` (slope_deg:length_m, comma-separated)."""
    if not isinstance(spec, str) or not spec.strip():
        raise TrackSpecError(
            f"track spec {spec!r} is empty; expected 'slope_deg:length_m,...' e.g. '0:2,13:4,0:3'"
        )
    if spec.count(",") >= MAX_SEGMENTS:
        raise TrackSpecError(
            f"a track has at most {MAX_SEGMENTS} segments, got {spec.count(',') + 1}"
        )
    segments = []
    for i, part in enumerate(spec.split(",")):
        m = _SEG_RE.match(part)
        if m is None:
            raise TrackSpecError(
                f"track segment {i} {part[:40]!r} is malformed; expected 'slope_deg:length_m' "
                "with numbers (ASCII digits), e.g. '13:4'"
            )
        segments.append((float(m.group(1)), float(m.group(2))))
    return Track(tuple(segments))


def breakpoints(track: Track, n_segments: int | None = None) -> dict[str, np.ndarray]:
    """Breakpoint arrays of a track, padded with zero-length flat segments.

    Returns ``{"x": (K+1,), "z": (K+1,), "slope": (K,)}`` in metres and radians.
    """
    segs = list(track.segments)
    k = len(segs) if n_segments is None else n_segments
    if k < len(segs):
        raise TrackSpecError(f"track has {len(segs)} segments, more than the {k} allowed here")
    x = [0.0]
    z = [0.0]
    slope = []
    for s_deg, L in segs:
        a = math.radians(s_deg)
        x.append(x[-1] + L * math.cos(a))
        z.append(z[-1] + L * math.sin(a))
        slope.append(a)
    while len(slope) < k:
        x.append(x[-1])
        z.append(z[-1])
        slope.append(0.0)
    return {
        "x": np.asarray(x, np.float64),
        "z": np.asarray(z, np.float64),
        "slope": np.asarray(slope, np.float64),
    }


def stack_tracks(tracks, n_segments: int | None = None) -> dict[str, np.ndarray]:
    """Breakpoints of several tracks padded to a common segment count, stacked on axis 0."""
    k = max(len(t.segments) for t in tracks) if n_segments is None else n_segments
    bps = [breakpoints(t, k) for t in tracks]
    return {name: np.stack([b[name] for b in bps]) for name in bps[0]}


def _segment(track_bp, x):
    """Index of the segment under x: -1 before the track, K after it; broadcasts a batch.

    The track's leading (batch) dims must match x's leading dims; x may have extra
    trailing dims (e.g. one entry per foot).
    """
    xp = namespace(track_bp["x"], x)
    xb = track_bp["x"]
    x = xp.asarray(x)
    if xb.ndim == 1:  # one track (also inside vmap): a binary search, same semantics
        return xp.searchsorted(xb, x, side="right") - 1, xb, 0
    extra = x.ndim - (xb.ndim - 1)
    xb_e = xb.reshape(xb.shape[:-1] + (1,) * extra + xb.shape[-1:])
    return xp.sum((x[..., None] >= xb_e).astype(xp.int32), axis=-1) - 1, xb_e, extra


def _gather(arr, idx, extra, xp):
    arr_e = arr.reshape(arr.shape[:-1] + (1,) * extra + arr.shape[-1:])
    arr_e = xp.broadcast_to(arr_e, idx.shape + arr.shape[-1:])
    return xp.take_along_axis(arr_e, idx[..., None], axis=-1)[..., 0]


def height(track_bp, x):
    """Terrain height z (m) at horizontal position x (m); flat outside the segments.

    Works on one track (breakpoints (K+1,)) or a batch ((B, K+1) with x of (B, ...)).
    """
    xp = namespace(track_bp["x"], x)
    x = xp.asarray(x)
    if track_bp["x"].ndim == 1:  # one track: linear interpolation, flat outside
        return xp.interp(x, track_bp["x"], track_bp["z"])
    i, _, extra = _segment(track_bp, x)
    k = track_bp["slope"].shape[-1]
    ic = xp.clip(i, 0, k - 1)
    x0 = _gather(track_bp["x"], ic, extra, xp)
    x1 = _gather(track_bp["x"], ic + 1, extra, xp)
    z0 = _gather(track_bp["z"], ic, extra, xp)
    z1 = _gather(track_bp["z"], ic + 1, extra, xp)
    span = x1 - x0
    inside = z0 + (x - x0) * (z1 - z0) / xp.where(span > 0, span, 1.0)
    z_first = _gather(track_bp["z"], xp.zeros_like(i), extra, xp)
    z_last = _gather(track_bp["z"], xp.full_like(i, k), extra, xp)
    return xp.where(i < 0, z_first, xp.where(i >= k, z_last, inside))


def slope_at(track_bp, x):
    """Slope (rad, positive uphill in +x) of the segment under x; 0 outside the track."""
    xp = namespace(track_bp["x"], x)
    x = xp.asarray(x)
    i, _, extra = _segment(track_bp, x)
    k = track_bp["slope"].shape[-1]
    if extra == 0 and track_bp["x"].ndim == 1:
        s = xp.take(track_bp["slope"], xp.clip(i, 0, k - 1))
        return xp.where((i >= 0) & (i < k), s, 0.0)
    s = _gather(track_bp["slope"], xp.clip(i, 0, k - 1), extra, xp)
    return xp.where((i >= 0) & (i < k), s, 0.0)


def patch_pose(track_bp, x):
    """Pose of the support plane under horizontal position x.

    Returns ``(pos, quat)``: pos (..., 3) a point of the terrain at x, quat (..., 4) the
    (w, x, y, z) rotation about y that tilts a z-up plane to the local slope.
    """
    xp = namespace(track_bp["x"], x)
    z = height(track_bp, x)
    a = slope_at(track_bp, x)
    zeros = xp.zeros_like(z)
    pos = xp.stack([x, zeros, z], axis=-1)
    # rising in +x is a rotation of -a about +y
    quat = xp.stack([xp.cos(-a / 2), zeros, xp.sin(-a / 2), zeros], axis=-1)
    return pos, quat


def support_plane(track_bp, x, half_length: float = 0.0):
    """The plane a flat sole of `half_length` (m, along x) centred at x rests on.

    Returns ``(pos, quat, pitch)`` like `patch_pose`, plus the plane's pitch (rad, positive
    uphill): the plane through the terrain under the heel and the toe (x -+ half_length),
    lifted onto any ridge between them. Where no kink lies under the sole this is the
    segment's plane (`patch_pose`, `slope_at`, up to rounding); over a valley a rigid sole
    rests on heel and toe, over a ridge on the ridge. The plane turns continuously as a
    foot walks over a kink instead of jumping by the slope change (which would lift or
    drop a flat foot's heel by up to half_length x tan(change)). half_length 0 (point or
    round feet): exactly `patch_pose` and `slope_at`.

    Works on one track or a batch, with x shaped as for `height` (e.g. (B, legs)); written
    as sums over the segments (no gathers), as it runs every physics substep.
    """
    if half_length == 0.0:
        pos, quat = patch_pose(track_bp, x)
        return pos, quat, slope_at(track_bp, x)
    xp = namespace(track_bp["x"], x)
    x = xp.asarray(x)
    h = float(half_length)
    xb, zb = track_bp["x"], track_bp["z"]
    extra = x.ndim - (xb.ndim - 1)
    shape = xb.shape[:-1] + (1,) * extra + xb.shape[-1:]
    xk, zk = xb.reshape(shape), zb.reshape(shape)
    x0, dx = xk[..., :-1], xk[..., 1:] - xk[..., :-1]
    grade = xp.where(dx > 0, (zk[..., 1:] - zk[..., :-1]) / xp.where(dx > 0, dx, 1.0), 0.0)
    lo, hi = (x - h)[..., None], (x + h)[..., None]

    def ground(u):  # the track's height at u (..., 1): flat before and after it
        return zk[..., 0] + xp.sum(grade * xp.clip(u - x0, 0.0, dx), axis=-1)

    za, zb_ = ground(lo), ground(hi)
    s = (zb_ - za) / (2.0 * h)
    under = (xk > lo) & (xk < hi)
    chord = za[..., None] + s[..., None] * (xk - lo)
    lift = xp.max(xp.where(under, zk - chord, 0.0), axis=-1)
    z = za + s * h + xp.maximum(lift, 0.0)
    a = xp.arctan(s)
    zeros = xp.zeros_like(z)
    pos = xp.stack([x, zeros, z], axis=-1)
    quat = xp.stack([xp.cos(-a / 2), zeros, xp.sin(-a / 2), zeros], axis=-1)
    return pos, quat, a


def add_track_visual(
    spec,
    track: Track,
    thickness: float = 0.4,
    width: float = 1.2,
    before: float = 5.0,
    after: float = 20.0,
) -> None:
    """Add the track's segments to an MjSpec as visual-only boxes (no collisions)."""
    import mujoco

    bp = breakpoints(track)
    xs, zs = list(bp["x"]), list(bp["z"])
    pieces = [(xs[0] - before, zs[0], xs[0], zs[0])]
    pieces += [(xs[i], zs[i], xs[i + 1], zs[i + 1]) for i in range(len(xs) - 1)]
    pieces.append((xs[-1], zs[-1], xs[-1] + after, zs[-1]))
    for j, (x0, z0, x1, z1) in enumerate(pieces):
        length = math.hypot(x1 - x0, z1 - z0)
        if length <= 0:
            continue
        a = math.atan2(z1 - z0, x1 - x0)
        n = (-math.sin(a), math.cos(a))  # upward normal of the segment
        cx = (x0 + x1) / 2 - n[0] * thickness / 2
        cz = (z0 + z1) / 2 - n[1] * thickness / 2
        shade = 0.45 + 0.25 * min(abs(a) / math.radians(20), 1.0)
        spec.worldbody.add_geom(
            name=f"track_{j}",
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=[length / 2, width / 2, thickness / 2],
            pos=[cx, 0.0, cz],
            quat=[math.cos(-a / 2), 0.0, math.sin(-a / 2), 0.0],
            contype=0,
            conaffinity=0,
            rgba=[shade, 0.55, 0.45, 1.0],
        )


def segment_planes(track_bp):
    """The track's planes as (pos, quat) tables: (..., K+2, 3) and (..., K+2, 4).

    Entry 0 is the flat before the track, 1..K the segments, K+1 the flat after it; entry
    `segment_index(x)` is the plane under x (a plane is the same whichever of its points
    is the pose's position, so this equals `patch_pose`).
    """
    xp = namespace(track_bp["x"])
    xb, zb, sl = track_bp["x"], track_bp["z"], track_bp["slope"]
    x0 = xp.concatenate([xb[..., :1], xb[..., :-1], xb[..., -1:]], axis=-1)
    z0 = xp.concatenate([zb[..., :1], zb[..., :-1], zb[..., -1:]], axis=-1)
    zero = xp.zeros_like(xb[..., :1])
    a = xp.concatenate([zero, sl, zero], axis=-1)
    pos = xp.stack([x0, xp.zeros_like(x0), z0], axis=-1)
    quat = xp.stack([xp.cos(-a / 2), xp.zeros_like(a), xp.sin(-a / 2), xp.zeros_like(a)], -1)
    return pos, quat


def kinks(track_bp):
    """The breakpoints (..., K+1) where the slope changes; inf at the others (where two
    segments of the same slope meet, or padding): only there can a patch change."""
    xp = namespace(track_bp["x"])
    sl = track_bp["slope"]
    zero = xp.zeros_like(sl[..., :1])
    before = xp.concatenate([zero, sl], axis=-1)
    after = xp.concatenate([sl, zero], axis=-1)
    return xp.where(before != after, track_bp["x"], xp.inf)


def segment_index(track_bp, x):
    """Index into `segment_planes` of the plane under x: 0 before the track, K+1 after."""
    i, _, _ = _segment(track_bp, x)
    k = track_bp["slope"].shape[-1]
    xp = namespace(track_bp["x"], x)
    return xp.clip(i + 1, 0, k + 1)
