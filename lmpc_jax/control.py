"""One control step, written once against the array API (numpy on a robot, jax in training).

observation -> normalise -> a = M s -> semi-ellipse at each leg's phase -> foot targets ->
inverse kinematics -> joint targets q*. The joint PD law tau = kp (q* - q) - kd qdot is
applied by the actuators at every physics substep (see `pd_torque`).

Controller state (dict): phase (gait clock in [0, 1)), support_pitch / support_roll
(rad), the support-plane estimate, velocity (2,) (m/s), the base velocity estimate
of robots that need one, and the online IMU calibration of robots that use one
(`Controller.calibrate`): pitch_offset / roll_offset (rad), feet_x (n_legs,) (m),
clock (s). The controller's input is the sensor dict of the world layer's sensor model
(`lmpc_jax.world.sensors.read_sensors`): what a robot measures.
"""

from __future__ import annotations

from lmpc_jax import faults, gait, policy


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
        # the contact debounce (`Controller.debounce_contacts`): how many steps in a row
        # each raw switch has read otherwise than "contact" (n_legs,)
        "contact_count": xp.zeros((n_legs,)),
        # the remembered footholds (Rabbit's foothold_memory): which feet were planted at
        # the last step (none at the start), the control steps since each was (1e9: never),
        # each foot's foothold and its position then
        # (x, z in the gravity frame at the hip, m, (n_legs, 2)), and the hip's last
        # motion as the planted feet saw it (m per control step, (2,))
        "planted": xp.zeros((n_legs,), dtype=bool),
        "foothold_age": xp.full((n_legs,), 1e9),
        "foothold": xp.zeros((n_legs, 2)),
        "feet_last": xp.zeros((n_legs, 2)),
        "foot_motion": xp.zeros((2,)),
        # for controllers that confirm a landing at the next step (Rabbit's
        # landing_check): the support-plane pitch the last step's landing gives (rad),
        # and the feet that landed then (n_legs,)
        "support_next": zero,
        "landing": xp.zeros((n_legs,), dtype=bool),
        # the state estimator's horizontal base velocity (m/s, heading frame: x forward,
        # y left), for robots whose controller estimates it (Digit); unused by the others
        "velocity": xp.zeros((2,)),
        # the online IMU calibration (`Controller.calibrate`, when enabled): the
        # estimated pitch and roll offsets (rad), the feet's x in the gravity frame at
        # the last step (m, Rabbit's kinematic speed) and the time since the start,
        # capped (s)
        "pitch_offset": zero,
        "roll_offset": zero,
        # the terrain sensor's roll and pitch bias estimate (rad), for robots with
        # terrain perception whose calibration reads it (Digit's terrain_level_start)
        "terrain_offset": xp.zeros((2,)),
        "feet_x": xp.zeros((n_legs,)),
        "clock": zero,
        # a fast estimate of the forward walking speed (m/s) from the planted feet's
        # kinematics, for controllers that lengthen the step when pushed (Rabbit's
        # overspeed_step); 0 and unused otherwise
        "speed_fast": zero,
        # the complementary filter's IMU pitch at the last step (rad), for controllers
        # that filter it (Rabbit's imu_filter)
        "pitch_filtered": zero,
        # the gyro's pitch rate at the last step (rad/s), for that filter's trapezoid
        "pitch_rate_last": zero,
    }


def gain_scale(robot, ctrl_state, s, dt: float | None = None):
    """Factor (nu,) on the actuators' kp and kd for the coming control step, or None.

    It is taken at the phase the step actuates: after the controller's calibration
    (`corrected`: `Controller.calibrate` holds the phase while the robot stands), as in
    `control_step`. dt: the control period (s): ctrl_state is the state before the step
    (the MuJoCo C episode, the C controller) and the calibration is run on it first;
    None: ctrl_state is already calibrated (the MJX environment keeps it so)."""
    if robot.actuator_gain_scale is None:
        return None
    if dt is not None and robot.controller.calibrates:
        ctrl_state, s = corrected(robot, ctrl_state, s, dt)
    return robot.actuator_gain_scale(ctrl_state["phase"], s)


def corrected(robot, ctrl_state, s, dt: float):
    """(ctrl_state, s) with the sensors as the rest of the step reads them: the contact
    switches debounced (`Controller.debounce_contacts`), then the controller's online
    calibration (`Controller.calibrate`). dt: control period (s)."""
    ctrl_state, s = robot.controller.debounce_contacts(ctrl_state, s)
    return robot.controller.calibrate(ctrl_state, s, dt)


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
    """One control step: perceive, a = policy(obs), actuate; bad (non-finite or
    out-of-range) sensor readings take the fallback of `lmpc_jax.faults` (hold, then damp).

    Returns (joint_targets, new_ctrl_state, obs, action). s: the robot's sensors
    (robot.sensors(qpos, qvel, contact)); dt: control period (s).
    """
    return faults.guarded(_step, robot, params, ctrl_state, s, dt)


def _step(robot, params, ctrl_state, s, dt: float):
    """The control step on good sensor readings (see `control_step`)."""
    ctrl_state, s = corrected(robot, ctrl_state, s, dt)
    ctrl_state, obs = perceive(robot, ctrl_state, s, dt)
    action = policy.act(params, obs)
    targets, ctrl_state = actuate(robot, action, ctrl_state, s, dt)
    return targets, ctrl_state, obs, action


def pd_torque(q_target, q, qdot, kp, kd, limit):
    """Joint PD law (N m): clip(kp (q* - q) - kd qdot, -limit, limit); never NaN (a
    non-finite error or rate gives no torque, `faults.pd_torque`)."""
    return faults.pd_torque(q_target, q, qdot, kp, kd, limit)
