"""The Digit-like biped: model facts, leg IK, ankle regulation, both backends."""

import dataclasses
import math

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from lmpc_jax import control, gait, policy, terrain, tracks
from lmpc_jax.robots import digit, digit_kinematics, get_robot
from lmpc_jax.world import sensors

ROBOT = get_robot("digit")
C = ROBOT.controller


@pytest.fixture(scope="module")
def model():
    return ROBOT.load_model()


def _body(m, name):
    return mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, name)


def test_model_masses_and_sizes(model):
    m = model
    total = m.body_subtreemass[_body(m, ROBOT.torso_body)]
    legs = [m.body_subtreemass[_body(m, f"{s}_hip_roll")] for s in ("left", "right")]
    assert 47.0 < total < 49.5
    for leg in legs:
        assert 12.5 < leg < 13.5
    assert 21.0 < total - sum(legs) < 23.0  # torso + arms
    assert m.nu == 12 and m.nq == 7 + 12
    assert m.jnt_type[0] == mujoco.mjtJoint.mjJNT_FREE
    # box feet 0.24 x 0.08 m; only the feet collide, each with its own patch
    for side in ("left", "right"):
        g = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, f"{side}_foot")
        assert m.geom_type[g] == mujoco.mjtGeom.mjGEOM_BOX
        np.testing.assert_allclose(2 * m.geom_size[g][:2], [0.24, 0.08])
    colliding = {
        mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, i)
        for i in range(m.ngeom)
        if m.geom_contype[i] or m.geom_conaffinity[i]
    }
    assert colliding == {"left_foot", "right_foot", "left_patch", "right_patch"}


def test_joint_ranges_and_torque_limits(model):
    m = model
    deg = math.degrees
    limits = {"hip_roll": 120, "hip_yaw": 79, "hip_pitch": 217, "knee": 231, "ankle_pitch": 42}
    for side in ("left", "right"):
        j = {n: m.joint(f"{side}_{n}") for n in ("hip_roll", "hip_yaw", "hip_pitch")}
        assert deg(j["hip_roll"].range[1]) == pytest.approx(60, abs=0.1)
        assert deg(j["hip_yaw"].range[1]) == pytest.approx(40, abs=0.1)
        lo, hi = (deg(v) for v in j["hip_pitch"].range)
        assert (lo, hi) == (pytest.approx(-90, abs=0.1), pytest.approx(60, abs=0.1))
        for name, tau in limits.items():
            a = m.actuator(f"{side}_{name}")
            np.testing.assert_allclose(a.forcerange, [-tau, tau])
    assert tuple(m.actuator(i).name for i in range(m.nu)) == ROBOT.joint_names


def test_leg_ik_then_fk_within_2mm(model):
    rng = np.random.default_rng(0)
    n = 2000
    x = rng.uniform(-0.35, 0.35, n)
    y = rng.uniform(-0.15, 0.15, n)
    z = rng.uniform(-0.95, -0.55, n)
    reach = np.sqrt(x * x + y * y + z * z) < digit.THIGH + digit.SHIN - 2e-3  # the leg's workspace
    x, y, z = x[reach], y[reach], z[reach]
    assert reach.mean() > 0.9
    yaw = rng.uniform(-0.3, 0.3, x.shape)
    for hip_yaw in (np.zeros_like(yaw), yaw):  # held at 0 (the paper), and steering
        roll, q_hip, q_knee = digit.leg_ik(x, y, z, hip_yaw)
        fx, fy, fz = digit.leg_fk(roll, q_hip, q_knee, hip_yaw)
        err = np.sqrt((fx - x) ** 2 + (fy - y) ** 2 + (fz - z) ** 2)
        assert err.max() < 2e-3
    # at yaw 0 the virtual leg's roll is atan2(y, -z)
    roll0, _, _ = digit.leg_ik(x, y, z)
    np.testing.assert_allclose(roll0, np.arctan2(y, -z), atol=1e-9)
    # and the MuJoCo model agrees with the kinematics (pelvis level)
    m, d = model, mujoco.MjData(model)
    hip, ankle = _body(m, "left_hip_roll"), _body(m, "left_ankle")
    for i in range(50):
        d.qpos[:] = 0
        d.qpos[3] = 1.0
        d.qpos[7:11] = [roll[i], yaw[i], q_hip[i], q_knee[i]]
        mujoco.mj_kinematics(m, d)
        np.testing.assert_allclose(d.xpos[ankle] - d.xpos[hip], [x[i], y[i], z[i]], atol=2e-3)


