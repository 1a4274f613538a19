"""Terrain contact: each foot touches its own plane (a mocap "support patch") that is put,
before every physics substep, on the plane of the track under that foot.

For point feet that is the track's segment under the foot (exact on piecewise-planar
tracks); for flat soles spanning a kink it is the plane the sole rests on
(`terrain.support_plane`). One compiled model serves any number of different tracks.

`patch_poses` is the definition (array API, used as is by MJX); `PatchTable` computes the
same planes from per-batch tables for MuJoCo C, where it runs every substep in numpy;
`HeightTable` is `terrain.height` from such tables (the contact switches of point feet).
"""

from __future__ import annotations

import numpy as np

from lmpc_jax import terrain

#: a foot this far (m) from every kink of the track cannot reach one within a control
#: step (swing feet move a few cm per 10 ms)
KINK_MARGIN = 0.15


def patch_poses(robot, track_bp, foot_x):
    """Support-patch poses under the feet at foot_x (..., n_legs): pos (..., n_legs, 3),
    quat (..., n_legs, 4) (`terrain.support_plane` with robot.foot_half_length)."""
    pos, quat, _ = terrain.support_plane(track_bp, foot_x, robot.foot_half_length)
    return pos, quat


class PatchTable:
    """`patch_poses` for a batch of R tracks in numpy, from tables prepared once per batch.

    The plane under x is entry `count(breakpoints <= x)` of the track's plane table
    (terrain.segment_planes / segment_index); soles spanning a real kink (within
    robot.foot_half_length) get `terrain.support_plane` instead.
    """

    def __init__(self, robot, track_bp):
        self.half_length = float(robot.foot_half_length)
        self.track = track_bp
        self.planes = terrain.segment_planes(track_bp)
        R, k2 = self.planes[0].shape[:2]
        self.rows = np.arange(R)[:, None]
        # the plane tables flat, (R (K+2), 3) and (R (K+2), 4): one lookup per call
        self.flat_pos = self.planes[0].reshape(R * k2, 3)
        self.flat_quat = self.planes[1].reshape(R * k2, 4)
        self.first = self.rows * k2  # each track's entry 0
        self.xb = track_bp["x"][:, None, :]  # (R, 1, K+1) breakpoints
        self.xk = terrain.kinks(track_bp)[:, None, :]  # the same, inf where no kink
        #: whether a track of the batch has a kink at all (else no foot is ever near one)
        self.has_kinks = bool(np.isfinite(self.xk).any())
        self._count = _count_dtype(k2)
        #: the rows every simulation's patches were last placed from (`placed`), or None
        self._placed = None

    def index(self, foot_x, ids=None):
        """The rows of the flat plane tables under feet at foot_x (n, legs) (m) of the
        simulations `ids` (None: all R): (n, legs) int, `HeightTable.index` of the same x."""
        xb, first = (self.xb, self.first) if ids is None else (self.xb[ids], self.first[ids])
        return first + _count_at_or_below(foot_x, xb, self._count)

    def placed(self, j) -> None:
        """Record that every simulation's patches now stand on the rows j (R, legs)
        (`index`), or None: unknown (some simulations' were placed, or j not given)."""
        self._placed = j

    def in_place(self, j) -> bool:
        """Whether the patches for rows j (R, legs) of every simulation already stand
        (`placed`): point feet on the rows last placed (a point foot's patch is its row's
        plane; a sole's depends on where it spans a kink)."""
        last = self._placed
        return self.half_length == 0 and last is not None and bool((j == last).all())

    def poses(self, foot_x, ids=None, j=None):
        """pos (n, legs, 3), quat (n, legs, 4) for feet at foot_x (n, legs) of the
        simulations `ids` (None: all R). j: `index(foot_x, ids)`, if already computed."""
        if j is None:
            j = self.index(foot_x, ids)  # (n, legs)
        pos, quat = self.flat_pos.take(j, axis=0), self.flat_quat.take(j, axis=0)
        h = self.half_length
        if h > 0:  # soles spanning a kink rest on the plane of terrain.support_plane
            xk = self.xk if ids is None else self.xk[ids]
            spans = np.any(np.abs(foot_x[..., None] - xk) < h, axis=-1)  # (n, legs)
            if spans.any():
                r, leg = np.nonzero(spans)
                sims = r if ids is None else ids[r]
                keys = ("x", "z", "slope", "roll") if "roll" in self.track else ("x", "z", "slope")
                sub = {k: self.track[k][sims] for k in keys}
                p_k, q_k, _ = terrain.support_plane(sub, foot_x[r, leg], h)
                pos[r, leg], quat[r, leg] = p_k, q_k
        return pos, quat

    def near_kink(self, foot_x, ids=None):
        """Which of the simulations `ids` (None: all R) (feet at foot_x (n, legs)) may reach
        a kink within a control step: their patches must be re-placed before every
        substep. The others' patches cannot change during the step. (n,) bool."""
        if not self.has_kinks:  # |x - inf| is inf (or NaN): never below the margin
            return np.zeros(foot_x.shape[0], bool)
        xk = self.xk if ids is None else self.xk[ids]
        gap = np.min(np.abs(foot_x[..., None] - xk), axis=(-1, -2))
        return gap < KINK_MARGIN + self.half_length


