"""Digit-like 3D biped (mjcf/digit.xml, built from published figures; not Agility's model).

Policy 10x8 = 80 parameters: (torso roll, pitch, yaw, their rates (gyro), support-plane roll
and pitch) -> per leg (step length, steering angle, x-, y-, z-shift); each leg has its own
ellipse, the legs half a cycle apart. The support plane is read from the terrain (the
paper reads it from the simulator for Digit), see `control.terrain_reading`.

Leg IK (the paper's Sec. II-A, solved in closed form for this model): hip yaw held at 0;
the ankle target relative to the hip is a virtual leg of roll (hip roll, from the lateral
offset), and of length and pitch in the rolled sagittal plane, solved by the 2R IK of
`kinematics.ik_2r`. Ankle regulation: the ankle pitch and roll targets keep the foot
parallel to the support plane under it; the ankle PD gains drop to 7.5 % around touchdown
(`actuator_gain_scale`) so the foot lands nearly passive.
"""

from __future__ import annotations

import math

import numpy as np

from lmpc_jax import gait, kinematics
from lmpc_jax._xp import namespace
from lmpc_jax.robots.base import ExperimentDefaults, Gait, RewardWeights, RobotSpec, Termination

THIGH = 0.60  #: hip -> knee (the tarsus joint of the real leg), m
SHIN = 0.41  #: knee -> ankle (tarsus), m
HIP_OFFSET = 0.091  #: lateral offset of each hip from the pelvis centre, m
ANKLE_HEIGHT = 0.05  #: ankle axis above the sole, m
FOOT_HALF_LENGTH = 0.12  #: half-length of the box foot's sole (mjcf/digit.xml), m
#: half-width of the stretch of track under the torso whose chord is the perceived
#: support plane (m): the estimate turns over 0.3 m of walking across a kink
TERRAIN_WINDOW = 0.15
GAIT = Gait(frequency=2.4177, hip_height=0.9297, swing_height=0.055)
#: The ellipse frame of each leg is levelled by a fraction of the measured torso roll and
#: pitch (1: gravity-aligned, 0: fixed to the pelvis). The swing leg's is fully levelled, so
#: the policy places the swing foot in the world frame; the stance leg's is partly levelled
#: and its horizontal target is mostly the foot's actual position (STANCE_SERVO), so the
#: stance hip servoes the torso upright (stiffness about (1 - STANCE_LEVEL) kp) instead of
#: sweeping the foot along the ellipse's stance line. The settings ramp from one to the
#: other over RAMP of leg phase after touchdown and before lift-off.
SWING_LEVEL = 0.948
STANCE_LEVEL = 0.3459
#: stance hip roll feedforward (rad, abduction positive), ramped in with the stance: the
#: hip roll PD sags by about this much under the weight of the body over one leg, which
#: rolled the torso +-2 deg towards the swing side every step
STANCE_HIP_ROLL = 0.03
#: share of the stance leg's horizontal target taken from the foot's actual position
STANCE_SERVO = 0.8122
#: swing foot placement ahead of the hip per m/s of estimated forward velocity (s), and
#: sideways per m/s of lateral velocity (0: the paper's controller, no velocity feedback)
VELOCITY_PLACEMENT = 0.1573
LATERAL_PLACEMENT = 0.0
#: width (leg phase) of the ramps between the stance and swing settings
RAMP = 0.08
#: share of the measured torso roll and pitch the ankle targets compensate (1: the feet
#: stay parallel to the support plane whatever the torso does; 0: they are parallel to it
#: when the torso is upright and tilt with it otherwise, so the stance ankle also acts
#: against torso tilt)
ANKLE_LEVEL = 0.0
#: share of the way the support-plane estimate moves to the terrain reading per control
#: step (100 Hz): a first-order filter, time constant about 0.1 s
SUPPORT_FILTER = 0.0984
#: fraction of the support pitch by which the ellipse is tilted along the slope
ELLIPSE_TILT = 0.0
#: fraction of the support slope the ellipse's stance line follows (shear: z += x tan(alpha))
ELLIPSE_SHEAR = 0.0
#: hip yaw per rad of steering angle at touchdown (0: hip yaw held, as in the paper's IK)
YAW_STEERING = 0.3823
#: ankle PD gains around touchdown: 7.5 % of nominal (the paper's ankle regulation)
PASSIVE_ANKLE_GAIN = 0.075
#: the ankles are nearly passive for leg phases in [1 - before, 1) and [0, after)
PASSIVE_BEFORE, PASSIVE_AFTER = 0.04, 0.08
N_PER_LEG = 5  #: step length, steering, x-, y-, z-shift
JOINTS_PER_LEG = 6  #: hip roll, hip yaw, hip pitch, knee, ankle pitch, ankle roll
ANKLES = np.array([4, 5, 10, 11])