@pytest.mark.parametrize("slope_deg", [-13.0, 0.0, 11.0])
def test_feet_parallel_to_the_support_plane(model, slope_deg):
    slope = math.radians(slope_deg)
    m, d = model, mujoco.MjData(model)
    d.qpos[:] = ROBOT.initial_qpos(np.asarray(0.0), np.asarray(0.0), np.asarray(slope))
    mujoco.mj_kinematics(m, d)
    normal = np.array([-math.sin(slope), 0.0, math.cos(slope)])
    for side in ("left", "right"):
        z_axis = d.xmat[_body(m, f"{side}_foot")].reshape(3, 3)[:, 2]
        np.testing.assert_allclose(z_axis, normal, atol=1e-6)
    # the soles rest on the plane through the ground under the pelvis (2 mm lift)
    sites = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, s) for s in ROBOT.foot_sites]
    for s in sites:
        p = d.site_xpos[s]
        gap = (p[2] - p[0] * math.tan(slope)) * math.cos(slope)
        assert abs(gap - 0.002 * math.cos(slope)) < 2e-3


def test_ankles_nearly_passive_at_touchdown():
    s = {"pitch": np.asarray(0.0)}
    at_left_touchdown = ROBOT.actuator_gain_scale(np.asarray(0.01), s)
    mid_stance = ROBOT.actuator_gain_scale(np.asarray(0.25), s)
    np.testing.assert_allclose(at_left_touchdown[digit.ANKLES[:2]], 0.075)
    np.testing.assert_allclose(at_left_touchdown[digit.ANKLES[2:]], 1.0)
    np.testing.assert_allclose(np.delete(at_left_touchdown, digit.ANKLES[:2]), 1.0)
    np.testing.assert_allclose(mid_stance, 1.0)


def _random_state(rng):
    qpos = np.zeros(19)
    qpos[:3] = rng.uniform([-1, -0.3, 0.8], [5, 0.3, 1.0])
    rpy = rng.uniform(-0.3, 0.3, 3)
    cr, sr = np.cos(rpy / 2), np.sin(rpy / 2)
    qpos[3:7] = [
        cr[0] * cr[1] * cr[2] + sr[0] * sr[1] * sr[2],
        sr[0] * cr[1] * cr[2] - cr[0] * sr[1] * sr[2],
        cr[0] * sr[1] * cr[2] + sr[0] * cr[1] * sr[2],
        cr[0] * cr[1] * sr[2] - sr[0] * sr[1] * cr[2],
    ]
    qpos[7:] = rng.uniform(-0.5, 0.5, 12)
    qvel = rng.normal(0, 1, 18)
    feet = np.stack([qpos[:3] + [0.1, 0.09, -0.9], qpos[:3] + [-0.1, -0.09, -0.85]])
    return qpos, qvel, feet, rpy


def test_quaternion_to_roll_pitch_yaw():
    rng = np.random.default_rng(3)
    for _ in range(20):
        qpos, _, _, rpy = _random_state(rng)
        np.testing.assert_allclose(digit.quat_to_rpy(qpos[3:7]), rpy, atol=1e-9)


def test_numpy_and_jax_controllers_agree():
    rng = np.random.default_rng(0)
    track = terrain.breakpoints(terrain.parse_track("0:1,13:2,0:1,-11:2,0:3"))
    p = policy.seed_params(ROBOT)
    p["M"] = p["M"] + rng.normal(0, 0.5, p["M"].shape)
    p["mu"] = rng.normal(0, 0.02, 8)

    def step(xp, qpos, qvel, feet, phase):
        bp = {k: xp.asarray(v) for k, v in track.items()}
        s = sensors.read_sensors(ROBOT, bp, xp.asarray(qpos), xp.asarray(qvel), xp.asarray(feet))
        cs = {**control.initial_state(2, xp=xp), "phase": xp.asarray(phase)}
        pp = {k: xp.asarray(v) for k, v in p.items()}
        out = control.control_step(ROBOT, pp, cs, s, 0.01)
        return out, control.gain_scale(ROBOT, cs, s)

    jstep = jax.jit(lambda *a: step(jnp, *a))
    with jax.enable_x64(True):
        for _ in range(100):
            qpos, qvel, feet, _ = _random_state(rng)
            phase = rng.uniform()
            (tn, csn, on, an), gn = step(np, qpos, qvel, feet, phase)
            (tj, csj, oj, aj), gj = jstep(qpos, qvel, feet, phase)
            for a, b in ((tj, tn), (oj, on), (aj, an), (gj, gn)):
                np.testing.assert_allclose(np.asarray(a), b, atol=1e-6, rtol=0)
            assert float(csj["support_pitch"]) == pytest.approx(float(csn["support_pitch"]))
    assert tn.shape == (12,) and on.shape == (8,) and an.shape == (10,)


