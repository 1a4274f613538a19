"""Robots as descriptions: the registry, and controller constants as data that can be swept
(numpy and jitted JAX agree, and the joint targets move by the expected amount)."""

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from lmpc_jax import behaviours, control, policy
from lmpc_jax.robots import REGISTRY, ROBOTS, UnknownRobotError, digit, get_robot
from lmpc_jax.robots.base import Controller

DIGIT = get_robot("digit")
RABBIT = get_robot("rabbit")


def _swept(robot, **constants):
    return dataclasses.replace(robot, controller=dataclasses.replace(robot.controller, **constants))


def test_registry():
    assert ROBOTS == tuple(REGISTRY) == ("rabbit", "digit")
    for name in ROBOTS:
        robot = get_robot(name)
        assert robot.name == name and get_robot(name) is robot
        assert isinstance(robot.controller, Controller)
        assert dataclasses.is_dataclass(robot.controller)
        assert all(isinstance(v, float) for v in robot.controller.constants().values())
        assert robot.torso_body == "torso"
    for bad in ("cassie", "", None, ["rabbit"]):
        with pytest.raises(UnknownRobotError, match="; choose one of: rabbit, digit"):
            get_robot(bad)


def test_controller_methods_are_the_specs_callables():
    assert DIGIT.joint_targets == DIGIT.controller.joint_targets
    assert DIGIT.support_update == DIGIT.controller.support_update
    assert DIGIT.actuator_gain_scale == DIGIT.controller.actuator_gain_scale
    assert RABBIT.actuator_gain_scale is None
    # the description's defaults are the values the shipped policies were made with
    assert DIGIT.controller.stance_servo == 0.8122
    assert DIGIT.controller.velocity_placement == 0.1573
    assert RABBIT.controller.level_fraction == 0.9
    assert RABBIT.controller.max_support_pitch == math.radians(30.0)


def _digit_targets(robot, xp, q_legs, vx, phase=0.25):
    """Joint targets (numpy, or jitted JAX in double precision) of an upright, level torso
    with the given leg joints on flat ground, moving at vx (m/s)."""
    qpos = np.zeros(19)
    qpos[2], qpos[3] = 0.93, 1.0
    qpos[7:] = q_legs
    qvel = np.zeros(18)
    a0 = np.asarray(DIGIT.nominal_action)

    def targets(xp, qpos, qvel):
        s = robot.sensors(qpos, qvel, xp.asarray([True, False]))
        # the base velocity is the controller's estimate (its state), not a sensor
        ctrl = {**control.initial_state(2, xp=xp), "velocity": xp.asarray([vx, 0.0])}
        return robot.joint_targets(xp.asarray(a0), xp.asarray(phase), {**s, "ctrl": ctrl})

    if xp is np:
        return targets(np, qpos, qvel)
    with jax.enable_x64(True):
        return np.asarray(jax.jit(lambda a, b: targets(jnp, a, b))(qpos, qvel))


Q_LEGS = np.array([0.02, 0.0, -0.45, 0.65, 0.0, 0.0, -0.03, 0.0, -0.35, 0.55, 0.0, 0.0])


@pytest.mark.parametrize("xp", [np, jnp], ids=["numpy", "jax"])
def test_swept_stance_servo_moves_the_stance_target(xp):
    """At mid-stance of the left leg the ankle's horizontal target is the ellipse's moved
    stance_servo of the way to the foot's actual position: sweeping stance_servo from b to
    b' moves it by (b' - b) (actual - ellipse); the swing leg does not move."""
    c = DIGIT.controller
    swept = _swept(DIGIT, stance_servo=0.5)
    t0 = _digit_targets(DIGIT, xp, Q_LEGS, 0.0)
    t1 = _digit_targets(swept, xp, Q_LEGS, 0.0)
    np.testing.assert_allclose(t1, _digit_targets(swept, np, Q_LEGS, 0.0), atol=1e-12, rtol=0)
    x_e, y_e, _ = c.foot_targets(DIGIT.nominal_action, np.asarray(0.25), 0.0)
    xa, ya, _ = digit.leg_fk(Q_LEGS[0], Q_LEGS[2], Q_LEGS[3], Q_LEGS[1])

    def ankle(t):
        return digit.leg_fk(t[0] - c.stance_hip_roll, t[2], t[3], t[1])

    (x0, y0, z0), (x1, y1, z1) = ankle(t0), ankle(t1)
    assert x1 - x0 == pytest.approx((0.5 - c.stance_servo) * (xa - x_e[0]), abs=1e-9)
    assert y1 - y0 == pytest.approx((0.5 - c.stance_servo) * (ya - y_e[0]), abs=1e-9)
    assert abs(x1 - x0) > 1e-3  # a real change
    assert z1 == pytest.approx(z0, abs=1e-9)
    np.testing.assert_allclose(t1[6:], t0[6:], atol=1e-12)


