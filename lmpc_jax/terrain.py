"""Terrain tracks: piecewise-planar ground along x, as arrays the controller and physics share.

A track is a sequence of segments ``(slope_deg, length_m)`` starting at x = 0, z = 0, flat
before x = 0 and after the last segment. Positive slopes rise in +x (incline). A segment
may carry a cross-slope (`Track.rolls`, deg; positive: the +y side is higher), and a
*riser* is a vertical segment (slope exactly +-90 deg, length = its rise): stairs are
risers and flat treads, rough ground is short facets (see `parse_track` for the spec).

Contact model (`lmpc_jax.world`): either each foot touches its own *support patch*, a
plane geom on a mocap body placed, every physics substep, on the track's tangent plane
under that foot (for flat soles spanning a kink, the plane the sole rests on:
`support_plane`); or the track's real segments as a sliding window of mocap boxes
(`world/terrain_window.py`) that every body collides with. Either way one compiled model
simulates any number of different tracks at once: a track is data (breakpoint arrays),
not model geometry. Rendering models add the track's boxes as visual-only geoms
(`add_track_visual`); `add_track_collision` compiles them as static collision boxes.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field

import numpy as np

from lmpc_jax._xp import namespace

#: largest slope a track may have (deg); beyond this the support-plane model and the
#: gait constants are meaningless (and a 45 deg face is a wall for these robots).
MAX_SLOPE_DEG = 35.0
#: largest cross-slope (roll) of a segment (deg)
MAX_ROLL_DEG = 25.0
#: largest stair rise (m); terrain boxes are thicker than this (world/terrain_window.py)
MAX_RISE_M = 0.3
#: tread length range of stairs (m)
MIN_RUN_M, MAX_RUN_M = 0.05, 10.0
#: most steps of one stairs item
MAX_STEPS = 100
#: largest amplitude of rough ground (m)
MAX_ROUGH_M = 0.1
#: horizontal length of one rough-ground facet (m)
ROUGH_FACET_M = 0.25
#: shortest slope segment of a track spec (m, along the slope; `parse_track`). Tracks made
#: in code may have shorter pieces (random tracks' last segment is cut to the length limit;
#: breakpoints are padded with zero-length segments)
MIN_SEGMENT_M = 0.01
#: smallest stair rise (m, |rise|); a lower step is no step for these robots, and a
#: riser of a nanometre is a rounding error, not terrain
MIN_RISE_M = 0.001
#: how far before a track's beginning (m) the robot may start (--start-x)
MAX_START_BEFORE_M = 20.0
#: largest total length of a track's segments (m).
MAX_TRACK_LENGTH_M = 1000.0
#: most comma-separated items of a track spec (and segments of a plain slope track).
MAX_SEGMENTS = 64
#: most segments a track may have once stairs and rough ground are expanded
MAX_PIECES = 1024
#: the slope (deg) of a riser
RISER_DEG = 90.0


#: a start this little beyond the track's end (m) is the end (its rounding error)
START_X_TOL_M = 1e-6


class TrackSpecError(ValueError):
    """A malformed or out-of-range track specification."""


@dataclass(frozen=True)
class Track:
    """A terrain track: segments of (slope_deg, length_m) from x = 0; flat beyond.

    rolls: each segment's cross-slope (deg, +y side higher), empty for none. A segment
    of slope exactly +-90 deg is a riser (vertical, length = rise). source: the spec the
    track was parsed from (kept for `spec`).
    """

    segments: tuple[tuple[float, float], ...]
    rolls: tuple[float, ...] = ()
    source: str | None = field(default=None, compare=False)
    #: where the robot starts (m along x from the track's beginning); the breakpoints are
    #: shifted by -start_x, as the robot always starts at x = 0
    start_x: float = 0.0

    def __post_init__(self):
        validate_segments(self.segments, self.rolls)
        lo, hi = -MAX_START_BEFORE_M, self.end_x
        x = self.start_x
        if isinstance(x, (int, float)) and math.isfinite(x) and hi < x <= hi + START_X_TOL_M:
            # the end as the user reads it (stairs:10:0.04:0.3 ends at 2.9999999999999996)
            object.__setattr__(self, "start_x", hi)
            x = hi
        if not (isinstance(x, (int, float)) and math.isfinite(x) and lo <= x <= hi):
            raise TrackSpecError(
                f"--start-x {x!r} is not allowed on this track; use {lo:g} <= X <= {hi:g} m "
                "(from the flat before it to the track's end)"
            )

    @property
    def end_x(self) -> float:
        """Horizontal extent (m) of the segments from the track's beginning."""
        return float(
            sum(
                0.0 if abs(s) == RISER_DEG else L * math.cos(math.radians(s))
                for s, L in self.segments
            )
        )

    def starting_at(self, start_x: float) -> Track:
        """The same track with the robot starting at start_x (m, validated)."""
        return Track(self.segments, self.rolls, self.source, float(start_x))

    @property
    def length(self) -> float:
        return float(sum(L for _, L in self.segments))

    @property
    def has_roll(self) -> bool:
        return any(r != 0.0 for r in self.rolls)

    def spec(self) -> str:
        """A spec that parses back to this track (the parsed one if it has a source)."""
        if self.source is not None:
            return self.source
        rolls = self.rolls or (0.0,) * len(self.segments)
        parts, i = [], 0
        while i < len(self.segments):
            s, L = self.segments[i]
            if abs(s) == RISER_DEG:  # a riser and the tread after it: one stairs step
                rise = math.copysign(L, s)
                nxt = self.segments[i + 1] if i + 1 < len(self.segments) else None
                if nxt is not None and nxt[0] == 0.0 and MIN_RUN_M <= nxt[1] <= MAX_RUN_M:
                    parts.append(f"stairs:1:{rise:.17g}:{nxt[1]:.17g}")
                    i += 2
                    continue
                parts.append(f"stairs:1:{rise:.17g}:{MIN_RUN_M:g}")  # cannot happen from specs
                i += 1
                continue
            r = rolls[i]
            parts.append(f"{s:g}:{L:g}" if r == 0.0 else f"{s:g}:{L:g}:{r:g}")
            i += 1
        return ",".join(parts)