@pytest.mark.slow  # compiles Digit's MJX episode (about 40 s): in .ci/run's slow set
def test_batched_mjx_rollout_has_no_nan():
    from lmpc_jax.env import LmpcEnv
    from lmpc_jax.episode import mjx as mjx_episode

    env = LmpcEnv.create(ROBOT)
    pool = tracks.track_pool(tracks.TrackConfig(slopes_deg=(13.0,), variants=1))
    n = 3
    trk = tracks.sample_tracks(jax.random.PRNGKey(0), pool, (n,), (-1.0, 1.0))
    noise = jax.random.uniform(jax.random.PRNGKey(1), (n, env.model.nu), minval=-0.01, maxval=0.01)
    p = jax.tree_util.tree_map(jnp.asarray, policy.seed_params(ROBOT))
    pb = {k: jnp.broadcast_to(v, (n,) + v.shape) for k, v in p.items()}
    pb["M"] = pb["M"] + 0.3 * jax.random.normal(jax.random.PRNGKey(2), pb["M"].shape)
    worlds = {"track": trk, "joint_noise": noise}
    out = jax.jit(lambda pb, w: mjx_episode.batched(env, pb, w, 60))(pb, worlds)
    for name, v in out.items():
        assert np.all(np.isfinite(np.asarray(v))), name
    assert np.all(np.asarray(out["steps"]) > 30)


def test_seed_walks_flat_ground_in_the_c_runtime():
    from lmpc_jax.deploy import Runner

    # the check: 10 s on flat ground without falling (the gait walks ~0.2 m/s)
    r = Runner(ROBOT, policy.seed_params(ROBOT)).run("0:30", 10.0)
    assert not r.fell, r.summary()
    assert r.distance_m > 1.5
    assert r.max_abs_y_m < 0.3
    assert r.max_abs_roll_deg < 10.0


def _standing_sensors(q_legs, vx=0.0, vy=0.0):
    """Sensors of an upright, level torso with the given leg joints, on flat ground, with
    the controller's state (s["ctrl"]) estimating the base velocity (vx, vy) (m/s)."""
    qpos = np.zeros(19)
    qpos[2], qpos[3] = 0.93, 1.0
    qpos[7:] = q_legs
    s = digit.sensors(qpos, np.zeros(18), np.array([True, False]))
    ctrl = {**control.initial_state(2, xp=np), "velocity": np.array([vx, vy])}
    return {**s, "ctrl": ctrl}


def test_swing_lift_raises_the_swing_ankle_by_that_much_and_only_in_swing():
    """DigitController.swing_lift adds to the ellipse's peak lift: the left ankle's target
    at mid-swing (phase 0.75) is that much higher, its stance target (0.25) unchanged."""
    action = np.asarray(ROBOT.nominal_action)
    lifted = dataclasses.replace(C, swing_lift=0.02)
    for phase, dz in ((0.75, 0.02), (0.25, 0.0)):
        _, _, z0 = C.foot_targets(action, np.asarray(phase), 0.0)
        _, _, z1 = lifted.foot_targets(action, np.asarray(phase), 0.0)
        assert z1[0] - z0[0] == pytest.approx(dz, abs=1e-12)
        assert z1[1] == pytest.approx(z0[1] + (0.02 - dz), abs=1e-12)  # the other leg


