"""Digit-like 3D biped (mjcf/digit.xml, built from published figures; not Agility's model).

Policy 10x8 = 80 parameters: (torso roll, pitch, yaw, their rates (gyro), support-plane roll
and pitch) -> per leg (step length, steering angle, x-, y-, z-shift); each leg has its own
ellipse, the legs half a cycle apart. The support plane is read from the terrain (the
paper reads it from the simulator for Digit), see `world.sensors.terrain_reading`.

Leg IK (the paper's Sec. II-A, solved in closed form for this model, `digit_kinematics`):
the ankle target relative to the hip is a virtual leg of roll (hip roll, from the lateral
offset), and of length and pitch in the rolled sagittal plane, solved by the 2R IK of
`kinematics.ik_2r`. Ankle regulation: the ankle pitch and roll targets keep the foot
parallel to the support plane under it; the ankle PD gains drop to 7.5 % around touchdown
(`DigitController.actuator_gain_scale`) so the foot lands nearly passive. The tuned
constants of the controller are `DigitController`'s fields (DIGIT.controller).
"""

from __future__ import annotations

import math

import numpy as np

from lmpc_jax._xp import namespace
from lmpc_jax.robots.base import (
    Behaviour,
    ExperimentDefaults,
    RewardWeights,
    RobotSpec,
    Termination,
)
from lmpc_jax.robots.digit_controller import (  # noqa: F401
    GAIT,
    N_PER_LEG,
    START_STEP,
    DigitController,
    stand_joints,
)
from lmpc_jax.robots.digit_kinematics import (  # noqa: F401 (re-exported)
    ANKLE_HEIGHT,
    HIP_OFFSET,
    SHIN,
    THIGH,
    ankle_targets,
    leg_fk,
    leg_ik,
    quat_to_rpy,
)

FOOT_HALF_LENGTH = 0.12  #: half-length of the box foot's sole (mjcf/digit.xml), m
#: half-width of the stretch of track under the torso whose chord is the perceived
#: support plane (m): the estimate turns over 0.3 m of walking across a kink
TERRAIN_WINDOW = 0.15
#: the terrain sensor's stair detection: a riser within this far of the torso along x (m)
STAIR_WINDOW = 1.0
#: the terrain sensor's uneven-ground detection: a slope or cross-slope change of at
#: least UNEVEN_MIN_CHANGE (rad) within UNEVEN_WINDOW of the torso along x (m)
UNEVEN_WINDOW = 1.0
UNEVEN_MIN_CHANGE = math.radians(3.0)
JOINTS_PER_LEG = 6  #: hip roll, hip yaw, hip pitch, knee, ankle pitch, ankle roll
ANKLES = np.array([4, 5, 10, 11])


def sensors(qpos, qvel, contact, terrain=None):
    """What the robot measures: IMU (torso roll, pitch, yaw (rad); gyro rates (rad/s) in
    the torso frame, as MuJoCo's free joint gives them), joint encoders (q (rad), qd
    (rad/s), (..., 12) each), contact switches (bool, (..., 2)) and the terrain reading
    (support plane under the torso and under each foot, rad; stairs: 1.0 where the
    terrain sensor sees a stair edge within STAIR_WINDOW of the torso, else 0.0; uneven:
    1.0 where it sees the slope or cross-slope change by UNEVEN_MIN_CHANGE or more within
    UNEVEN_WINDOW, else 0.0). Nothing
    else: the base's position and linear velocity (qpos[0:3], qvel[0:3]) are not read."""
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
        # gyro (rad/s): MuJoCo's free joint gives the angular velocity in the torso frame
        "roll_rate": qvel[..., 3],
        "pitch_rate": qvel[..., 4],
        "yaw_rate": qvel[..., 5],
        "q": qpos[..., 7:19],
        # joint encoder rates (rad/s); the base's linear velocity qvel[0:3] is not measured:
        # the controller estimates it (DigitController.estimate_velocity)
        "qd": qvel[..., 6:18],
        "contact": contact,
        "terrain_pitch": terrain["pitch"],
        "terrain_roll": terrain["roll"],
        "foot_pitch": terrain["foot_pitch"],
        "foot_roll": terrain["foot_roll"],
        "stairs": terrain["stairs"] if "stairs" in terrain else xp.zeros_like(roll),
        "uneven": terrain["uneven"] if "uneven" in terrain else xp.zeros_like(roll),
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