def validate_segments(segments, rolls=()) -> None:
    if len(segments) == 0:
        raise TrackSpecError("a track needs at least one segment 'slope_deg:length_m'")
    if len(segments) > MAX_PIECES:
        raise TrackSpecError(
            f"a track has at most {MAX_PIECES} segments (stairs and rough ground expanded), "
            f"got {len(segments)}"
        )
    if rolls and len(rolls) != len(segments):
        raise TrackSpecError(f"rolls has {len(rolls)} entries for {len(segments)} segments")
    total = 0.0
    for i, seg in enumerate(segments):
        if len(seg) != 2:
            raise TrackSpecError(f"segment {i} must be (slope_deg, length_m), got {seg!r}")
        s, L = float(seg[0]), float(seg[1])
        riser = abs(s) == RISER_DEG
        if not riser and (not math.isfinite(s) or abs(s) > MAX_SLOPE_DEG):
            raise TrackSpecError(
                f"segment {i}: slope {seg[0]!r} deg is not allowed; use a finite slope "
                f"within +-{MAX_SLOPE_DEG:g} deg (vertical steps: 'stairs:n:rise_m:run_m')"
            )
        if not math.isfinite(L) or L <= 0:
            raise TrackSpecError(
                f"segment {i}: length {seg[1]!r} m is not allowed; use a finite length > 0"
            )
        if riser and not MIN_RISE_M <= L <= MAX_RISE_M:
            raise TrackSpecError(
                f"segment {i}: a riser of {L!r} m is not allowed; rises are "
                f"{MIN_RISE_M:g}..{MAX_RISE_M:g} m"
            )
        if rolls:
            r = float(rolls[i])
            if not math.isfinite(r) or abs(r) > MAX_ROLL_DEG or (riser and r != 0.0):
                raise TrackSpecError(
                    f"segment {i}: roll {rolls[i]!r} deg is not allowed; use a finite roll "
                    f"within +-{MAX_ROLL_DEG:g} deg (none on risers)"
                )
        total += L
    if total > MAX_TRACK_LENGTH_M:
        raise TrackSpecError(
            f"track length {total:g} m exceeds the maximum of {MAX_TRACK_LENGTH_M:g} m"
        )