def quat_to_rpy(q):
    """Roll, pitch, yaw (rad, ZYX Euler: R = Rz(yaw) Ry(pitch) Rx(roll)) of (w, x, y, z)."""
    xp = namespace(q)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    roll = xp.arctan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = xp.arcsin(xp.clip(2.0 * (w * y - z * x), -1.0, 1.0))
    yaw = xp.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return roll, pitch, yaw


def sensors(qpos, qvel, contact, terrain=None):
    """IMU (torso roll, pitch, yaw; gyro rates in the torso frame, as MuJoCo's free joint
    gives them), joint encoders, contact switches and the terrain reading (support plane
    under the torso and under each foot)."""
    xp = namespace(qpos, qvel)
    roll, pitch, yaw = quat_to_rpy(qpos[..., 3:7])
    if terrain is None:
        zero = xp.zeros_like(roll)
        terrain = {
            "pitch": zero,
            "roll": zero,
            "foot_pitch": xp.zeros_like(qpos[..., 0:2]),
            "foot_roll": xp.zeros_like(qpos[..., 0:2]),
        }
    return {
        "roll": roll,
        "pitch": pitch,
        "yaw": yaw,
        # the state estimator's horizontal velocity (m/s) in the heading frame (the
        # simulator's: MuJoCo's free joint gives it in the world frame)
        "vx": xp.cos(yaw) * qvel[..., 0] + xp.sin(yaw) * qvel[..., 1],
        "vy": -xp.sin(yaw) * qvel[..., 0] + xp.cos(yaw) * qvel[..., 1],
        "roll_rate": qvel[..., 3],
        "pitch_rate": qvel[..., 4],
        "yaw_rate": qvel[..., 5],
        "q": qpos[..., 7:19],
        "contact": contact,
        "terrain_pitch": terrain["pitch"],
        "terrain_roll": terrain["roll"],
        "foot_pitch": terrain["foot_pitch"],
        "foot_roll": terrain["foot_roll"],
    }


def observe(s, ctrl_state):
    """s = (roll, pitch, yaw, roll rate, pitch rate, yaw rate, support roll, support pitch)."""
    xp = namespace(s["pitch"], ctrl_state["support_pitch"])
    return xp.stack(
        [
            s["roll"],
            s["pitch"],
            s["yaw"],
            s["roll_rate"],
            s["pitch_rate"],
            s["yaw_rate"],
            ctrl_state["support_roll"] + 0.0 * s["roll"],
            ctrl_state["support_pitch"] + 0.0 * s["roll"],
        ],
        axis=-1,
    )


def support_update(ctrl_state, s, touchdown):
    """The support plane is read from the terrain under the torso (perception) and low-pass
    filtered: each control step moves the estimate SUPPORT_FILTER of the way to the reading
    (1: the raw reading, which jumps where the torso crosses a slope change)."""
    k = SUPPORT_FILTER
    return {
        **ctrl_state,
        "support_pitch": ctrl_state["support_pitch"]
        + k * (s["terrain_pitch"] - ctrl_state["support_pitch"]),
        "support_roll": ctrl_state["support_roll"]
        + k * (s["terrain_roll"] - ctrl_state["support_roll"]),
        "contact": s["contact"],
    }


def _per_leg(action, i):
    xp = namespace(action)
    return xp.stack([action[..., i], action[..., N_PER_LEG + i]], axis=-1)


def foot_targets(action, phase, support_pitch=0.0):
    """Ankle targets (x, y, z) of both legs, (..., 2) each, in the level hip frame (heading
    of the torso, z up), from the ellipses (tilted by ELLIPSE_TILT * support pitch)."""
    xp = namespace(action, phase)
    phases = gait.leg_phases(phase, 2)
    x, z = gait.ellipse(
        phases, _per_leg(action, 0), GAIT.hip_height - ANKLE_HEIGHT, GAIT.swing_height
    )
    xb, yb, zb = gait.transform(
        x, z, _per_leg(action, 1), _per_leg(action, 2), _per_leg(action, 3), _per_leg(action, 4)
    )
    alpha = xp.asarray(support_pitch)[..., None]
    xb, zb = kinematics.rotate_pitch(xb, zb, -ELLIPSE_TILT * alpha)
    zb = zb + ELLIPSE_SHEAR * xb * xp.tan(alpha)
    return xb, yb, zb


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