def test_roll_shear_moves_each_ankle_by_its_lateral_offset_times_tan_roll():
    """DigitController.roll_shear on a cross-slope of roll beta (+y side higher): each
    ankle's target height moves by roll_shear x (its y from the torso origin) x tan(beta),
    the left (+y) one up, the right one down, in stance and in swing; x and y unchanged;
    no change with beta = 0."""
    action = np.asarray(ROBOT.nominal_action)
    sheared = dataclasses.replace(C, roll_shear=0.4)
    beta = np.radians(10.0)
    for phase in (0.25, 0.75):
        x0, y0, z0 = C.foot_targets(action, np.asarray(phase), 0.0, beta)
        x1, y1, z1 = sheared.foot_targets(action, np.asarray(phase), 0.0, beta)
        lateral = y0 + np.asarray(digit_kinematics.HIP_Y)
        assert lateral[0] > 0.05 and lateral[1] < -0.05
        np.testing.assert_allclose(z1 - z0, 0.4 * lateral * np.tan(beta), atol=1e-12)
        np.testing.assert_array_equal(x1, x0)
        np.testing.assert_array_equal(y1, y0)
        _, _, z_flat = sheared.foot_targets(action, np.asarray(phase), 0.0, 0.0)
        _, _, z_ref = C.foot_targets(action, np.asarray(phase), 0.0, 0.0)
        np.testing.assert_array_equal(z_flat, z_ref)


def test_roll_lift_raises_the_swing_foot_by_roll_lift_times_abs_roll():
    """DigitController.roll_lift on a perceived cross-slope of roll beta (either sign): the
    swing ankle's target rises by roll_lift x |beta| x sin(2 pi (1 - zeta)) (the ellipse's
    swing lift h_sf grows by roll_lift x |beta|), the stance ankle and x, y stay; with
    beta = 0 the same floats as without it; numpy and jax agree."""
    action = np.asarray(ROBOT.nominal_action)
    lifted = dataclasses.replace(C, roll_lift=0.1)
    phase = np.asarray(0.25)  # left leg mid-stance, right leg mid-swing (zeta = 0.75)
    for beta in (np.radians(10.0), -np.radians(7.0)):
        x0, y0, z0 = C.foot_targets(action, phase, 0.0, beta)
        x1, y1, z1 = lifted.foot_targets(action, phase, 0.0, beta)
        assert z1[0] == z0[0]  # stance
        assert z1[1] - z0[1] == pytest.approx(0.1 * abs(beta), abs=1e-12)  # peak of the swing
        np.testing.assert_array_equal(x1, x0)
        np.testing.assert_array_equal(y1, y0)
    for ph in (0.1, 0.4, 0.6, 0.9):  # over the stride: the swing leg by the sine, never below
        _, _, za = C.foot_targets(action, np.asarray(ph), 0.0, 0.15)
        _, _, zb = lifted.foot_targets(action, np.asarray(ph), 0.0, 0.15)
        zeta = gait.leg_phases(np.asarray(ph), 2)
        want = np.where(zeta < 0.5, 0.0, 0.015 * np.sin(2 * np.pi * (1 - zeta)))
        np.testing.assert_allclose(zb - za, want, atol=1e-12)
    np.testing.assert_array_equal(
        lifted.foot_targets(action, phase, 0.1, 0.0)[2], C.foot_targets(action, phase, 0.1, 0.0)[2]
    )
    with jax.enable_x64(True):
        zj = jax.jit(lambda b: lifted.foot_targets(jnp.asarray(action), jnp.asarray(0.3), 0.05, b))
        np.testing.assert_allclose(
            np.asarray(zj(0.12)[2]),
            lifted.foot_targets(action, np.asarray(0.3), 0.05, 0.12)[2],
            atol=1e-12,
        )


def test_incline_lead_moves_both_ankles_ahead_only_beyond_incline_from():
    """DigitController.incline_lead: on a perceived incline alpha steeper than
    incline_from both ankle targets move ahead by incline_lead x (alpha - incline_from),
    in stance and in swing (their height follows the slope shear, ellipse_shear x dx x
    tan(alpha)), y unchanged; at or below incline_from and on declines nothing moves."""
    action = np.asarray(ROBOT.nominal_action)
    lead = dataclasses.replace(C, incline_lead=0.08, incline_from=np.radians(10.0))
    for phase in (0.25, 0.75):
        ph = np.asarray(phase)
        alpha = np.radians(18.0)
        x0, y0, z0 = C.foot_targets(action, ph, alpha)
        x1, y1, z1 = lead.foot_targets(action, ph, alpha)
        dx = 0.08 * np.radians(8.0)
        np.testing.assert_allclose(x1 - x0, [dx, dx], atol=1e-12)
        np.testing.assert_allclose(z1 - z0, C.ellipse_shear * dx * np.tan(alpha), atol=1e-12)
        np.testing.assert_array_equal(y1, y0)
        for gentle in (np.radians(10.0), np.radians(5.0), 0.0, np.radians(-20.0)):
            ref = C.foot_targets(action, ph, gentle)
            got = lead.foot_targets(action, ph, gentle)
            for a, b in zip(got, ref, strict=True):
                np.testing.assert_array_equal(a, b)