@pytest.mark.parametrize("xp", [np, jnp], ids=["numpy", "jax"])
def test_swept_velocity_placement_moves_the_swing_foot(xp):
    """At vx = 0.5 m/s the swing foot (right leg at phase 0.25) lands 0.5 x
    velocity_placement ahead: sweeping it by +0.1 s moves the target 5 cm."""
    swept = _swept(DIGIT, velocity_placement=DIGIT.controller.velocity_placement + 0.1)
    t0 = _digit_targets(DIGIT, xp, Q_LEGS, 0.5)
    t1 = _digit_targets(swept, xp, Q_LEGS, 0.5)
    np.testing.assert_allclose(t1, _digit_targets(swept, np, Q_LEGS, 0.5), atol=1e-12, rtol=0)
    x0 = digit.leg_fk(t0[6], t0[8], t0[9], t0[7])[0]
    x1 = digit.leg_fk(t1[6], t1[8], t1[9], t1[7])[0]
    assert x1 - x0 == pytest.approx(0.5 * 0.1, abs=1e-9)
    np.testing.assert_allclose(t1[:6], t0[:6], atol=1e-12)  # the stance leg


def test_swept_passive_ankle_gain_and_support_filter():
    swept = _swept(DIGIT, passive_ankle_gain=0.2, support_filter=0.5)
    s = {"pitch": np.asarray(0.0)}
    g = swept.actuator_gain_scale(np.asarray(0.01), s)
    np.testing.assert_allclose(g[digit.ANKLES[:2]], 0.2)
    cs = control.initial_state(2, xp=np)
    qpos = np.zeros(19)
    qpos[3] = 1.0
    s = digit.sensors(qpos, np.zeros(18), np.array([True, False]))
    s = {**s, "terrain_pitch": np.asarray(0.2), "terrain_roll": np.asarray(0.0)}
    assert float(swept.support_update(cs, s, None)["support_pitch"]) == pytest.approx(0.1)


def test_swept_rabbit_slope_follow():
    """Rabbit's ellipse is sheared by slope_follow of the support slope: z += k x tan(a);
    sweeping k from 0.5 to 0 moves the foot targets (FK, torso upright) by -0.5 x tan(a)."""
    from lmpc_jax import kinematics

    flat = _swept(RABBIT, slope_follow=0.0)
    alpha = 0.2
    s = {"pitch": np.asarray(0.0), "ctrl": {"support_pitch": np.asarray(alpha)}}
    action, phase = np.array([0.2, 0.01, 0.0]), np.asarray(0.1)
    t0, t1 = RABBIT.joint_targets(action, phase, s), flat.joint_targets(action, phase, s)
    x0, z0 = kinematics.fk_2r(t0[0::2], t0[1::2], 0.4, 0.4)
    x1, z1 = kinematics.fk_2r(t1[0::2], t1[1::2], 0.4, 0.4)
    np.testing.assert_allclose(x1, x0, atol=1e-9)
    np.testing.assert_allclose(z0 - z1, 0.5 * x0 * math.tan(alpha), atol=1e-9)
    assert np.max(np.abs(z0 - z1)) > 1e-3


@pytest.mark.parametrize("robot_name", ["rabbit", "digit"])
def test_swept_robot_steps_in_numpy_and_jitted_jax(robot_name):
    """A swept description is a working robot: the whole control step (perceive, policy,
    actuate) agrees in numpy and jitted JAX, and differs from the default robot's."""
    robot = get_robot(robot_name)
    sweep = {"rabbit": {"level_fraction": 0.7}, "digit": {"stance_level": 0.6, "ramp": 0.1}}
    swept = _swept(robot, **sweep[robot_name])
    rng = np.random.default_rng(0)
    p = policy.seed_params(robot)
    nq, nv = (7, 7) if robot_name == "rabbit" else (19, 18)
    qpos = np.zeros(nq)
    if robot_name == "rabbit":
        qpos[2:] = [0.1, -0.3, 0.5, 0.2, 0.4]
    else:
        qpos[2], qpos[3] = 0.93, 1.0
        qpos[4] = 0.05  # rolled and
        qpos[5] = 0.04  # pitched
        qpos[3:7] /= np.linalg.norm(qpos[3:7])
        qpos[7:] = Q_LEGS
    qvel = rng.normal(0, 0.3, nv)

    def step(r, xp, qpos, qvel):
        s = r.sensors(xp.asarray(qpos), xp.asarray(qvel), xp.asarray([True, False]))
        cs = {**control.initial_state(2, xp=xp), "phase": xp.asarray(0.05)}
        pp = {k: xp.asarray(v) for k, v in p.items()}
        return control.control_step(r, pp, cs, s, 0.01)[0]

    with jax.enable_x64(True):
        jn = np.asarray(jax.jit(lambda a, b: step(swept, jnp, a, b))(qpos, qvel))
    nn = step(swept, np, qpos, qvel)
    np.testing.assert_allclose(jn, nn, atol=1e-9, rtol=0)
    assert np.max(np.abs(nn - step(robot, np, qpos, qvel))) > 1e-4


def test_behaviours_live_in_the_descriptions():
    assert set(RABBIT.behaviours) == set(DIGIT.behaviours) == {"backward", "in_place"}
    assert behaviours.behaviour("rabbit", "backward") is RABBIT.behaviours["backward"]
    assert behaviours.TABLE["digit"]["in_place"] is DIGIT.behaviours["in_place"]
    # a behaviour keeps the (swept) controller
    swept = _swept(DIGIT, stance_servo=0.7)
    back = behaviours.apply(swept, "backward")
    assert back.controller == swept.controller
    np.testing.assert_array_equal(back.nominal_action, DIGIT.behaviours["backward"].nominal_action)
    with pytest.raises(behaviours.UnknownBehaviourError, match="no settings for robot 'cassie'"):
        behaviours.behaviour("cassie", "backward")