class HeightTable:
    """`terrain.height` for a batch of R tracks in numpy, bit for bit, from a table
    prepared once per batch: the same operations on the same operands, with the gathers
    of `terrain.height` done as one lookup (it runs every control step)."""

    def __init__(self, track_bp):
        xb, zb = track_bp["x"], track_bp["z"]
        R, k = track_bp["slope"].shape
        self.xb = xb[:, None, :]  # (R, 1, K+1)
        x0, z0 = xb[:, :-1], zb[:, :-1]  # each segment's first point
        span = xb[:, 1:] - x0
        inner = (x0, z0, zb[:, 1:] - z0, np.where(span > 0, span, 1.0), np.zeros_like(x0))
        # entry count(breakpoints <= x) of a track's K+2: 0 before it (height z[0]), 1..K
        # its segments (interpolated), K+1 after it (z[-1])
        before = (x0[:, :1], z0[:, :1], 0.0 * x0[:, :1], 1.0 + 0.0 * x0[:, :1], zb[:, :1])
        after = (x0[:, :1], z0[:, :1], 0.0 * x0[:, :1], 1.0 + 0.0 * x0[:, :1], zb[:, -1:])
        cols = [np.concatenate(c, axis=1) for c in zip(before, inner, after, strict=True)]
        #: (5, R (K+2)): x0, z0, z1 - z0, the interpolation's divisor, the height outside
        self.cols = np.stack(cols).reshape(5, R * (k + 2))
        flat = np.zeros((R, k + 2), bool)
        flat[:, 0] = flat[:, -1] = True
        self.outside = flat.reshape(-1)
        self.first = (np.arange(R) * (k + 2))[:, None]
        self._count = _count_dtype(k + 2)
        # the same for one point per track, x (R,): the torso (the reward's ground)
        self.xb1, self.first1 = xb, self.first[:, 0]

    def index(self, x):
        """The table entries under x (R, n) or (R,) (m): int of x's shape (for (R, n) the
        rows of `PatchTable`'s flat plane tables under x, `PatchTable.index`)."""
        xb, first = (self.xb1, self.first1) if x.ndim == 1 else (self.xb, self.first)
        return first + _count_at_or_below(x, xb, self._count)

    def height(self, x, j=None):
        """Terrain height z (m) under x (R, n) or (R,) (m): `terrain.height(track_bp, x)`.
        j: `index(x)`, if already computed."""
        if j is None:
            j = self.index(x)
        x0, z0, dz, den, z_out = self.cols.take(j, axis=1)
        return np.where(self.outside.take(j), z_out, z0 + (x - x0) * dz / den)


def _count_dtype(n_rows: int):
    """The integer type that counts a track's breakpoints (fewer than n_rows): a byte
    where it holds them (bool's own size, summed without a cast), else intp."""
    return np.uint8 if n_rows <= 256 else np.intp


def _count_at_or_below(x, xb, dtype):
    """count(xb <= x) per point: x (R, n) or (R,), xb (R, 1, K+1) or (R, K+1); int of
    dtype (`_count_dtype`), x's shape."""
    below = x[..., None] >= xb
    if dtype == np.uint8:
        below = below.view(np.uint8)
    return np.add.reduce(below, axis=-1, dtype=dtype)
