"""The Digit-like biped's geometry and leg kinematics (mjcf/digit.xml), array-API generic.

Leg IK (the paper's Sec. II-A, solved in closed form for this model): the ankle target
relative to the hip is a virtual leg of roll (hip roll, from the lateral offset), and of
length and pitch in the rolled sagittal plane, solved by the 2R IK of `kinematics.ik_2r`;
the ankle pitch and roll that keep the foot parallel to a plane (`ankle_targets`).
"""

from __future__ import annotations

from lmpc_jax import kinematics
from lmpc_jax._xp import namespace

THIGH = 0.60  #: hip -> knee (the tarsus joint of the real leg), m
SHIN = 0.41  #: knee -> ankle (tarsus), m
HIP_OFFSET = 0.091  #: lateral offset of each hip from the pelvis centre, m
ANKLE_HEIGHT = 0.05  #: ankle axis above the sole, m


def quat_to_rpy(q):
    """Roll, pitch, yaw (rad, ZYX Euler: R = Rz(yaw) Ry(pitch) Rx(roll)) of (w, x, y, z)."""
    xp = namespace(q)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    roll = xp.arctan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = xp.arcsin(xp.clip(2.0 * (w * y - z * x), -1.0, 1.0))
    yaw = xp.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return roll, pitch, yaw


def leg_ik(x, y, z, yaw=0.0):
    """Hip roll, hip pitch, knee (rad) putting the ankle at (x, y, z) from the hip, in the
    pelvis frame, for a given hip yaw (rad). The chain is Rx(roll) Rz(yaw) [2R leg in its
    x-z plane]. In the frame rolled by `roll` the ankle must lie in the leg plane turned by
    `yaw`: y cos r + z sin r = x tan(yaw), solved in closed form (r = atan2(y, -z) at yaw 0,
    the virtual leg's roll); then the 2R IK gives pitch and knee from the in-plane point."""
    xp = namespace(x, y, z, yaw)
    yaw = xp.asarray(yaw)
    rho = xp.sqrt(y * y + z * z)
    c = x * xp.tan(yaw)
    roll = xp.arctan2(z, y) + xp.arccos(xp.clip(c / rho, -1.0, 1.0))
    zs = -y * xp.sin(roll) + z * xp.cos(roll)
    xs = xp.sqrt(x * x + (y * xp.cos(roll) + z * xp.sin(roll)) ** 2) * xp.where(x < 0, -1.0, 1.0)
    q_hip, q_knee = kinematics.ik_2r(xs, zs, THIGH, SHIN)
    return roll, q_hip, q_knee


def leg_fk(roll, q_hip, q_knee, yaw=0.0):
    """Ankle (x, y, z) from the hip, pelvis frame: Rx(roll) Rz(yaw) (2R foot); inverse of
    `leg_ik`."""
    xp = namespace(roll, q_hip, q_knee, yaw)
    xs, zs = kinematics.fk_2r(q_hip, q_knee, THIGH, SHIN)
    cy, sy = xp.cos(yaw), xp.sin(yaw)
    u = (xs * cy, xs * sy, zs)
    cr, sr = xp.cos(roll), xp.sin(roll)
    return u[0], u[1] * cr - u[2] * sr, u[1] * sr + u[2] * cr


#: the hips' lateral offsets (m) from the torso origin (the IMU), (left, right)
HIP_Y = (HIP_OFFSET, -HIP_OFFSET)
#: joint indices of each leg in the 12 actuated joints, (left, right): hip roll, hip yaw,
#: hip pitch, knee
HIP_ROLL, HIP_YAW, HIP_PITCH, KNEE = (0, 6), (1, 7), (2, 8), (3, 9)


def ankles_from_encoders(q):
    """Both ankles (x, y, z) from the torso origin in the pelvis frame (m), (..., 2) each,
    from the joint encoders q (..., 12) (rad)."""
    xp = namespace(q)
    x, y, z = leg_fk(
        q[..., list(HIP_ROLL)], q[..., list(HIP_PITCH)], q[..., list(KNEE)], q[..., list(HIP_YAW)]
    )
    return x, y + xp.asarray(HIP_Y), z


def stance_velocity(q, qd, gyro, roll, pitch):
    """The torso's velocity (m/s) in the level (heading, z-up) frame that each leg's ankle
    would give if it stood still on the ground, (vx, vy, vz), (..., 2) each.

    q, qd: joint encoders (rad) and their rates (rad/s), (..., 12); gyro: (wx, wy, wz)
    (rad/s, pelvis frame), (...,) each; roll, pitch: the IMU's (rad), (...,). With the
    ankle p at rest, the torso moves at v = -(dp/dt + w x p) in the pelvis frame; dp/dt =
    J(q) qd is taken as the central difference of the FK along qd (5 ms either side)."""
    eps = 0.005
    px, py, pz = ankles_from_encoders(q)
    fwd = ankles_from_encoders(q + eps * qd)
    back = ankles_from_encoders(q - eps * qd)
    dx, dy, dz = ((a - b) / (2.0 * eps) for a, b in zip(fwd, back, strict=True))
    wx, wy, wz = (w[..., None] for w in gyro)
    vx = -(dx + wy * pz - wz * py)
    vy = -(dy + wz * px - wx * pz)
    vz = -(dz + wx * py - wy * px)
    return pelvis_to_level(vx, vy, vz, roll[..., None], pitch[..., None])


def level_to_pelvis(x, y, z, roll, pitch):
    """A vector in the level (heading, z-up) frame expressed in the pelvis frame:
    Rx(-roll) Ry(-pitch) v (the torso's R = Rz(yaw) Ry(pitch) Rx(roll))."""
    xp = namespace(x, roll, pitch)
    x1, z1 = kinematics.rotate_pitch(x, z, -pitch)
    c, s = xp.cos(roll), xp.sin(roll)
    return x1, y * c + z1 * s, -y * s + z1 * c


def pelvis_to_level(x, y, z, roll, pitch):
    """Inverse of `level_to_pelvis`: Ry(pitch) Rx(roll) v."""
    xp = namespace(x, roll, pitch)
    c, s = xp.cos(roll), xp.sin(roll)
    y1, z1 = y * c - z * s, y * s + z * c
    x2, z2 = kinematics.rotate_pitch(x, z1, pitch)
    return x2, y1, z2


def ankle_targets(hip_roll, q_hip, q_knee, roll, pitch, plane_pitch, plane_roll):
    """Ankle pitch and roll (rad) that make the foot parallel to the support plane.

    In the pelvis frame the foot should be Rx(-roll) Ry(-(pitch + plane_pitch))
    (then Rx(plane_roll)); the leg gives Rx(hip_roll) Ry(q_hip + q_knee + ankle_pitch)
    Rx(ankle_roll). With A = Rx(-(hip_roll + roll - plane_roll)) Ry(-(pitch + plane_pitch)),
    the closest Ry(a) Rx(e) (residual yaw ignored) has a = atan2(-A20, A00),
    e = atan2(-A12, A11).
    """
    xp = namespace(hip_roll, q_hip, roll)
    b = -(hip_roll + roll - plane_roll)
    c = -(pitch + plane_pitch)
    cb, sb, cc, sc = xp.cos(b), xp.sin(b), xp.cos(c), xp.sin(c)
    a = xp.arctan2(cb * sc, cc)
    e = xp.arctan2(sb * cc, cb)
    return a - (q_hip + q_knee), e