_NUM = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?"
_INT = r"[+]?\d+"
_W = r"[ \t]*"
# ASCII only: Python's \d and float() also take other scripts' digits ("１３:４")
_SEG_RE = re.compile(rf"^{_W}({_NUM}){_W}:{_W}({_NUM}){_W}(?::{_W}({_NUM}){_W})?$", re.ASCII)
_STAIRS_RE = re.compile(
    rf"^{_W}stairs{_W}:{_W}({_INT}){_W}:{_W}({_NUM}){_W}:{_W}({_NUM}){_W}$", re.ASCII
)
_ROUGH_RE = re.compile(
    rf"^{_W}rough{_W}:{_W}({_NUM}){_W}:{_W}({_NUM}){_W}:{_W}({_INT}){_W}$", re.ASCII
)
TRACK_HELP = (
    "expected comma-separated 'slope_deg:length_m[:roll_deg]', 'stairs:n:rise_m:run_m' or "
    "'rough:length_m:amplitude_m:seed' (ASCII numbers), e.g. '0:2,13:4:5,stairs:10:0.04:0.3'"
)


def stairs_segments(n: int, rise: float, run: float, where: str = "stairs"):
    """n steps of a riser of `rise` (m, negative: down) and a flat tread of `run` (m)."""
    if not 1 <= n <= MAX_STEPS:
        raise TrackSpecError(f"{where}: {n!r} steps is not allowed; use 1..{MAX_STEPS}")
    if not (math.isfinite(rise) and MIN_RISE_M <= abs(rise) <= MAX_RISE_M):
        raise TrackSpecError(
            f"{where}: rise {rise!r} m is not allowed; use {MIN_RISE_M:g} <= |rise| <= "
            f"{MAX_RISE_M:g} m (negative: down)"
        )
    if not (math.isfinite(run) and MIN_RUN_M <= run <= MAX_RUN_M):
        raise TrackSpecError(
            f"{where}: run {run!r} m is not allowed; use {MIN_RUN_M:g}..{MAX_RUN_M:g} m"
        )
    riser = (math.copysign(RISER_DEG, rise), abs(rise))
    return [riser, (0.0, run)] * n


#: longest rough ground of one track (m): its facets are segments (MAX_PIECES)
MAX_ROUGH_LENGTH_M = MAX_PIECES * ROUGH_FACET_M


