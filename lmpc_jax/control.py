"""One control step, written once against the array API (numpy on a robot, jax in training).

observation -> normalise -> a = M s -> semi-ellipse at each leg's phase -> foot targets ->
inverse kinematics -> joint targets q*. The joint PD law tau = kp (q* - q) - kd qdot is
applied by the actuators at every physics substep (see `pd_torque`).

Controller state (dict): phase (gait clock in [0, 1)) and support_pitch / support_roll
(rad), the support-plane estimate.
"""

from __future__ import annotations

from lmpc_jax import gait, policy
from lmpc_jax._xp import namespace

#: a foot is in contact when its clearance above the terrain is below this (m)
CONTACT_CLEARANCE = 0.005


def initial_state(n_legs: int, xp=None):
    """Controller state at the start of an episode: phase 0, flat support, feet down."""
    if xp is None:
        import numpy as xp
    zero = xp.asarray(0.0)
    return {
        "phase": zero,
        "support_pitch": zero,
        "support_roll": zero,
        "contact": xp.ones((n_legs,), dtype=bool),
    }


def sole_planes(robot, track_bp, foot_x):
    """Height (m) and pitch (rad) of the plane under each foot, (..., n_legs) each: the
    plane a flat sole rests on (`terrain.support_plane`, robot.foot_half_length), or the
    track under a point foot (then the height is exactly `terrain.height`)."""
    from lmpc_jax import terrain

    pos, _, pitch = terrain.support_plane(track_bp, foot_x, robot.foot_half_length)
    return pos[..., 2], pitch


def foot_contacts(robot, track_bp, foot_pos, ground=None):
    """Contact switches from the feet's positions (..., n_legs, 3) over the track: bool.
    ground: the height under each foot (`sole_planes`), if already computed."""
    from lmpc_jax import terrain

    if ground is None:  # point feet: the track's height; flat soles: the plane they rest
        # on (above the track where a sole spans a valley)
        x = foot_pos[..., 0]
        if robot.foot_half_length > 0:
            ground = sole_planes(robot, track_bp, x)[0]
        else:
            ground = terrain.height(track_bp, x)
    return foot_pos[..., 2] - robot.foot_radius - ground < CONTACT_CLEARANCE


def terrain_reading(robot, track_bp, qpos, qvel, foot_pos, foot_pitch=None):
    """What a robot with terrain perception reads from the track (rad): the support plane's
    pitch and roll under the torso (the chord of the track over robot.terrain_window on
    either side), and under each foot (..., n_legs: the plane its sole rests on,
    robot.foot_half_length; `sole_planes`, passed in if already computed); see
    `terrain.support_plane`. Tracks run along x, so their roll is 0."""
    from lmpc_jax import terrain

    xp = namespace(qpos, foot_pos)
    x = robot.torso_pose(qpos, qvel)["x"]
    pitch = terrain.support_plane(track_bp, x, robot.terrain_window)[2]
    if foot_pitch is None:
        foot_pitch = sole_planes(robot, track_bp, foot_pos[..., 0])[1]
    return {
        "pitch": pitch,
        "roll": xp.zeros_like(pitch),
        "foot_pitch": foot_pitch,
        "foot_roll": xp.zeros_like(foot_pitch),
    }


def read_sensors(robot, track_bp, qpos, qvel, foot_pos):
    """The robot's sensors (robot.sensors) from the physics state, the same in both backends:
    foot contact switches, and the terrain reading for robots with `terrain_sensing` (the
    plane under each sole computed once for both)."""
    if not robot.terrain_sensing:
        return robot.sensors(qpos, qvel, foot_contacts(robot, track_bp, foot_pos))
    ground, foot_pitch = sole_planes(robot, track_bp, foot_pos[..., 0])
    contact = foot_contacts(robot, track_bp, foot_pos, ground)
    terrain_in = terrain_reading(robot, track_bp, qpos, qvel, foot_pos, foot_pitch)
    return robot.sensors(qpos, qvel, contact, terrain=terrain_in)


def gain_scale(robot, ctrl_state, s):
    """Factor (nu,) on the actuators' kp and kd for the coming control step, or None."""
    if robot.actuator_gain_scale is None:
        return None
    return robot.actuator_gain_scale(ctrl_state["phase"], s)


def perceive(robot, ctrl_state, s, dt: float):
    """Refresh the support-plane estimate from the sensors and form the observation.

    Returns (new_ctrl_state, obs (n,)). dt: control period (s).
    """
    touchdown = gait.touchdowns(ctrl_state["phase"], robot.gait.frequency, dt, robot.n_legs)
    ctrl_state = robot.support_update(ctrl_state, s, touchdown)
    return ctrl_state, robot.observe(s, ctrl_state)


def actuate(robot, action, ctrl_state, s, dt: float):
    """Joint targets q* for `action` at the current phase; advance the phase clock.

    Returns (joint_targets (nu,), new_ctrl_state).
    """
    phase = ctrl_state["phase"]
    # the controller's own state (support-plane estimate) is visible to the gait as s["ctrl"]
    targets = robot.joint_targets(action, phase, {**s, "ctrl": ctrl_state})
    return targets, {**ctrl_state, "phase": gait.advance(phase, robot.gait.frequency, dt)}


def control_step(robot, params, ctrl_state, s, dt: float):
    """One control step: perceive, a = policy(obs), actuate.

    Returns (joint_targets, new_ctrl_state, obs, action). s: the robot's sensors
    (robot.sensors(qpos, qvel, contact)); dt: control period (s).
    """
    ctrl_state, obs = perceive(robot, ctrl_state, s, dt)
    action = policy.act(params, obs)
    targets, ctrl_state = actuate(robot, action, ctrl_state, s, dt)
    return targets, ctrl_state, obs, action


def pd_torque(q_target, q, qdot, kp, kd, limit):
    """Joint PD law (N m): clip(kp (q* - q) - kd qdot, -limit, limit)."""
    xp = namespace(q_target, q, qdot)
    return xp.clip(kp * (q_target - q) - kd * qdot, -limit, limit)