def _level_to_pelvis(x, y, z, roll, pitch):
    """A vector in the level (heading, z-up) frame expressed in the pelvis frame:
    Rx(-roll) Ry(-pitch) v (the torso's R = Rz(yaw) Ry(pitch) Rx(roll))."""
    xp = namespace(x, roll, pitch)
    x1, z1 = kinematics.rotate_pitch(x, z, -pitch)
    c, s = xp.cos(roll), xp.sin(roll)
    return x1, y * c + z1 * s, -y * s + z1 * c


def _pelvis_to_level(x, y, z, roll, pitch):
    """Inverse of `_level_to_pelvis`: Ry(pitch) Rx(roll) v."""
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


def joint_targets(action, phase, s):
    """Joint targets q* (rad), (..., 12): per leg (left, right) hip roll, hip yaw, hip pitch,
    knee, ankle pitch, ankle roll.

    The ellipses live in the level hip frame; the stance foot's horizontal target is
    blended with its actual position (STANCE_SERVO); each leg's target is rotated into the
    pelvis frame by its share (SWING_LEVEL / STANCE_LEVEL) of the measured torso roll and
    pitch before the leg IK.
    """
    xp = namespace(action, phase, s["pitch"])
    x, y, z = foot_targets(action, phase, s["terrain_pitch"])
    ph = gait.leg_phases(phase, 2)
    # stance weight: 1 through the stance (leg phase < 0.5), ramping at both ends
    w_st = xp.clip(xp.minimum(ph, 0.5 - ph) / RAMP, 0.0, 1.0) * (ph < 0.5)
    f = SWING_LEVEL + (STANCE_LEVEL - SWING_LEVEL) * w_st
    # the feet's actual positions (joint encoders, FK) in the level frame
    q = s["q"]
    xa, ya, za = leg_fk(q[..., [0, 6]], q[..., [2, 8]], q[..., [3, 9]], q[..., [1, 7]])
    xa, ya, _ = _pelvis_to_level(xa, ya, za, s["roll"][..., None], s["pitch"][..., None])
    servo = STANCE_SERVO * w_st
    x = x + servo * (xa - x)
    y = y + servo * (ya - y)
    # foot placement from the estimated velocity (Raibert): the swing foot lands ahead of
    # the hip by VELOCITY_PLACEMENT x velocity, sideways by LATERAL_PLACEMENT x velocity
    w_sw = 1.0 - w_st
    x = x + w_sw * VELOCITY_PLACEMENT * s["vx"][..., None]
    y = y + w_sw * LATERAL_PLACEMENT * s["vy"][..., None]
    roll = f * s["roll"][..., None]
    pitch = f * s["pitch"][..., None]
    xt, yt, zt = _level_to_pelvis(x, y, z, roll, pitch)
    # hip yaw: the swing foot turns to YAW_STEERING x its steering angle by touchdown and
    # back to 0 over the stance, which turns the pelvis (a locked hip yaw cannot steer)
    w = 0.5 * (1.0 + xp.cos(gait.TWO_PI * gait.leg_phases(phase, 2)))
    yaw = YAW_STEERING * _per_leg(action, 1) * w
    hip_roll, q_hip, q_knee = leg_ik(xt, yt, zt, yaw)
    a_pitch, a_roll = ankle_targets(
        hip_roll,
        q_hip,
        q_knee,
        ANKLE_LEVEL * s["roll"][..., None],
        ANKLE_LEVEL * s["pitch"][..., None],
        s["foot_pitch"],
        s["foot_roll"],
    )
    hip_roll = hip_roll + STANCE_HIP_ROLL * w_st * xp.asarray([1.0, -1.0])
    cols = []
    for leg in (0, 1):
        cols += [hip_roll[..., leg], yaw[..., leg], q_hip[..., leg], q_knee[..., leg]]
        cols += [a_pitch[..., leg], a_roll[..., leg]]
    return xp.stack(cols, axis=-1)


def actuator_gain_scale(phase, s):
    """Factor on kp, kd per actuator (..., 12): the ankles of a leg drop to 7.5 % for leg
    phases around touchdown (swing -> stance at phase 0), 1 elsewhere."""
    xp = namespace(phase, s["pitch"])
    ph = gait.leg_phases(phase, 2)
    passive = (ph >= 1.0 - PASSIVE_BEFORE) | (ph < PASSIVE_AFTER)
    ankle = xp.where(passive, PASSIVE_ANKLE_GAIN, 1.0)
    one = xp.ones_like(ankle)
    cols = []
    for leg in (0, 1):
        cols += [one[..., leg]] * 4 + [ankle[..., leg]] * 2
    return xp.stack(cols, axis=-1)


