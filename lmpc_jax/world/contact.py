"""Terrain contact: each foot touches its own plane (a mocap "support patch") that is put,
before every physics substep, on the plane of the track under that foot.

For point feet that is the track's segment under the foot (exact on piecewise-planar
tracks); for flat soles spanning a kink it is the plane the sole rests on
(`terrain.support_plane`). One compiled model serves any number of different tracks.

`patch_poses` is the definition (array API, used as is by MJX); `PatchTable` computes the
same planes from per-batch tables for MuJoCo C, where it runs every substep in numpy.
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
        R = track_bp["x"].shape[0]
        self.rows = np.arange(R)[:, None]
        self.xb = track_bp["x"][:, None, :]  # (R, 1, K+1) breakpoints
        self.xk = terrain.kinks(track_bp)[:, None, :]  # the same, inf where no kink

    def poses(self, foot_x, ids=None):
        """pos (n, legs, 3), quat (n, legs, 4) for feet at foot_x (n, legs) of the
        simulations `ids` (None: all R)."""
        xb = self.xb if ids is None else self.xb[ids]
        idx = np.count_nonzero(foot_x[..., None] >= xb, axis=-1)  # (n, legs)
        rows = self.rows if ids is None else ids[:, None]
        pos, quat = self.planes[0][rows, idx], self.planes[1][rows, idx]
        h = self.half_length
        if h > 0:  # soles spanning a kink rest on the plane of terrain.support_plane
            xk = self.xk if ids is None else self.xk[ids]
            spans = np.any(np.abs(foot_x[..., None] - xk) < h, axis=-1)  # (n, legs)
            if spans.any():
                r, leg = np.nonzero(spans)
                sims = r if ids is None else ids[r]
                sub = {k: self.track[k][sims] for k in ("x", "z", "slope")}
                p_k, q_k, _ = terrain.support_plane(sub, foot_x[r, leg], h)
                pos[r, leg], quat[r, leg] = p_k, q_k
        return pos, quat

    def near_kink(self, foot_x, ids):
        """Which of the simulations `ids` (feet at foot_x (n, legs)) may reach a kink within
        a control step: their patches must be re-placed before every substep. The others'
        patches cannot change during the step."""
        gap = np.min(np.abs(foot_x[..., None] - self.xk[ids]), axis=(-1, -2))
        return gap < KINK_MARGIN + self.half_length