def rough_segments(length: float, amplitude: float, seed: int, where: str = "rough"):
    """Uneven ground: facets of ROUGH_FACET_M (m, horizontal) whose ends are at heights
    uniform in +-amplitude (m) about the start height, drawn from default_rng(seed); it
    starts and ends at the start height. Deterministic from (length, amplitude, seed).
    A facet is never steeper than MAX_SLOPE_DEG: where two draws in a row would make it
    so (amplitudes above about 8.7 cm), the second is moved towards the first until it is
    not (below that amplitude no draw is moved)."""
    if not (math.isfinite(length) and ROUGH_FACET_M <= length <= MAX_ROUGH_LENGTH_M):
        raise TrackSpecError(
            f"{where}: length {length!r} m is not allowed; use "
            f"{ROUGH_FACET_M:g}..{MAX_ROUGH_LENGTH_M:g} m (a track has at most {MAX_PIECES} "
            f"segments, and rough ground is facets of {ROUGH_FACET_M:g} m)"
        )
    if not (math.isfinite(amplitude) and 0.0 <= amplitude <= MAX_ROUGH_M):
        raise TrackSpecError(
            f"{where}: amplitude {amplitude!r} m is not allowed; use 0..{MAX_ROUGH_M:g} m"
        )
    if not 0 <= seed < 2**63:
        raise TrackSpecError(f"{where}: seed {seed!r} is not allowed; use 0..2^63-1")
    n = max(1, int(round(length / ROUGH_FACET_M)))
    amplitude = abs(amplitude)  # '-0'
    z = np.random.default_rng(seed).uniform(-amplitude, amplitude, n + 1)
    z[0] = z[-1] = 0.0
    dx = length / n
    # the steepest rise of a facet (m), a hair under MAX_SLOPE_DEG so that rounding of
    # the slope's atan2 stays inside the limit; the last facet (to 0) is always within it
    # (|z| <= MAX_ROUGH_M < dx tan(MAX_SLOPE_DEG) / 2 for facets of 0.25 m)
    dz_max = dx * math.tan(math.radians(MAX_SLOPE_DEG)) * (1.0 - 1e-9)
    for i in range(1, n):
        z[i] = min(max(z[i], z[i - 1] - dz_max), z[i - 1] + dz_max)
    return [
        (math.degrees(math.atan2(z[i + 1] - z[i], dx)), math.hypot(dx, z[i + 1] - z[i]))
        for i in range(n)
    ]


def parse_track(spec: str) -> Track:
    """Parse a track spec: comma-separated items, each one of

    - ``slope_deg:length_m`` (e.g. ``13:4``), ``slope_deg:length_m:roll_deg`` (a cross-
      slope, roll > 0: the +y side higher);
    - ``stairs:n:rise_m:run_m``: n steps of vertical risers and flat treads (rise < 0: down);
    - ``rough:length_m:amplitude_m:seed``: uneven ground, deterministic from the seed.

    Raises TrackSpecError with one line naming the bad item and what is allowed.
    """
    if not isinstance(spec, str) or not spec.strip():
        raise TrackSpecError(f"track spec {spec!r} is empty; {TRACK_HELP}")
    if spec.count(",") >= MAX_SEGMENTS:
        raise TrackSpecError(
            f"a track has at most {MAX_SEGMENTS} segments, got {spec.count(',') + 1}"
        )

    def typed(text: str) -> str:  # a number as typed, cut for the message
        return text if len(text) <= 40 else f"{text[:40]}... ({len(text)} characters)"

    segments, rolls = [], []
    for i, part in enumerate(spec.split(",")):
        where = f"track segment {i} {part[:40]!r}"
        m = _SEG_RE.match(part)
        if m is not None:
            s_txt, l_txt, r_txt = m.group(1), m.group(2), m.group(3)
            s, L = float(s_txt), float(l_txt)
            r = float(r_txt) if r_txt is not None else 0.0
            if not (math.isfinite(s) and abs(s) <= MAX_SLOPE_DEG):  # risers too (90)
                raise TrackSpecError(
                    f"{where}: slope {typed(s_txt)} deg is not allowed; use a finite slope "
                    f"within +-{MAX_SLOPE_DEG:g} deg (vertical steps: 'stairs:n:rise_m:run_m')"
                )
            if not (math.isfinite(L) and MIN_SEGMENT_M <= L <= MAX_TRACK_LENGTH_M):
                raise TrackSpecError(
                    f"{where}: length {typed(l_txt)} m is not allowed; use "
                    f"{MIN_SEGMENT_M:g}..{MAX_TRACK_LENGTH_M:g} m"
                )
            if not (math.isfinite(r) and abs(r) <= MAX_ROLL_DEG):
                raise TrackSpecError(
                    f"{where}: roll {typed(r_txt)} deg is not allowed; use a finite roll "
                    f"within +-{MAX_ROLL_DEG:g} deg"
                )
            segments.append((s, L))
            rolls.append(r)
            continue
        m = _STAIRS_RE.match(part)
        if m is not None:
            n_txt = m.group(1).lstrip("+").lstrip("0") or "0"
            if len(n_txt) > 3 or int(n_txt) > MAX_STEPS:  # (int() refuses 4300+ digits)
                raise TrackSpecError(
                    f"{where}: {typed(m.group(1))} steps is not allowed; use 1..{MAX_STEPS}"
                )
            n = int(n_txt)
            new = stairs_segments(n, float(m.group(2)), float(m.group(3)), where)
        else:
            m = _ROUGH_RE.match(part)
            if m is None:
                raise TrackSpecError(f"{where} is malformed; {TRACK_HELP}")
            seed_txt = m.group(3).lstrip("+").lstrip("0") or "0"
            if len(seed_txt) > 19 or int(seed_txt) >= 2**63:  # as typed, not 2**63
                raise TrackSpecError(
                    f"{where}: seed {typed(m.group(3))} is not allowed; use 0..2^63-1"
                )
            new = rough_segments(float(m.group(1)), float(m.group(2)), int(seed_txt), where)
        segments += new
        rolls += [0.0] * len(new)
        if len(segments) > MAX_PIECES:
            raise TrackSpecError(
                f"{where} expands to {len(new)} segments, {len(segments)} with the items "
                f"before it; a track has at most {MAX_PIECES} once stairs (2 per step) and "
                f"rough ground (one per {ROUGH_FACET_M:g} m) are expanded"
            )
    has_roll = any(r != 0.0 for r in rolls)
    return Track(tuple(segments), tuple(rolls) if has_roll else (), source=spec.strip())