def torso_pose(qpos, qvel):
    """Pelvis position (m), torso angles (rad) and horizontal velocity (m/s, world frame:
    MuJoCo's free joint gives linear velocity in the world frame, angular in the body's)."""
    roll, pitch, yaw = quat_to_rpy(qpos[..., 3:7])
    return {
        "x": qpos[..., 0],
        "y": qpos[..., 1],
        "z": qpos[..., 2],
        "roll": roll,
        "pitch": pitch,
        "yaw": yaw,
        "vx": qvel[..., 0],
        "vy": qvel[..., 1],
    }


def initial_qpos(x, z_ground, slope, step_length=0.1):
    """Standing upright at phase 0 (left foot ahead) with both feet flat on the plane of the
    given slope through the ground under the pelvis."""
    xp = namespace(x, z_ground, slope)
    x = xp.asarray(x)
    h = GAIT.hip_height
    ones = xp.ones_like(x)
    fx = xp.stack([0.5 * step_length * ones, -0.5 * step_length * ones], -1)
    t = xp.tan(slope)[..., None]
    fz = -(h - ANKLE_HEIGHT / xp.cos(slope)[..., None]) + fx * t + 0.002
    fy = xp.zeros_like(fx)
    hip_roll, q_hip, q_knee = leg_ik(fx, fy, fz)
    zero = xp.zeros_like(hip_roll)
    slope2 = xp.asarray(slope)[..., None] * xp.ones_like(fx)
    a_pitch, a_roll = ankle_targets(hip_roll, q_hip, q_knee, zero, zero, slope2, zero)
    joints = []
    for leg in (0, 1):
        joints += [hip_roll[..., leg], zero[..., leg], q_hip[..., leg], q_knee[..., leg]]
        joints += [a_pitch[..., leg], a_roll[..., leg]]
    base = [x, 0.0 * x, z_ground + h, ones, 0.0 * x, 0.0 * x, 0.0 * x]
    return xp.stack(base + joints, axis=-1)


#: eqs. 1-4 per leg; columns: roll, pitch, yaw, roll rate, pitch rate, yaw rate, support
#: roll, support pitch. Rows per leg: step length (m), steering (rad), x-, y-, z-shift (m).
_LEG_GAINS = np.array(
    [
        [0.0, 0.6634, 0.0, 0.0, 0.0316, 0.0, 0.0, -0.1279],  # l = l0 + K_l theta + K_ldot theta_dot
        [0.0, 0.0, -0.4338, 0.0, 0.0, 0.0, 0.0, 0.0],  # phi = K_phi (yaw - yaw_d)
        [0.0, -0.036, 0.0, 0.0, 0.0, 0.0, 0.0, -0.055],  # x' = K_x theta + K_xa alpha
        [-0.3989, 0.0, 0.0, 0.0074, 0.0, 0.0, 0.0, 0.0],  # y' = K_y psi + K_ydot psi_dot
        [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, -0.3285],  # z' = K_z alpha
    ]
)
#: nominal action per leg: step length 0.74 cm, x-shift -4.18 cm, feet 4.52 cm outside the hips
_LEFT_NOMINAL = np.array([0.0074, 0.0, -0.0418, 0.0452, 0.0])
_RIGHT_NOMINAL = np.array([0.0074, 0.0, -0.0418, -0.0452, 0.0])
_LEG_SCALE = np.array([0.04, 0.05, 0.02, 0.02, 0.02])
_LEG_LOW = np.array([-0.5, -0.35, -0.2, -0.15, -0.12])
_LEG_HIGH = np.array([0.6, 0.35, 0.2, 0.15, 0.12])

