"""Digit's state estimator: base velocity from its own sensors (stance-leg kinematics,
gyro, IMU, contact switches), and nothing of the simulator's state reaches the controller."""

import dataclasses

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from lmpc_jax import control, policy, terrain
from lmpc_jax.episode.cpu import Episodes
from lmpc_jax.robots import digit
from lmpc_jax.robots.digit import DIGIT
from lmpc_jax.robots.digit_kinematics import stance_velocity
from lmpc_jax.world import randomize, sensors

TRACK = terrain.breakpoints(terrain.parse_track("0:30"))


def _state(rng, model):
    """A random standing-like state: qpos (19,), qvel (18,) (tilted torso, bent legs)."""
    qpos = DIGIT.initial_qpos(np.asarray(0.0), np.asarray(0.0), np.asarray(0.0), 0.2)
    qpos = np.array(qpos, dtype=float)
    r, p, y = rng.uniform(-0.15, 0.15, 3)
    quat = np.zeros(4)
    mujoco.mju_euler2Quat(quat, np.array([r, p, y]), "XYZ")
    qpos[3:7] = quat
    qpos[7:] += rng.uniform(-0.1, 0.1, 12)
    qvel = rng.normal(0.0, 0.5, model.nv)
    return qpos, qvel


def test_stance_kinematics_give_the_velocity_that_keeps_the_ankle_still():
    """With the base's linear velocity chosen so that the left ankle stands still (MuJoCo's
    Jacobian), stance_velocity of the left leg returns that velocity in the heading frame:
    the FK, the encoder rates, the gyro's cross term and the IMU rotation are all right."""
    model = DIGIT.load_model()
    data = mujoco.MjData(model)
    ankle = model.body("left_ankle").id
    rng = np.random.default_rng(0)
    for _ in range(5):
        qpos, qvel = _state(rng, model)
        qvel[0:3] = 0.0
        data.qpos[:], data.qvel[:] = qpos, qvel
        mujoco.mj_forward(model, data)
        jacp = np.zeros((3, model.nv))
        mujoco.mj_jacBody(model, data, jacp, None, ankle)
        v_base = -(jacp @ qvel)  # the free joint's linear velocity enters with identity
        qvel[0:3] = v_base
        data.qvel[:] = qvel
        mujoco.mj_forward(model, data)
        mujoco.mj_jacBody(model, data, jacp, None, ankle)
        assert np.abs(jacp @ qvel).max() < 1e-9  # the ankle is still
        s = digit.sensors(qpos, qvel, np.array([True, False]))
        gyro = (s["roll_rate"], s["pitch_rate"], s["yaw_rate"])
        vx, vy, vz = stance_velocity(s["q"], s["qd"], gyro, s["roll"], s["pitch"])
        yaw = s["yaw"]
        heading = (
            np.cos(yaw) * v_base[0] + np.sin(yaw) * v_base[1],
            -np.sin(yaw) * v_base[0] + np.cos(yaw) * v_base[1],
            v_base[2],
        )
        np.testing.assert_allclose([vx[0], vy[0], vz[0]], heading, atol=2e-4)


def _sense(qpos, qvel, xp=np):
    feet = np.array([[0.1, 0.09, 0.0], [-0.1, -0.09, 0.0]])
    return sensors.read_sensors(DIGIT, TRACK, xp.asarray(qpos), xp.asarray(qvel), feet)


@pytest.mark.parametrize("xp", [np, jnp], ids=["numpy", "jax"])
def test_the_simulators_base_velocity_does_not_reach_the_controller(xp):
    """Altering the simulator's base velocity qvel[0:3] (encoders, gyro, IMU held) changes
    neither the sensors nor, over several control steps, the controller's output and state."""
    model = DIGIT.load_model()
    qpos, qvel = _state(np.random.default_rng(1), model)
    other = qvel.copy()
    other[0:3] += np.array([0.7, -0.4, 0.3])
    s0, s1 = _sense(qpos, qvel, xp), _sense(qpos, other, xp)
    assert s0.keys() == s1.keys()
    for k in s0:
        np.testing.assert_array_equal(np.asarray(s0[k]), np.asarray(s1[k]), err_msg=k)
    params = {k: xp.asarray(v) for k, v in policy.seed_params(DIGIT).items()}
    outs = []
    for s in (s0, s1):
        cs = control.initial_state(2, xp=xp)
        for _ in range(5):
            targets, cs, obs, action = control.control_step(DIGIT, params, cs, s, 0.01)
        outs.append((targets, cs["velocity"], obs, action))
    for a, b in zip(outs[0], outs[1], strict=True):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    # while the estimate does follow the leg's kinematics
    assert np.abs(np.asarray(outs[0][1])).max() > 1e-3


def test_numpy_and_jax_estimators_agree():
    model = DIGIT.load_model()
    qpos, qvel = _state(np.random.default_rng(2), model)
    c = DIGIT.controller
    v0 = np.array([0.1, -0.05])
    ref = c.estimate_velocity(v0, _sense(qpos, qvel))
    with jax.enable_x64(True):
        got = jax.jit(lambda a, b, v: c.estimate_velocity(v, _sense(a, b, jnp)))(qpos, qvel, v0)
    np.testing.assert_allclose(np.asarray(got), ref, atol=1e-12, rtol=0)