def test_stance_target_blends_the_feet_actual_position():
    """At mid-stance of the left leg (phase 0.25) with an upright torso, the left ankle's
    horizontal target is the ellipse's moved stance_servo of the way to where the ankle
    actually is (joint encoders + FK); its height stays the ellipse's. (The hip roll
    target also carries the stance_hip_roll feedforward, taken out here.)"""
    rng = np.random.default_rng(5)
    action = np.asarray(ROBOT.nominal_action)
    phase = np.asarray(0.25)
    x_e, y_e, z_e = C.foot_targets(action, phase, 0.0)
    for _ in range(5):
        q = np.zeros(12)
        q[[0, 2, 3]] = rng.uniform([-0.1, -0.6, 0.3], [0.1, -0.2, 0.8])
        s = _standing_sensors(q)
        tgt = ROBOT.joint_targets(action, phase, s)
        xa, ya, _ = digit.leg_fk(q[0], q[2], q[3], q[1])
        xt, yt, zt = digit.leg_fk(tgt[0] - C.stance_hip_roll, tgt[2], tgt[3], tgt[1])
        b = C.stance_servo
        assert xt == pytest.approx(x_e[0] + b * (xa - x_e[0]), abs=1e-9)
        assert yt == pytest.approx(y_e[0] + b * (ya - y_e[0]), abs=1e-9)
        assert zt == pytest.approx(z_e[0], abs=1e-9)


def test_velocity_moves_only_the_swing_foot():
    """The estimated forward velocity moves the swing foot's target ahead of the hip by
    velocity_placement x velocity; of the stance leg's targets only the hip pitch moves
    (stance_hip_lead)."""
    action = np.asarray(ROBOT.nominal_action)
    phase = np.asarray(0.25)  # left leg mid-stance, right leg mid-swing
    q = np.zeros(12)
    q[[2, 3, 8, 9]] = [-0.4, 0.6, -0.4, 0.6]
    t0 = ROBOT.joint_targets(action, phase, _standing_sensors(q, vx=0.0))
    t1 = ROBOT.joint_targets(action, phase, _standing_sensors(q, vx=0.5))
    # the stance leg: only its hip pitch, which leads by stance_hip_lead x v / leg length
    np.testing.assert_allclose(np.delete(t1[:6], 2), np.delete(t0[:6], 2), atol=1e-12)
    leg = digit.GAIT.hip_height - digit.ANKLE_HEIGHT
    assert t1[2] - t0[2] == pytest.approx(C.stance_hip_lead * 0.5 / leg, abs=1e-12)
    x0 = digit.leg_fk(t0[6], t0[8], t0[9], t0[7])[0]
    x1 = digit.leg_fk(t1[6], t1[8], t1[9], t1[7])[0]
    assert x1 - x0 == pytest.approx(0.5 * C.velocity_placement, abs=1e-9)


def test_stair_placement_adds_to_the_velocity_placement_only_where_stairs_are_seen():
    """DigitController.stair_placement: with the stair sensor reading 1 the swing foot
    lands a further stair_placement x velocity ahead; reading 0 (or the constant off),
    every target is the same floats as without it."""
    action = np.asarray(ROBOT.nominal_action)
    phase = np.asarray(0.25)  # left leg mid-stance, right leg mid-swing
    q = np.zeros(12)
    q[[2, 3, 8, 9]] = [-0.4, 0.6, -0.4, 0.6]
    on = dataclasses.replace(C, stair_placement=0.06)
    s = _standing_sensors(q, vx=0.5)
    ref = C.joint_targets(action, phase, s)
    np.testing.assert_array_equal(on.joint_targets(action, phase, s), ref)  # stairs 0
    seen = {**s, "stairs": np.asarray(1.0)}
    np.testing.assert_array_equal(C.joint_targets(action, phase, seen), ref)  # off
    t = on.joint_targets(action, phase, seen)
    np.testing.assert_array_equal(t[:6], ref[:6])  # the stance leg
    x0 = digit.leg_fk(ref[6], ref[8], ref[9], ref[7])[0]
    x1 = digit.leg_fk(t[6], t[8], t[9], t[7])[0]
    assert x1 - x0 == pytest.approx(0.5 * 0.06, abs=1e-9)


