"""Leg kinematics: planar 2R (Rabbit's legs, Digit's virtual leg in the sagittal plane).

Convention (MuJoCo hinges about +y, x forward, z up): a leg hanging straight down has
q_hip = q_knee = 0; positive angles swing the distal link backwards, so a flexed knee is
positive. Foot position relative to the hip, in the frame of the link the hip is on:

    x = -(L1 sin q1 + L2 sin(q1 + q2)),   z = -(L1 cos q1 + L2 cos(q1 + q2)).
"""

from __future__ import annotations

from lmpc_jax._xp import namespace


def fk_2r(q_hip, q_knee, l1: float, l2: float):
    """Foot (x, z) in metres from hip and knee angles in radians."""
    xp = namespace(q_hip, q_knee)
    x = -(l1 * xp.sin(q_hip) + l2 * xp.sin(q_hip + q_knee))
    z = -(l1 * xp.cos(q_hip) + l2 * xp.cos(q_hip + q_knee))
    return x, z


def ik_2r(x, z, l1: float, l2: float, margin: float = 1e-3):
    """Hip and knee angles (rad, knee flexed >= 0) that put the foot at (x, z).

    Targets outside the annulus |l1 - l2| < r < l1 + l2 are pulled onto its boundary (minus
    `margin`), so the result is always finite: the closest reachable foot position.
    """
    xp = namespace(x, z)
    r2 = x * x + z * z
    r_min = abs(l1 - l2) + margin
    r_max = l1 + l2 - margin
    r = xp.clip(xp.sqrt(r2 + 1e-12), r_min, r_max)
    cos_knee = (r * r - l1 * l1 - l2 * l2) / (2.0 * l1 * l2)
    q_knee = xp.arccos(xp.clip(cos_knee, -1.0, 1.0))
    # direction of the foot from straight down, positive behind the hip
    beta = xp.arctan2(-x, -z)
    gamma = xp.arctan2(l2 * xp.sin(q_knee), l1 + l2 * xp.cos(q_knee))
    return beta - gamma, q_knee


def rotate_pitch(x, z, pitch):
    """Rotate a sagittal vector (x, z) by the pitch rotation R_y(pitch).

    Maps a vector in a frame pitched by `pitch` (positive: leaning forward) into the
    un-pitched frame: (x cos p + z sin p, -x sin p + z cos p).
    """
    xp = namespace(x, z, pitch)
    c, s = xp.cos(pitch), xp.sin(pitch)
    return x * c + z * s, -x * s + z * c