def initial_qpos(x, z_ground, slope, step_length=START_STEP):
    """Standing upright at phase 0 (left foot ahead) with both feet flat on the plane of the
    given slope through the ground under the pelvis."""
    xp = namespace(x, z_ground, slope)
    x = xp.asarray(x)
    h = GAIT.hip_height
    ones = xp.ones_like(x)
    fx = xp.stack([0.5 * step_length * ones, -0.5 * step_length * ones], -1)
    t = xp.tan(slope)[..., None]
    fz = -(h - ANKLE_HEIGHT / xp.cos(slope)[..., None]) + fx * t + 0.002
    slope2 = xp.asarray(slope)[..., None] * xp.ones_like(fx)
    joints = stand_joints(fx, fz, slope2)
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
#: nominal action per leg: step length 10 cm, x-shift -9 cm, feet 4.52 cm outside the
#: hips: about 0.53 m/s (the speed follows the x-shift, about -0.05 m/s per cm; a grid over
#: step length and x-shift on flat and +-14 deg tracks, the seed in MuJoCo C, with
#: DigitController.stance_hip_lead and ellipse_shear; until issue 14 step 0.74 cm, x-shift
#: -4.18 cm: 0.2 m/s)
_LEFT_NOMINAL = np.array([0.10, 0.0, -0.09, 0.0452, 0.0])
_RIGHT_NOMINAL = np.array([0.10, 0.0, -0.09, -0.0452, 0.0])
_LEG_SCALE = np.array([0.04, 0.05, 0.02, 0.02, 0.02])
_LEG_LOW = np.array([-0.5, -0.35, -0.2, -0.15, -0.12])
_LEG_HIGH = np.array([0.6, 0.35, 0.2, 0.15, 0.12])


def _nominal(step, x_shift, y_out):
    """a0: per leg (step length, steering, x-, y-, z-shift), the feet y_out outside."""
    return (step, 0.0, x_shift, y_out, 0.0, step, 0.0, x_shift, -y_out, 0.0)


#: behaviours other than forward walking (`lmpc_jax.behaviours`): the robot's own feedback
#: gains; the speed follows the ellipses' x-shift (about -0.045 m/s per cm: the swing foot
#: is placed by the level-frame ellipse plus the velocity term, and a foot put down ahead
#: of the hip brakes), found by a grid over (step length, x-shift) on flat ground in the
#: CPU runtime.
BEHAVIOURS = {
    "backward": Behaviour(
        nominal_action=_nominal(-0.10, 0.040, 0.0452),
        nominal_velocity=-0.2,
        progress=-100.0,
        description="nominal step -0.10 m, ellipses 4 cm ahead of the hips: about -0.19 m/s",
    ),
    "in_place": Behaviour(
        nominal_action=_nominal(0.0, 0.005, 0.0452),
        nominal_velocity=0.0,
        progress=0.0,
        description="nominal step 0 m, ellipses 0.5 cm ahead of the hips: zero mean speed",
    ),
}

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
        pitch=100.0,  # the paper's 45 let ARS lean the torso 3-7 deg at 0.55 m/s
        yaw=35.0,
        height=200.0,
        velocity=5.0,
        progress=100.0,
        nominal_velocity=0.55,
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
    controller=DigitController(),
    torso_pose=torso_pose,
    initial_qpos=initial_qpos,
    kinematics={"thigh": THIGH, "shin": SHIN, "hip_offset": HIP_OFFSET},
    terrain_sensing=True,
    foot_half_length=FOOT_HALF_LENGTH,
    terrain_window=TERRAIN_WINDOW,
    stair_window=STAIR_WINDOW,
    uneven_window=UNEVEN_WINDOW,
    uneven_min_change=UNEVEN_MIN_CHANGE,
    # MuJoCo C: at most 16 touching at once (soles' corners on two pieces each, the legs)
    mjx_terrain_contacts=32,
    # left <-> right: roll, yaw, their rates and the support roll change sign; the legs
    # swap, and each leg's steering and y-shift change sign
    mirror=(
        np.array([-1.0, 1.0, -1.0, -1.0, 1.0, -1.0, -1.0, 1.0]),
        np.array([5, 6, 7, 8, 9, 0, 1, 2, 3, 4]),
        np.array([1.0, -1.0, 1.0, -1.0, 1.0] * 2),
    ),
    behaviours=BEHAVIOURS,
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
        # walking backwards with digit_slopes's controller (the estimator's lateral
        # placement, the terrain handling): with the description's own constants (no
        # lateral placement) a 60 N sideways push toppled it. Its level-start calibrations
        # off: started on an 8 deg slope (a backward walker starts there) they read the
        # slope as sensor bias and the robot ran downhill (TUNE 1002). Stepping in place
        # keeps the description's constants: with digit_slopes's it drifted 1.1 m in 20 s
        # in MJX (0.08 m in MuJoCo C), beyond its 0.3 m criterion
        behaviour_controller={"backward": "digit_slopes"},
        behaviour_controller_changes={"level_start": 0.0, "terrain_level_start": 0.0},
        report_slope_walks=(
            ("15 deg incline", "0:1,15:4,0:10"),
            ("15 deg decline", "0:1,-15:4,0:10"),
        ),
        report_slope_claim="Fig. 3: Digit on {label}: torso within about +-3 deg",
        paper_n_params="80 (10x8)",
    ),
)