def test_stair_sensor_reads_risers_within_the_window_of_the_torso():
    """Digit's terrain perception reads "stairs" = 1 where a riser (up or down) lies within
    STAIR_WINDOW of the torso along x, 0 elsewhere and on tracks without risers; the
    same in numpy and JAX."""
    import jax.numpy as jnp

    bp = terrain.breakpoints(terrain.parse_track("0:2,stairs:3:0.04:0.3,0:3,stairs:2:-0.05:0.4"))
    # risers at x = 2.0, 2.3, 2.6 (up) and 5.9, 6.3 (down); a window of 1 m
    x = np.asarray([0.0, 0.99, 1.01, 2.3, 3.59, 3.61, 4.5, 4.89, 4.91, 7.29, 7.31])
    want = [0, 0, 1, 1, 1, 0, 0, 0, 1, 1, 0]
    np.testing.assert_array_equal(terrain.risers_near(bp, x, 1.0), want)
    jb = {k: jnp.asarray(v) for k, v in bp.items()}
    np.testing.assert_array_equal(np.asarray(terrain.risers_near(jb, jnp.asarray(x), 1.0)), want)
    w = digit.STAIR_WINDOW
    for spec in ("0:1,15:2,0:2,-15:2", "rough:4:0.02:3", "0:1,10:2:8"):
        flat = terrain.breakpoints(terrain.parse_track(spec))
        np.testing.assert_array_equal(terrain.risers_near(flat, x, w), 0.0)
    qpos = np.zeros(19)
    qpos[3] = 1.0
    feet = np.zeros((2, 3))
    for tx, seen in ((2.0 - 0.9 * w, 1.0), (2.0 - 1.1 * w, 0.0), (4.25, 0.0)):
        qpos[0] = tx
        r = sensors.terrain_reading(ROBOT, bp, qpos, np.zeros(18), feet)
        assert float(r["stairs"]) == seen
        s = digit.sensors(qpos, np.zeros(18), np.array([True, True]), terrain=r)
        assert float(s["stairs"]) == seen


def test_support_plane_estimate_is_low_pass_filtered():
    """A step in the terrain reading reaches the estimate as 1 - (1 - k)^n after n steps."""
    k = C.support_filter
    cs = {**control.initial_state(2, xp=np)}
    s = {**_standing_sensors(np.zeros(12)), "terrain_pitch": np.asarray(0.2)}
    for _ in range(10):
        cs = ROBOT.support_update(cs, s, None)
    assert float(cs["support_pitch"]) == pytest.approx(0.2 * (1 - (1 - k) ** 10), rel=1e-12)
    assert 0.0 < k < 1.0


def test_stance_hip_roll_feedforward():
    """The stance hip's roll target is abducted by stance_hip_roll (rad) at mid-stance
    (left +, right - : both outward), ramped in over `ramp`; the swing leg and every other
    joint target are unchanged."""
    action = np.asarray(ROBOT.nominal_action)
    q = np.zeros(12)
    q[[2, 3, 8, 9]] = [-0.4, 0.6, -0.4, 0.6]
    s = _standing_sensors(q)
    assert C.stance_hip_roll > 0
    no_ff = dataclasses.replace(C, stance_hip_roll=0.0)
    for phase, left, right in ((0.25, 1.0, 0.0), (0.75, 0.0, -1.0), (0.04, 0.5, 0.0)):
        with_ff = ROBOT.joint_targets(action, np.asarray(phase), s)
        without = no_ff.joint_targets(action, np.asarray(phase), s)
        diff = with_ff - without
        assert diff[0] == pytest.approx(left * C.stance_hip_roll, abs=1e-12)
        assert diff[6] == pytest.approx(right * C.stance_hip_roll, abs=1e-12)
        np.testing.assert_allclose(np.delete(diff, [0, 6]), 0.0, atol=1e-12)