def test_estimate_held_without_contact_and_filtered_with_it():
    model = DIGIT.load_model()
    qpos, qvel = _state(np.random.default_rng(3), model)
    s = digit.sensors(qpos, qvel, np.array([False, False]))
    c = DIGIT.controller
    v0 = np.array([0.3, 0.1])
    np.testing.assert_array_equal(c.estimate_velocity(v0, s), v0)
    s = digit.sensors(qpos, qvel, np.array([True, False]))
    gyro = (s["roll_rate"], s["pitch_rate"], s["yaw_rate"])
    vx, vy, _ = stance_velocity(s["q"], s["qd"], gyro, s["roll"], s["pitch"])
    meas = np.clip([vx[0], vy[0]], -c.max_velocity, c.max_velocity)
    want = v0 + c.velocity_filter * (meas - v0)
    np.testing.assert_allclose(c.estimate_velocity(v0, s), want, atol=1e-12)


def _walk(robot, seconds, rand=None):
    """The seed policy walking flat ground in MuJoCo C: (estimated, true) heading-frame
    velocity per control step, (n, 2) each."""
    eps = Episodes(robot)
    world = {"track": {k: v[None] for k, v in TRACK.items()}, "joint_noise": np.zeros((1, 12))}
    if rand is not None:
        world["rand"] = rand
    est, true = [], []

    def on_step(k, r):
        yaw = r["pose"]["yaw"][0]
        vx, vy = r["pose"]["vx"][0], r["pose"]["vy"][0]
        true.append([np.cos(yaw) * vx + np.sin(yaw) * vy, -np.sin(yaw) * vx + np.cos(yaw) * vy])
        est.append(np.asarray(r["ctrl"]["velocity"][0]))

    params = {k: np.asarray(v)[None] for k, v in policy.seed_params(robot).items()}
    out = eps.run(params, world, int(round(seconds / eps.dt)), on_step=on_step)
    assert not out["fell"][0]
    return np.array(est), np.array(true)


def test_estimate_tracks_the_true_velocity_while_walking():
    """Over 4 s of walking (after the first second) the estimate's mean matches the true
    forward speed within 15 % and its RMS error is below 0.15 m/s (it lags by the
    filter and sees the stance foot's slip); the same under the moderate preset's sensor
    noise at its top (encoders 0.2 deg, gyro 3 deg/s and 0.5 deg/s bias) within 0.2 m/s
    RMS."""
    est, true = _walk(DIGIT, 5.0)
    est, true = est[100:], true[100:]
    # the estimate runs about 10 % low (0.49 at 0.55 m/s): a loaded foot's ankle creeps
    assert abs(est[:, 0].mean() - true[:, 0].mean()) < 0.15 * true[:, 0].mean()
    assert np.sqrt(np.mean((est - true) ** 2)) < 0.15
    assert true[:, 0].mean() > 0.3  # it walks
    spec = randomize.validate(
        {
            "encoder_noise_deg": [0.2, 0.2],
            "gyro_noise_dps": [3.0, 3.0],
            "gyro_bias_dps": [0.5, 0.5],
        }
    )
    model = DIGIT.load_model()
    rand = randomize.sample_numpy(spec, [np.random.default_rng(7)], 0.01, model.nbody)
    assert float(rand["encoder_noise"][0]) > 0.003
    est, true = _walk(DIGIT, 5.0, rand)
    est, true = est[100:], true[100:]
    assert np.sqrt(np.mean((est - true) ** 2)) < 0.2


def test_fk_terrain_estimate_from_the_contact_chord():
    """terrain_from_contacts = 1: when the second foot lands, the support pitch is the slope
    of the chord through both ankles (both feet flat on a 10 deg slope); held otherwise."""
    robot = dataclasses.replace(
        DIGIT, controller=dataclasses.replace(DIGIT.controller, terrain_from_contacts=1.0)
    )
    slope = np.radians(10.0)
    qpos = np.asarray(DIGIT.initial_qpos(np.asarray(0.0), np.asarray(0.0), slope, 0.3))
    s = digit.sensors(qpos, np.zeros(18), np.array([True, True]))
    s = {**s, "terrain_pitch": np.asarray(0.0), "terrain_roll": np.asarray(0.0)}
    cs = {**control.initial_state(2, xp=np), "contact": np.array([True, False])}
    new = robot.support_update(cs, s, None)
    assert float(new["support_pitch"]) == pytest.approx(slope, abs=2e-3)
    again = robot.support_update(new, {**s, "q": s["q"] * 0.9}, None)  # no new landing
    assert float(again["support_pitch"]) == float(new["support_pitch"])
    # the default (perceived terrain) ignores the chord
    assert float(DIGIT.support_update(cs, s, None)["support_pitch"]) == 0.0


def test_fk_terrain_estimate_from_the_loaded_soles():
    """terrain_from_contacts = 2: with both soles flat on a 10 deg slope and the torso
    upright, the support pitch converges to the slope (first-order, support_filter per
    step); with no foot down it is held."""
    c = dataclasses.replace(DIGIT.controller, terrain_from_contacts=2.0)
    slope = np.radians(10.0)
    qpos = np.asarray(DIGIT.initial_qpos(np.asarray(0.0), np.asarray(0.0), slope, 0.3))
    s = digit.sensors(qpos, np.zeros(18), np.array([True, True]))
    s = {**s, "terrain_pitch": np.asarray(0.0), "terrain_roll": np.asarray(0.0)}
    cs = control.initial_state(2, xp=np)
    for _ in range(100):
        cs = c.support_update(cs, s, None)
    assert float(cs["support_pitch"]) == pytest.approx(slope, abs=2e-3)
    air = {**s, "contact": np.array([False, False]), "q": s["q"] * 0.5}
    assert float(c.support_update(cs, air, None)["support_pitch"]) == float(cs["support_pitch"])
