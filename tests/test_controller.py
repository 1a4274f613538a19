import jax
import jax.numpy as jnp
import numpy as np

from lmpc_jax import control, policy
from lmpc_jax.robots import get_robot

ROBOT = get_robot("rabbit")


def _random_inputs(rng, n):
    qpos = np.zeros((n, 7))
    qpos[:, 2] = rng.uniform(-0.4, 0.4, n)
    qpos[:, 3:7] = rng.uniform([-0.6, 0.0, -0.6, 0.0], [0.6, 1.2, 0.6, 1.2], (n, 4))
    qvel = rng.normal(0, 1, (n, 7))
    contact = rng.uniform(size=(n, 2)) < 0.6
    phase = rng.uniform(0, 1, n)
    support = rng.uniform(-0.3, 0.3, n)
    prev_contact = rng.uniform(size=(n, 2)) < 0.5
    return qpos, qvel, contact, phase, support, prev_contact


def _params(rng):
    p = policy.seed_params(ROBOT)
    p["M"] = p["M"] + rng.normal(0, 0.5, p["M"].shape)
    p["mu"] = rng.normal(0, 0.05, 3)
    return p


def _step(xp, p, qpos, qvel, contact, phase, support, prev, robot=ROBOT):
    s = robot.sensors(xp.asarray(qpos), xp.asarray(qvel), xp.asarray(contact))
    cs = {
        "phase": xp.asarray(phase),
        "support_pitch": xp.asarray(support),
        "support_roll": xp.asarray(0.0),
        "contact": xp.asarray(prev),
    }
    p = {k: xp.asarray(v) for k, v in p.items()}
    return control.control_step(robot, p, cs, s, 0.01)


def test_numpy_and_jax_controllers_agree():
    rng = np.random.default_rng(0)
    p = _params(rng)
    with jax.enable_x64(True):
        step_jax = jax.jit(lambda *a: _step(jnp, p, *a))  # one compile for all 200 cases
        inputs = _random_inputs(rng, 200)
        for i in range(200):
            args = [a[i] for a in inputs]
            tn, csn, on, an = _step(np, p, *args)
            tj, csj, oj, aj = step_jax(*args)
            np.testing.assert_allclose(np.asarray(tj), tn, atol=1e-6, rtol=0)
            np.testing.assert_allclose(np.asarray(aj), an, atol=1e-6, rtol=0)
            np.testing.assert_allclose(np.asarray(oj), on, atol=1e-6, rtol=0)
            np.testing.assert_allclose(float(csj["support_pitch"]), csn["support_pitch"], atol=1e-6)
            np.testing.assert_allclose(float(csj["phase"]), csn["phase"], atol=1e-12)


def test_numpy_and_jax_agree_with_handover_updates_and_a_support_filter():
    import dataclasses

    ctrl = dataclasses.replace(ROBOT.controller, handover_update=1.0, support_filter=0.6)
    robot = dataclasses.replace(ROBOT, controller=ctrl)
    rng = np.random.default_rng(5)
    p = _params(rng)
    inputs = _random_inputs(rng, 200)
    with jax.enable_x64(True):
        step_jax = jax.jit(lambda *a: _step(jnp, p, *a, robot=robot))
        moved = 0
        for i in range(200):
            args = [a[i] for a in inputs]
            tn, csn, _, _ = _step(np, p, *args, robot=robot)
            tj, csj, _, _ = step_jax(*args)
            np.testing.assert_allclose(np.asarray(tj), tn, atol=1e-6, rtol=0)
            np.testing.assert_allclose(float(csj["support_pitch"]), csn["support_pitch"], atol=1e-9)
            moved += int(abs(float(csn["support_pitch"]) - args[4]) > 1e-9)
    assert moved > 20  # the estimate was refreshed in many of the cases


def test_numpy_and_jax_agree_in_float32_batch():
    rng = np.random.default_rng(1)
    p = _params(rng)
    args = _random_inputs(rng, 512)
    tn, _, _, _ = _step(np, p, *args)
    tj, _, _, _ = jax.jit(lambda *a: _step(jnp, p, *a))(*args)
    np.testing.assert_allclose(np.asarray(tj), tn, atol=2e-5, rtol=0)


def test_seed_policy_is_eqs_1_and_4():
    p = policy.seed_params(ROBOT)
    K = policy.physical_gains(p)
    np.testing.assert_allclose(K, ROBOT.seed_gains, atol=1e-12)
    obs = np.array([0.1, -0.2, 0.05])
    a = policy.act(p, obs)
    expected = np.clip(
        ROBOT.nominal_action + ROBOT.seed_gains @ obs, ROBOT.action_low, ROBOT.action_high
    )
    np.testing.assert_allclose(a, expected, atol=1e-12)
    # step length grows with forward pitch (eq. 1)
    assert policy.act(p, np.array([0.1, 0, 0]))[0] > policy.act(p, np.array([0.0, 0, 0]))[0]