def test_terrain_reading_across_a_stair_edge_is_the_tread():
    """A sole across a riser (heel over the lower tread, the edge under its middle)
    reads the treads' plane (level), not the chord from the lower tread to the edge;
    the contact switch still closes on the edge."""
    bp = terrain.breakpoints(terrain.parse_track("0:1,stairs:5:0.04:0.3"))
    qpos = np.zeros(19)
    qpos[3] = 1.0
    qpos[0] = 1.0
    h = ROBOT.foot_half_length
    x = np.asarray([1.02, 1.33])  # each sole 2-3 cm past a riser
    plane, _, chord = terrain.support_plane(bp, x, h)
    assert np.all(chord > math.radians(8))  # the rigid sole's plane rests on the edge
    feet = np.stack([x, [0.1, -0.1], plane[:, 2]], axis=-1)
    r = sensors.terrain_reading(ROBOT, bp, qpos, np.zeros(18), feet)
    np.testing.assert_array_equal(r["foot_pitch"], 0.0)
    assert sensors.foot_contacts(ROBOT, bp, feet).all()


def test_terrain_reading_over_a_kink():
    """Digit perceives the support plane as the chord of the track over terrain_window on
    either side of the torso, and under each foot the plane its sole rests on; a foot
    resting on that plane across a kink reads as in contact."""
    bp = terrain.breakpoints(terrain.parse_track("0:1,15:3"))
    qpos = np.zeros(19)
    qpos[3] = 1.0
    qpos[0] = 1.0  # torso right above the kink
    h = ROBOT.foot_half_length
    plane, _, a = terrain.support_plane(bp, np.asarray([0.9, 1.05]), h)
    feet = np.stack([plane[:, 0], [0.1, -0.1], plane[:, 2]], axis=-1)  # soles on the planes
    r = sensors.terrain_reading(ROBOT, bp, qpos, np.zeros(18), feet)
    w = ROBOT.terrain_window
    chord = math.atan((w * math.tan(math.radians(15))) / (2 * w))
    assert float(r["pitch"]) == pytest.approx(chord, abs=1e-12)
    np.testing.assert_allclose(r["foot_pitch"], a, atol=1e-12)
    assert 0 < a[0] < a[1] < math.radians(15)
    assert sensors.foot_contacts(ROBOT, bp, feet).all()
    # 2 cm above the plane is not
    assert not sensors.foot_contacts(ROBOT, bp, feet + [0, 0, 0.02]).any()


def test_uneven_placement_adds_to_the_velocity_placement_only_on_uneven_ground():
    """DigitController.uneven_placement: with the uneven-ground sensor reading 1 the swing
    foot lands a further uneven_placement x velocity ahead (on top of stair_placement
    where both are seen); reading 0 (or the constant off), the same floats as without it."""
    action = np.asarray(ROBOT.nominal_action)
    phase = np.asarray(0.25)  # left leg mid-stance, right leg mid-swing
    q = np.zeros(12)
    q[[2, 3, 8, 9]] = [-0.4, 0.6, -0.4, 0.6]
    on = dataclasses.replace(C, uneven_placement=0.04, stair_placement=0.06)
    s = _standing_sensors(q, vx=0.5)
    assert float(s["uneven"]) == 0.0
    ref = C.joint_targets(action, phase, s)
    np.testing.assert_array_equal(on.joint_targets(action, phase, s), ref)  # both 0
    seen = {**s, "uneven": np.asarray(1.0)}
    off = dataclasses.replace(C, uneven_placement=0.0)
    np.testing.assert_array_equal(
        off.joint_targets(action, phase, seen), off.joint_targets(action, phase, s)
    )
    x0 = digit.leg_fk(ref[6], ref[8], ref[9], ref[7])[0]
    for extra, sensed in ((0.04, seen), (0.10, {**seen, "stairs": np.asarray(1.0)})):
        t = on.joint_targets(action, phase, sensed)
        np.testing.assert_array_equal(t[:6], ref[:6])  # the stance leg
        x1 = digit.leg_fk(t[6], t[8], t[9], t[7])[0]
        assert x1 - x0 == pytest.approx(0.5 * extra, abs=1e-9)