def shifted(track_bp, start_x: float):
    """The breakpoints of a track with the robot starting at `start_x` (m along the track):
    the track shifted by -start_x (the robot always starts at x = 0)."""
    return {**track_bp, "x": track_bp["x"] - start_x}


def breakpoints(track: Track, n_segments: int | None = None) -> dict[str, np.ndarray]:
    """Breakpoint arrays of a track, padded with zero-length flat segments.

    Returns ``{"x": (K+1,), "z": (K+1,), "slope": (K,)}`` in metres and radians, plus
    ``"roll": (K,)`` (rad) for a track with cross-slopes. A riser is a segment with
    x[i+1] == x[i] exactly (slope +-pi/2).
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
        riser = abs(s_deg) == RISER_DEG
        x.append(x[-1] if riser else x[-1] + L * math.cos(a))
        z.append(z[-1] + math.copysign(L, s_deg) if riser else z[-1] + L * math.sin(a))
        slope.append(a)
    while len(slope) < k:
        x.append(x[-1])
        z.append(z[-1])
        slope.append(0.0)
    if track.start_x != 0.0:
        x = [v - track.start_x for v in x]
    out = {
        "x": np.asarray(x, np.float64),
        "z": np.asarray(z, np.float64),
        "slope": np.asarray(slope, np.float64),
    }
    if track.has_roll:
        roll = [math.radians(r) for r in track.rolls] + [0.0] * (k - len(segs))
        out["roll"] = np.asarray(roll, np.float64)
    return out


def stack_tracks(tracks, n_segments: int | None = None) -> dict[str, np.ndarray]:
    """Breakpoints of several tracks padded to a common segment count, stacked on axis 0."""
    k = max(len(t.segments) for t in tracks) if n_segments is None else n_segments
    bps = [breakpoints(t, k) for t in tracks]
    if any("roll" in b for b in bps):  # one pytree structure for the batch
        bps = [b if "roll" in b else {**b, "roll": np.zeros(k)} for b in bps]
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
    return pos, plane_quat(a, roll_at(track_bp, x) if "roll" in track_bp else None)


def plane_quat(pitch, roll=None):
    """(w, x, y, z) rotation (..., 4) of a z-up plane onto a segment of `pitch` (rad,
    rising in +x: a rotation of -pitch about +y) and cross-slope `roll` (rad, +y side
    higher: a rotation of +roll about the segment's own x axis); roll None: no roll."""
    xp = namespace(pitch)
    c1, s1 = xp.cos(-pitch / 2), xp.sin(-pitch / 2)
    zeros = xp.zeros_like(c1)
    if roll is None:
        return xp.stack([c1, zeros, s1, zeros], axis=-1)
    c2, s2 = xp.cos(roll / 2), xp.sin(roll / 2)
    return xp.stack([c1 * c2, c1 * s2, s1 * c2, -s1 * s2], axis=-1)


def roll_at(track_bp, x):
    """Cross-slope (rad, +y side higher) of the segment under x; 0 outside the track and
    on tracks without rolls."""
    xp = namespace(track_bp["x"], x)
    if "roll" not in track_bp:
        return xp.zeros_like(xp.asarray(x, dtype=track_bp["x"].dtype))
    return slope_at({**track_bp, "slope": track_bp["roll"]}, x)


def surface_height(track_bp, x, y, pitch, z_line):
    """Height (m) at (x, y) of a plane through the centreline point (x, 0, z_line) with
    `pitch` (rad) and the cross-slope of the track under x: z_line + y tan(roll)/cos(pitch).
    Exactly z_line on tracks without rolls."""
    if "roll" not in track_bp:
        return z_line
    xp = namespace(track_bp["x"], x)
    return z_line + y * xp.tan(roll_at(track_bp, x)) / xp.cos(pitch)


def ground_height(track_bp, x, y, z_line=None):
    """Height (m) of the terrain at (x, y) (numpy or jax arrays of one shape): the track's
    `height` at x, and on cross-slopes the rolled surface at y (`surface_height`).
    z_line: `height(track_bp, x)` if already computed. Exactly `height` on tracks without
    rolls."""
    z_line = height(track_bp, x) if z_line is None else z_line
    if "roll" not in track_bp:
        return z_line
    return surface_height(track_bp, x, y, slope_at(track_bp, x), z_line)


def _breakpoints_for(track_bp, x):
    """(xp, x, xk, zk): x as an array and the track's breakpoints x, z shaped to broadcast
    against x with a trailing segment axis (one track or a batch, x as for `height`)."""
    xp = namespace(track_bp["x"], x)
    x = xp.asarray(x)
    xb, zb = track_bp["x"], track_bp["z"]
    extra = x.ndim - (xb.ndim - 1)
    shape = xb.shape[:-1] + (1,) * extra + xb.shape[-1:]
    return xp, x, xb.reshape(shape), zb.reshape(shape)


def _chord(track_bp, x, h: float, risers: bool = True):
    """The terrain under a sole of half-length h (m) centred at x: (xp, x, xk, zk, lo, hi,
    za, zb) with x as an array, the breakpoints shaped for it (`_breakpoints_for`), the
    heel's and toe's x (lo, hi: x -+ h, with a trailing axis) and the track's height under
    them (za, zb). risers False: za, zb of the track with its risers taken out (each tread
    continues the previous one's level)."""
    xp, x, xk, zk = _breakpoints_for(track_bp, x)
    x0, dx = xk[..., :-1], xk[..., 1:] - xk[..., :-1]
    grade = xp.where(dx > 0, (zk[..., 1:] - zk[..., :-1]) / xp.where(dx > 0, dx, 1.0), 0.0)
    lo, hi = (x - h)[..., None], (x + h)[..., None]

    jump = xp.where(dx > 0, 0.0, zk[..., 1:] - zk[..., :-1])  # risers (0 elsewhere)

    def ground(u):  # the track's height at u (..., 1): flat before and after it
        z = zk[..., 0] + xp.sum(grade * xp.clip(u - x0, 0.0, dx), axis=-1)
        if risers:
            z = z + xp.sum(xp.where(u >= x0, jump, 0.0), axis=-1)  # exactly 0 without risers
        return z

    return xp, x, xk, zk, lo, hi, ground(lo), ground(hi)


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
    h = float(half_length)
    xp, x, xk, zk, lo, hi, za, zb_ = _chord(track_bp, x, h)
    s = (zb_ - za) / (2.0 * h)
    under = (xk > lo) & (xk < hi)
    chord = za[..., None] + s[..., None] * (xk - lo)
    lift = xp.max(xp.where(under, zk - chord, 0.0), axis=-1)
    z = za + s * h + xp.maximum(lift, 0.0)
    a = xp.arctan(s)
    zeros = xp.zeros_like(z)
    pos = xp.stack([x, zeros, z], axis=-1)
    quat = plane_quat(a, roll_at(track_bp, x) if "roll" in track_bp else None)
    return pos, quat, a


def tread_pitch(track_bp, x, half_length: float = 0.0):
    """The pitch (rad, uphill > 0) of the ground a sole of `half_length` (m) centred at x
    stands on, as a terrain sensor reads it: the chord under heel and toe of the track
    with its risers taken out. A riser is a step, not a slope: a sole across one lands
    on a tread, flat, with its heel or toe over the edge, so it reads the treads' plane
    (0 on level stairs), where `support_plane`'s chord through the lower tread and the
    edge reads up to atan(rise / (2 half_length)). Without risers under the sole it is
    `support_plane`'s pitch (to rounding); half_length 0: `slope_at`."""
    if half_length == 0.0:
        return slope_at(track_bp, x)
    h = float(half_length)
    xp, _, _, _, _, _, za, zb = _chord(track_bp, x, h, risers=False)
    return xp.arctan((zb - za) / (2.0 * h))


def risers_near(track_bp, x, window: float):
    """1.0 where the track has a riser (a vertical step, up or down) within `window` (m)
    of x along x, ahead or behind, else 0.0; shaped like x (..., as for `height`). What a
    terrain sensor that detects stair edges reads; the flats before and after the track
    have none."""
    xp, x, xk, zk = _breakpoints_for(track_bp, x)
    riser = (xk[..., 1:] == xk[..., :-1]) & (zk[..., 1:] != zk[..., :-1])
    near = riser & (xp.abs(xk[..., :-1] - x[..., None]) <= window)
    return xp.where(xp.any(near, axis=-1), 1.0, 0.0) + 0.0 * x


def kinks_near(track_bp, x, window: float, min_change: float):
    """1.0 where the track's slope or cross-slope changes by at least `min_change` (rad)
    at a breakpoint within `window` (m) of x along x, ahead or behind, or where a segment
    within `window` has a cross-slope of at least `min_change`, else 0.0; shaped like x
    (..., as for `height`). What a terrain sensor that maps the ground around the robot
    reads as "uneven ground": bumps, rough ground, stairs (a riser is a change of pi/2),
    the junctions of slopes and cross-slopes; 0 on a long uniform slope without
    cross-slope, and on flat ground, away from their ends. The flats before and after the
    track are level (no roll)."""
    xp, x, xk, _ = _breakpoints_for(track_bp, x)
    change = breakpoint_changes(track_bp)
    extra = x.ndim - (change.ndim - 1)
    change = change.reshape(change.shape[:-1] + (1,) * extra + change.shape[-1:])
    u = x[..., None]
    near = xp.any((change >= min_change) & (xp.abs(xk - u) <= window), axis=-1)
    if "roll" in track_bp:  # a segment with a cross-slope overlapping the window
        r = xp.abs(track_bp["roll"])
        r = r.reshape(r.shape[:-1] + (1,) * extra + r.shape[-1:])
        over = (xk[..., 1:] >= u - window) & (xk[..., :-1] <= u + window)
        near = near | xp.any((r >= min_change) & over, axis=-1)
    return xp.where(near, 1.0, 0.0) + 0.0 * x


def add_track_visual(
    spec,
    track: Track,
    thickness: float = 0.4,
    width: float = 1.2,
    before: float = 5.0,
    after: float = 20.0,
) -> None:
    """Add the track's pieces to an MjSpec as visual-only boxes (no collisions): the boxes
    of the real-geometry terrain (`world.terrain_window.solid_pieces`: slopes with their
    cross-slope, stair treads whose end faces are the risers, rough-ground facets), with
    `before` / `after` m of flat ground, shaded by slope. thickness, width: m."""
    import mujoco

    from lmpc_jax.world.terrain_window import BOX_THICKNESS_M, solid_pieces

    pc = solid_pieces(breakpoints(track))
    x_lo = float(pc["x1"][1]) - before  # the flat before the track ends at its start
    for j in range(1, int(pc["n"]) - 1):  # not the far flats beyond the flats
        size = np.array(pc["size"][j], np.float64)
        pos = np.array(pc["pos"][j], np.float64)
        quat = pc["quat"][j]
        x0, x1 = float(pc["x0"][j]), float(pc["x1"][j])
        if j == 1 or j == int(pc["n"]) - 2:  # the flats: cut to before / after
            lo, hi = (x_lo, x1) if j == 1 else (x0, x0 + after)
            size[0], pos[0] = (hi - lo) / 2, (hi + lo) / 2
        # the same top face, drawn `thickness` thick and `width` wide
        w, qx, qy, qz = (float(v) for v in quat)
        normal = np.array(
            [2 * (qx * qz + w * qy), 2 * (qy * qz - w * qx), 1 - 2 * (qx * qx + qy * qy)]
        )
        pos = pos + normal * (BOX_THICKNESS_M - thickness) / 2
        pitch = math.atan2(-normal[0], normal[2])
        shade = 0.45 + 0.25 * min(abs(pitch) / math.radians(20), 1.0)
        spec.worldbody.add_geom(
            name=f"track_{j}",
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=[float(size[0]), width / 2, thickness / 2],
            pos=[float(v) for v in pos],
            quat=[w, qx, qy, qz],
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
    if "roll" not in track_bp:
        quat = xp.stack([xp.cos(-a / 2), xp.zeros_like(a), xp.sin(-a / 2), xp.zeros_like(a)], -1)
        return pos, quat
    r = xp.concatenate([zero, track_bp["roll"], zero], axis=-1)
    return pos, plane_quat(a, r)


def kinks(track_bp):
    """The breakpoints (..., K+1) where the slope changes; inf at the others (where two
    segments of the same slope meet, or padding): only there can a patch change."""
    xp = namespace(track_bp["x"])
    return xp.where(breakpoint_changes(track_bp) > 0.0, track_bp["x"], xp.inf)


def breakpoint_changes(track_bp):
    """How much the slope or cross-slope changes at each breakpoint (rad, (..., K+1)): the
    larger of |slope after - slope before| and the same of the roll; the flats before
    and after the track are level (no roll). 0 where two segments of the same plane meet
    (and on padding)."""
    xp = namespace(track_bp["x"])

    def change(a):
        zero = xp.zeros_like(a[..., :1])
        return xp.abs(xp.concatenate([a, zero], -1) - xp.concatenate([zero, a], -1))

    out = change(track_bp["slope"])
    if "roll" in track_bp:
        out = xp.maximum(out, change(track_bp["roll"]))
    return out


def segment_index(track_bp, x):
    """Index into `segment_planes` of the plane under x: 0 before the track, K+1 after."""
    i, _, _ = _segment(track_bp, x)
    k = track_bp["slope"].shape[-1]
    xp = namespace(track_bp["x"], x)
    return xp.clip(i + 1, 0, k + 1)