def test_support_estimate_from_two_contacts():
    # feet placed on a 10 deg slope: the estimate at the start of double support is 10 deg
    from lmpc_jax import kinematics

    slope = np.radians(10.0)
    fx = np.array([0.15, -0.15])
    fz = -0.7 + fx * np.tan(slope)
    q1, q2 = kinematics.ik_2r(fx, fz, 0.4, 0.4)
    qpos = np.array([0, 0, 0, q1[0], q2[0], q1[1], q2[1]])
    s = ROBOT.sensors(qpos, np.zeros(7), np.array([True, True]))
    cs = {
        "phase": np.asarray(0.3),
        "support_pitch": np.asarray(0.0),
        "support_roll": np.asarray(0.0),
        "contact": np.array([True, False]),
    }
    new = ROBOT.support_update(cs, s, np.array([False, False]))
    assert np.isclose(new["support_pitch"], slope, atol=1e-9)
    # no new double support: the estimate is kept
    cs2 = {**new, "support_pitch": np.asarray(0.05)}
    assert np.isclose(ROBOT.support_update(cs2, s, None)["support_pitch"], 0.05)


def test_handover_update_and_support_filter():
    """RabbitController.handover_update: a foot that lands at the step at which the other
    lifts (no double support seen) refreshes the estimate from where the lifted foot
    stood (its encoders); without it the estimate is kept. support_filter: the estimate
    moves that share of the way to the reading."""
    import dataclasses

    from lmpc_jax import kinematics

    slope = np.radians(8.0)
    fx = np.array([0.12, -0.12])
    fz = -0.7 + fx * np.tan(slope)
    q1, q2 = kinematics.ik_2r(fx, fz, 0.4, 0.4)
    qpos = np.array([0, 0, 0, q1[0], q2[0], q1[1], q2[1]])
    s = ROBOT.sensors(qpos, np.zeros(7), np.array([True, False]))  # left down, right up
    cs = {
        "phase": np.asarray(0.5),
        "support_pitch": np.asarray(0.02),
        "support_roll": np.asarray(0.0),
        "contact": np.array([False, True]),  # the step before: right down, left in swing
    }

    def est(**kw):
        robot = dataclasses.replace(ROBOT, controller=dataclasses.replace(ROBOT.controller, **kw))
        return float(robot.support_update(cs, s, None)["support_pitch"])

    assert est() == 0.02  # the paper's estimate: no double support, kept
    np.testing.assert_allclose(est(handover_update=1.0), slope, atol=1e-9)
    np.testing.assert_allclose(
        est(handover_update=1.0, support_filter=0.25), 0.02 + 0.25 * (slope - 0.02), atol=1e-9
    )
    # a foot that lands while the other was already in the air at the step before: kept
    s_air = {**s}
    cs_air = {**cs, "contact": np.array([False, False])}
    robot = dataclasses.replace(
        ROBOT, controller=dataclasses.replace(ROBOT.controller, handover_update=1.0)
    )
    assert float(robot.support_update(cs_air, s_air, None)["support_pitch"]) == 0.02


def test_swing_lift_raises_the_swing_foot_by_that_much_and_only_in_swing():
    """RabbitController.swing_lift adds to the ellipse's peak swing-foot lift h_sf: at the
    swing's middle (leg phase 0.75) the foot target, by forward kinematics of the joint
    targets, is swing_lift higher; in stance (0.25) it does not move."""
    import dataclasses

    from lmpc_jax import kinematics
    from lmpc_jax.robots import rabbit

    s = {"pitch": np.asarray(0.0), "pitch_rate": np.asarray(0.0), "q": np.zeros(4)}
    action = np.asarray([0.2, 0.0, 0.0])

    def foot_z(lift, phase):
        c = dataclasses.replace(ROBOT.controller, swing_lift=lift)
        q = c.joint_targets(action, np.asarray(phase), s)
        _, z = kinematics.fk_2r(q[0::2], q[1::2], rabbit.THIGH, rabbit.SHIN)
        return z[0]  # the left leg: phase 0.75 is its mid-swing

    base = foot_z(0.0, 0.75)
    np.testing.assert_allclose(base, -rabbit.GAIT.hip_height + rabbit.GAIT.swing_height, atol=1e-9)
    np.testing.assert_allclose(foot_z(0.02, 0.75) - base, 0.02, atol=1e-9)
    np.testing.assert_allclose(foot_z(0.02, 0.25), foot_z(0.0, 0.25), atol=1e-12)