DIGIT = RobotSpec(
    name="digit",
    model_file="digit.xml",
    obs_names=(
        "torso_roll",
        "torso_pitch",
        "torso_yaw",
        "torso_roll_rate",
        "torso_pitch_rate",
        "torso_yaw_rate",
        "support_roll",
        "support_pitch",
    ),
    obs_units=("rad", "rad", "rad", "rad/s", "rad/s", "rad/s", "rad", "rad"),
    act_names=tuple(
        f"{leg}_{a}"
        for leg in ("left", "right")
        for a in ("step_length", "steering", "x_shift", "y_shift", "z_shift")
    ),
    act_units=("m", "rad", "m", "m", "m") * 2,
    joint_names=tuple(
        f"{leg}_{j}"
        for leg in ("left", "right")
        for j in ("hip_roll", "hip_yaw", "hip_pitch", "knee", "ankle_pitch", "ankle_roll")
    ),
    foot_sites=("left_foot", "right_foot"),
    patch_bodies=("left_patch", "right_patch"),
    n_substeps=5,
    gait=GAIT,
    nominal_action=np.concatenate([_LEFT_NOMINAL, _RIGHT_NOMINAL]),
    action_scale=np.concatenate([_LEG_SCALE, _LEG_SCALE]),
    action_low=np.concatenate([_LEG_LOW, _LEG_LOW]),
    action_high=np.concatenate([_LEG_HIGH, _LEG_HIGH]),
    seed_gains=np.concatenate([_LEG_GAINS, _LEG_GAINS]),
    obs_scale=np.array([0.05, 0.05, 0.1, 0.5, 0.5, 0.5, 0.05, 0.15]),
    obs_std_floor=np.array([0.005, 0.005, 0.01, 0.05, 0.05, 0.05, 0.02, 0.02]),
    reward=RewardWeights(
        roll=45.0,
        pitch=45.0,
        yaw=35.0,
        height=200.0,
        velocity=5.0,
        progress=100.0,
        nominal_velocity=0.25,
        lateral=20.0,
    ),
    termination=Termination(
        max_abs_pitch=math.radians(35.0),
        max_abs_roll=math.radians(30.0),
        min_height=0.60,
        max_height=1.20,
    ),
    initial_height=GAIT.hip_height,
    foot_radius=0.0,
    sensors=sensors,
    observe=observe,
    joint_targets=joint_targets,
    support_update=support_update,
    torso_pose=torso_pose,
    initial_qpos=initial_qpos,
    kinematics={"thigh": THIGH, "shin": SHIN, "hip_offset": HIP_OFFSET},
    terrain_sensing=True,
    foot_half_length=FOOT_HALF_LENGTH,
    terrain_window=TERRAIN_WINDOW,
    actuator_gain_scale=actuator_gain_scale,
    # left <-> right: roll, yaw, their rates and the support roll change sign; the legs
    # swap, and each leg's steering and y-shift change sign
    mirror=(
        np.array([-1.0, 1.0, -1.0, -1.0, 1.0, -1.0, -1.0, 1.0]),
        np.array([5, 6, 7, 8, 9, 0, 1, 2, 3, 4]),
        np.array([1.0, -1.0, 1.0, -1.0, 1.0] * 2),
    ),
    experiments=ExperimentDefaults(
        train={
            "iterations": 30,
            "run_dir": "runs/digit",
            "ars": {"n_directions": 8, "tracks_per_direction": 1, "episode_seconds": 7.0},
            "tracks": {
                "run_up_m": 1.0,
                "slope_length_m": (2.0, 3.0),
                "start_range_m": (-0.5, 0.8),
            },
            "warmup_rollouts": 8,
        },
        # a coarse grid up to about 10 body weights (48 kg) per second of push
        push_forces_n=(20.0, 40.0, 60.0, 80.0, 100.0, 120.0, 150.0, 200.0, 250.0, 300.0)
        + (400.0, 500.0, 650.0, 800.0),
        push_durations_s=(0.1, 0.2, 0.3),  # the paper's range
        push_phases=4,  # Digit's walks cost more
        # the paper's longitudinal and lateral pushes at t = 1.5 s, for 0.1, 0.2 and 0.3 s
        push_tests=tuple(
            dict(
                name=f"fx{fx:+g}_fy{fy:+g}_dur{dur:g}",
                track="0:1",
                t=1.5,
                fx=fx,
                fy=fy,
                dur=dur,
                seconds=8.0,
                claim=claim,
            )
            for fx, fy, claim in (
                (-120.0, 0.0, "pitch settles within ~0.5 deg (backward push)"),
                (100.0, 0.0, "pitch settles within ~2 deg (forward push)"),
                (0.0, -40.0, "roll settles within ~0.5 deg"),
                (0.0, 40.0, "roll settles within ~0.5 deg"),
            )
            for dur in (0.1, 0.2, 0.3)
        ),
        slope_sweep_seconds=40.0,  # the slower gait needs them to get past the slope's end
        acceptance_min_distance_m=3.0,
        report_slope_walks=(
            ("15 deg incline", "0:1,15:4,0:10"),
            ("15 deg decline", "0:1,-15:4,0:10"),
        ),
        report_slope_claim="Fig. 3: Digit on {label}: torso within about +-3 deg",
        paper_n_params="80 (10x8)",
    ),
)