def test_uneven_sensor_reads_slope_changes_and_cross_slopes_near_the_torso():
    """terrain.kinks_near (Digit's "uneven" sensor): 1 where the slope or cross-slope
    changes by at least the threshold within the window of x, or a segment there has a
    cross-slope of at least it; 0 on flat ground and away from a long slope's ends; the
    same in numpy and JAX; Digit's terrain reading carries it."""
    import math

    import jax.numpy as jnp

    th = math.radians(3.0)
    bp = terrain.breakpoints(terrain.parse_track("0:2,15:3,0:1,2:3"))
    # kinks at x = 2.0 (0 -> 15), 2 + 3 cos 15 = 4.898 (15 -> 0), 5.898 (0 -> 2: below
    # the threshold), 8.896 (2 -> flat after the track: below it); window 0.5 m
    x = np.asarray([0.0, 1.49, 1.51, 2.49, 2.51, 4.39, 4.41, 5.39, 5.41, 7.0, 9.0, 20.0])
    want = [0, 0, 1, 1, 0, 0, 1, 1, 0, 0, 0, 0]
    np.testing.assert_array_equal(terrain.kinks_near(bp, x, 0.5, th), want)
    jb = {k: jnp.asarray(v) for k, v in bp.items()}
    got = terrain.kinks_near(jb, jnp.asarray(x), 0.5, th)
    np.testing.assert_array_equal(np.asarray(got), want)
    # a batch of two tracks, x per track and per foot (B, 2)
    both = terrain.stack_tracks([terrain.parse_track(t) for t in ("0:2,15:3", "0:10")])
    xb = np.asarray([[1.6, 3.0], [1.6, 3.0]])
    np.testing.assert_array_equal(terrain.kinks_near(both, xb, 0.5, th), [[1, 0], [0, 0]])
    # stairs: a riser is a change of pi/2
    st = terrain.breakpoints(terrain.parse_track("0:2,stairs:2:0.04:0.3,0:3"))
    np.testing.assert_array_equal(terrain.kinks_near(st, np.asarray([1.4, 1.6]), 0.5, th), [0, 1])
    # cross-slopes: a segment rolled by 2 deg reads 0 away from its ends, by 5 deg 1
    for roll, seen in ((2.0, 0.0), (5.0, 1.0)):
        rb = terrain.breakpoints(terrain.parse_track(f"0:2,0:6:{roll:g}"))
        assert float(terrain.kinks_near(rb, np.asarray(5.0), 0.5, th)) == seen
        assert float(terrain.kinks_near(rb, np.asarray(2.2), 0.5, th)) == seen
        assert float(terrain.kinks_near(rb, np.asarray(0.5), 0.5, th)) == 0.0
    # Digit's terrain reading: the window and threshold of the robot
    qpos = np.zeros(19)
    qpos[3] = 1.0
    w = digit.UNEVEN_WINDOW
    for tx, seen in ((2.0 - 0.9 * w, 1.0), (2.0 - 1.1 * w, 0.0), (3.5, 0.0)):
        qpos[0] = tx
        r = sensors.terrain_reading(ROBOT, bp, qpos, np.zeros(18), np.zeros((2, 3)))
        assert float(r["uneven"]) == seen
        s = digit.sensors(qpos, np.zeros(18), np.array([True, True]), terrain=r)
        assert float(s["uneven"]) == seen


def test_the_detections_range_error_shifts_only_the_stair_and_uneven_readings():
    """sensors.terrain_reading's detect_offset e: the stairs and uneven readings are those
    of a torso e further along the track (numpy and JAX); the planes' pitch and roll are
    not changed."""
    bp = terrain.breakpoints(terrain.parse_track("0:2,stairs:3:0.04:0.3,0:5"))
    qpos = np.zeros(ROBOT.load_model().nq)
    qpos[2] = 1.0
    feet = np.asarray([[0.1, 0.1, 0.0], [-0.1, -0.1, 0.0]])
    exact = sensors.terrain_reading(ROBOT, bp, qpos, np.zeros(18), feet)
    assert float(exact["stairs"]) == 0.0 and float(exact["uneven"]) == 0.0  # riser 2 m ahead
    ahead = sensors.terrain_reading(ROBOT, bp, qpos, np.zeros(18), feet, detect_offset=1.2)
    moved = qpos.copy()
    moved[0] = 1.2
    want = sensors.terrain_reading(ROBOT, bp, moved, np.zeros(18), feet)
    assert float(ahead["stairs"]) == 1.0 == float(want["stairs"])
    assert float(ahead["uneven"]) == float(want["uneven"]) == 1.0
    for k in ("pitch", "roll", "foot_pitch", "foot_roll"):
        np.testing.assert_array_equal(ahead[k], exact[k])
    jb = {k: jnp.asarray(v) for k, v in bp.items()}
    j = sensors.terrain_reading(
        ROBOT, jb, jnp.asarray(qpos), jnp.zeros(18), jnp.asarray(feet), detect_offset=1.2
    )
    assert float(j["stairs"]) == 1.0 and float(j["uneven"]) == 1.0
