"""Rabbit's online IMU pitch calibration (`RabbitController.calibrate`): a reading of the
bias from the level start pose, then an integrator on the kinematic speed error. Off by
default (the shipped files' constants); the same in numpy, JAX and the generated C."""

import dataclasses
import math
import os

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from lmpc_jax import codegen_c, control, stats
from lmpc_jax.episode.cpu import Episodes
from lmpc_jax.policy_file import load_policy, robot_of
from lmpc_jax.robots import get_robot
from lmpc_jax.world import randomize

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
RABBIT = get_robot("rabbit")


def _calibrating(robot, **kw):
    kw = {"level_start": 1.0, "pitch_bias_gain": 0.03, **kw}
    return dataclasses.replace(robot, controller=dataclasses.replace(robot.controller, **kw))


def _run(robot, params, specs, track, seconds, seed=1, starts=None, controller=None, on_step=None):
    """One episode per randomisation spec (a dict of ranges) on `track`, with one policy.
    Episode i starts with the joint offsets of (seed, starts[i]) (default: all index 0)."""
    eps = Episodes(robot)
    starts = [0] * len(specs) if starts is None else starts
    ws = [
        stats.episode_worlds(
            eps.nu,
            seed,
            [i],
            seconds,
            track=track,
            randomize=randomize.load(spec),
            dt=eps.dt,
            n_body=int(eps.model.nbody),
        )
        for spec, i in zip(specs, starts, strict=True)
    ]
    worlds = {
        "track": {k: np.concatenate([w["track"][k] for w in ws]) for k in ws[0]["track"]},
        "joint_noise": np.concatenate([w["joint_noise"] for w in ws]),
        "rand": {k: np.concatenate([w["rand"][k] for w in ws]) for k in ws[0]["rand"]},
    }
    n = len(specs)
    p = {k: np.broadcast_to(np.asarray(v), (n,) + np.shape(v)) for k, v in params.items()}
    steps = int(round(seconds / eps.dt))
    return eps.run(p, worlds, steps, controller=controller, on_step=on_step)


def _imu_bias(pitch_deg, roll_deg=None):
    """A randomisation spec of fixed IMU biases (deg)."""
    spec = {"imu_pitch_bias_deg": [pitch_deg, pitch_deg]}
    if roll_deg is not None:
        spec["imu_roll_bias_deg"] = [roll_deg, roll_deg]
    return spec


def _biased_episodes(robot, params, biases_deg, track, seconds, controller=None):
    """One episode per IMU pitch bias (deg) on `track`; returns (out, final ctrl state)."""
    last = {}
    specs = [_imu_bias(b) for b in biases_deg]
    out = _run(
        robot,
        params,
        specs,
        track,
        seconds,
        controller=controller,
        on_step=lambda k, rec: last.update(rec["ctrl"]),
    )
    return out, last


def test_off_by_default_and_the_step_is_unchanged():
    assert RABBIT.controller.pitch_bias_gain == 0.0 and RABBIT.controller.level_start == 0.0
    s = RABBIT.sensors(np.zeros(7), np.zeros(7), np.ones(2, bool))
    st = control.initial_state(2, xp=np)
    st2, s2 = RABBIT.controller.calibrate(st, s, 0.01)
    assert st2 is st and s2 is s


def test_a_constant_imu_pitch_bias_is_estimated_and_cancelled_on_flat_ground():
    pol = load_policy(os.path.join(ROOT, "policies", "rabbit_nominal.json"))
    biases = [-2.0, 2.0]
    plain, _ = _biased_episodes(robot_of(pol), pol.params, biases, "0:30", 20.0)
    cal, last = _biased_episodes(_calibrating(robot_of(pol)), pol.params, biases, "0:30", 20.0)
    assert not plain["fell"].any() and not cal["fell"].any()
    d_plain, d_cal = plain["distance"], cal["distance"]
    # uncalibrated, 4 deg of bias difference is about 16 m of distance in 20 s
    assert d_plain[0] - d_plain[1] > 10.0
    # calibrated, the spread shrinks to a fifth, and both walk near the reference pace
    assert abs(d_cal[0] - d_cal[1]) < 0.25 * (d_plain[0] - d_plain[1])
    assert np.all(np.abs(d_cal / 20.0 - 0.65) < 0.15)
    # the estimate has the sign of the bias and most of its size
    est = np.degrees(last["pitch_offset"])
    assert est[0] < -1.0 and est[1] > 1.0 and np.all(np.abs(est) <= 4.0 + 1e-9)


@pytest.mark.parametrize(
    "stand",
    [{}, {"stand_time": 0.5, "stand_shift": 0.034}, {"stand_time": 0.5, "level_weight": 0.6}],
)
def test_numpy_and_jax_calibration_agree(stand):
    robot = _calibrating(RABBIT, pitch_bias_delay=0.5, **stand)
    rng = np.random.default_rng(0)
    step_np = robot.controller.calibrate
    targets_np = robot.controller.joint_targets
    cap = robot.controller.stand_time + 0.5 + 0.01

    def draw():
        s = robot.sensors(
            np.r_[0.0, 0.7, rng.normal(0, 0.1), rng.normal(0, 0.4, 4)],
            np.r_[0.0, 0.0, rng.normal(0, 0.5), rng.normal(0, 1.0, 4)],
            rng.uniform(size=2) < 0.7,
        )
        st = {
            **control.initial_state(2, xp=np),
            "contact": rng.uniform(size=2) < 0.7,
            "pitch_offset": np.asarray(rng.uniform(-0.08, 0.08)),
            "feet_x": rng.normal(0, 0.2, 2),
            "velocity": np.r_[rng.normal(0.6, 0.3), 0.0],
            "clock": np.asarray(rng.choice([0.0, rng.uniform(0.0, 1.2)])),
            "phase": np.asarray(rng.uniform(0.0, 1.0)),
        }
        return st, s

    def targets(st, s):
        return targets_np(np.array([0.1, 0.02, 0.01]), st["phase"], {**s, "ctrl": st})

    with jax.enable_x64(True):
        step_jax = jax.jit(lambda st, s: step_np(st, s, 0.01))
        targets_jax = jax.jit(targets)
        n_standing = 0
        for _ in range(60):
            st, s = draw()
            st_n, s_n = step_np(st, s, 0.01)
            st_j, s_j = step_jax(
                jax.tree_util.tree_map(jnp.asarray, st), jax.tree_util.tree_map(jnp.asarray, s)
            )
            for k in ("pitch_offset", "feet_x", "velocity", "clock", "phase"):
                np.testing.assert_allclose(np.asarray(st_j[k]), st_n[k], atol=1e-12, rtol=0)
            np.testing.assert_allclose(float(s_j["pitch"]), s_n["pitch"], atol=1e-15)
            assert math.isclose(float(st_j["clock"]), min(float(st["clock"]) + 0.01, cap))
            np.testing.assert_allclose(
                np.asarray(targets_jax(st_j, s_j)), targets(st_n, s_n), atol=1e-12, rtol=0
            )
            standing = float(st["clock"]) < robot.controller.stand_time
            n_standing += standing
            # standing, the gait's phase is held at 0
            assert (float(st_n["phase"]) == 0.0) == standing or float(st["phase"]) == 0.0
        assert n_standing > 0 or robot.controller.stand_time == 0.0


@pytest.mark.skipif(codegen_c.find_compiler() is None, reason="no C compiler (cc)")
@pytest.mark.parametrize("stand", [{}, {"stand_time": 0.6, "stand_shift": 0.034}])
def test_the_generated_c_calibrates_as_numpy_does(stand):
    """A biased 10 s walk with the C controller in the loop: numpy's distance to 1e-6 m and
    its offset estimate to 1e-9 rad; with and without the stand before the walk."""
    pol = load_policy(os.path.join(ROOT, "policies", "rabbit_nominal.json"))
    robot = _calibrating(robot_of(pol), pitch_bias_delay=1.0, **stand)
    ref, last_ref = _biased_episodes(robot, pol.params, [1.5], "0:2,8:4,0:3", 10.0)
    got, last_got = _biased_episodes(robot, pol.params, [1.5], "0:2,8:4,0:3", 10.0, "c")
    assert not ref["fell"].any() and not got["fell"].any()
    assert abs(float(got["distance"][0] - ref["distance"][0])) < 1e-6
    assert abs(float(last_got["pitch_offset"][0] - last_ref["pitch_offset"][0])) < 1e-9
    assert abs(float(last_ref["pitch_offset"][0])) > 0.002  # it did adapt


def test_the_shipped_calibrated_policy_walks_an_incline_with_either_bias():
    """policies/rabbit_slopes.json (in-sample scenario): 20 s up 10 deg with a -2, 0 and
    +2 deg IMU pitch bias; rabbit_steep, uncalibrated, falls with -2 and walks backwards
    with +2."""
    pol = load_policy(os.path.join(ROOT, "policies", "rabbit_slopes.json"))
    assert pol.controller.level_start == 1.0 and pol.controller.pitch_bias_gain > 0.0
    out, _ = _biased_episodes(robot_of(pol), pol.params, [-2.0, 0.0, 2.0], "0:1,10:20", 20.0)
    assert not out["fell"].any()
    assert np.all(out["distance"] > 10.0)
    steep = load_policy(os.path.join(ROOT, "policies", "rabbit_steep.json"))
    ref, _ = _biased_episodes(robot_of(steep), steep.params, [-2.0, 2.0], "0:1,10:20", 20.0)
    assert ref["fell"][0] and ref["distance"][1] < 0.0


def test_standing_before_the_walk_reads_the_bias_and_holds_the_pose():
    """stand_time: the robot stands 1 s (phase held at 0) and reads the bias as the mean
    apparent slope of the feet's line over the stand's second half. With the feet 3.4 cm
    ahead of the start pose (stand_shift) it stands, whatever the start's joint offsets, and
    the reading is the bias to 0.25 deg (the single first-step reading is off by up to
    about 1.5 deg: the start's joint offsets); with the feet under the hip it tips forward."""
    pol = load_policy(os.path.join(ROOT, "policies", "rabbit_nominal.json"))
    biases = [-2.0, -1.0, 0.0, 1.0, 2.0]

    def stand(**kw):
        robot = _calibrating(robot_of(pol), pitch_bias_gain=0.0, stand_time=1.0, **kw)
        rec = {}

        def on_step(k, r):
            if k == 0:
                rec["first"] = np.degrees(r["ctrl"]["pitch_offset"]).copy()
            if k == 98:  # the last standing step (clock 0.99 s)
                rec["offset"] = np.degrees(r["ctrl"]["pitch_offset"]).copy()
                rec["phase"] = np.asarray(r["ctrl"]["phase"]).copy()
                rec["x"] = np.asarray(r["pose"]["x"]).copy()
                rec["pitch"] = np.degrees(r["pose"]["pitch"]).copy()

        specs = [_imu_bias(b) for b in biases]
        starts = list(range(len(biases)))
        out = _run(robot, pol.params, specs, "0:10", 1.2, 1001, starts, on_step=on_step)
        return out, rec

    out, rec = stand(stand_shift=0.034)
    assert not out["fell"].any()
    # the offset estimate is the bias
    np.testing.assert_allclose(rec["offset"], biases, atol=0.25)
    assert np.max(np.abs(rec["first"] - biases)) > np.max(np.abs(rec["offset"] - biases))
    # standing: the phase advanced one control step at most, the hip within 5 cm
    assert np.all(rec["phase"] <= 2.0 * 0.01 * 2.0) and np.all(np.abs(rec["x"]) < 0.05)
    assert np.all(np.abs(rec["pitch"]) < 3.0)
    # the feet under the hip: every stand is tipping forward over the front foot by then
    _, tipping = stand(stand_shift=0.0)
    assert np.all(tipping["pitch"] > 5.0) and np.all(tipping["x"] > 0.08)


def test_level_weight_takes_that_share_of_the_stands_reading():
    """level_weight: the stand's reading (an IMU bias, or the feet's apparent slope from
    encoder zero errors) is taken at that share: 0.5 gives half the offset of 1 (to the
    0.05 deg the stand's own motion changes with the offset), for IMU biases of -+2 deg and
    for encoder biases alone (whose reading is pure error); 1 is the full reading."""
    pol = load_policy(os.path.join(ROOT, "policies", "rabbit_nominal.json"))
    specs = [_imu_bias(-2.0), _imu_bias(2.0), {"encoder_bias_deg": [-1.0, 1.0]}]

    def offsets(**kw):
        robot = _calibrating(
            robot_of(pol), pitch_bias_gain=0.0, stand_time=1.0, stand_shift=0.034, **kw
        )
        rec = {}

        def on_step(k, r):
            if k == 98:  # the last standing step
                rec["offset"] = np.degrees(r["ctrl"]["pitch_offset"]).copy()

        _run(robot, pol.params, specs, "0:10", 1.0, 1001, [0, 1, 2], on_step=on_step)
        return rec["offset"]

    full, half = offsets(), offsets(level_weight=0.5)
    np.testing.assert_allclose(full[:2], [-2.0, 2.0], atol=0.25)
    assert abs(full[2]) > 0.3  # the encoder errors alone read as a tilt
    np.testing.assert_allclose(half, 0.5 * full, atol=0.05)
    np.testing.assert_array_equal(offsets(level_weight=1.0), full)


# ---- Digit: the level-start calibration of IMU roll and pitch from the soles ----------

DIGIT = get_robot("digit")


def _digit_calibrating(robot, **kw):
    kw = {"level_start": 1.0, "stand_time": 0.6, **kw}
    return dataclasses.replace(robot, controller=dataclasses.replace(robot.controller, **kw))


def test_digit_calibration_is_off_by_default():
    assert DIGIT.controller.level_start == 0.0
    s = DIGIT.sensors(np.r_[0, 0, 1, 1, 0, 0, 0, np.zeros(12)], np.zeros(18), np.ones(2, bool))
    st = control.initial_state(2, xp=np)
    st2, s2 = DIGIT.controller.calibrate(st, s, 0.01)
    assert st2 is st and s2 is s


def test_digit_numpy_and_jax_calibration_agree():
    robot = _digit_calibrating(DIGIT, stand_shift=0.02)
    rng = np.random.default_rng(1)
    ctrl = robot.controller
    model_q = DIGIT.initial_qpos(np.asarray(0.0), np.asarray(0.0), np.asarray(0.0))

    def draw():
        qpos = model_q + np.r_[np.zeros(7), rng.normal(0, 0.1, 12)]
        s = robot.sensors(qpos, rng.normal(0, 0.3, 18), rng.uniform(size=2) < 0.7)
        s = {**s, "roll": np.asarray(rng.normal(0, 0.05)), "pitch": np.asarray(rng.normal(0, 0.05))}
        st = {
            **control.initial_state(2, xp=np),
            "pitch_offset": np.asarray(rng.uniform(-0.05, 0.05)),
            "roll_offset": np.asarray(rng.uniform(-0.05, 0.05)),
            "clock": np.asarray(rng.choice([0.0, rng.uniform(0.0, 1.0)])),
            "phase": np.asarray(rng.uniform(0.0, 1.0)),
        }
        return st, s

    def targets(st, s):
        a = np.asarray(DIGIT.nominal_action)
        return ctrl.joint_targets(a, st["phase"], {**s, "ctrl": st})

    with jax.enable_x64(True):
        step_jax = jax.jit(lambda st, s: ctrl.calibrate(st, s, 0.01))
        targets_jax = jax.jit(targets)
        for _ in range(40):
            st, s = draw()
            st_n, s_n = ctrl.calibrate(st, s, 0.01)
            st_j, s_j = step_jax(
                jax.tree_util.tree_map(jnp.asarray, st), jax.tree_util.tree_map(jnp.asarray, s)
            )
            for k in ("pitch_offset", "roll_offset", "clock", "phase"):
                np.testing.assert_allclose(np.asarray(st_j[k]), st_n[k], atol=1e-12, rtol=0)
            for k in ("roll", "pitch"):
                np.testing.assert_allclose(float(s_j[k]), s_n[k], atol=1e-15)
            np.testing.assert_allclose(
                np.asarray(targets_jax(st_j, s_j)), targets(st_n, s_n), atol=1e-12, rtol=0
            )
            assert bool(s_n["standing"]) == (float(st["clock"]) < 0.6)


def test_the_gains_follow_the_phase_the_step_actuates_while_standing():
    """Digit's ankle gains drop around touchdown (leg phase in [1 - before, 1) or [0,
    after)). While it stands the calibration holds the phase at 0: the gains of a step
    are those of phase 0, whatever phase the state carried in (the MJX environment keeps
    the calibrated state, the MuJoCo C episode and the C controller the one before)."""
    robot = _digit_calibrating(DIGIT, passive_after=0.01)
    s = robot.sensors(
        DIGIT.initial_qpos(np.asarray(0.0), np.asarray(0.0), np.asarray(0.0)),
        np.zeros(18),
        np.ones(2, bool),
    )
    before = {**control.initial_state(2, xp=np), "clock": np.asarray(0.3)}
    before["phase"] = np.asarray(0.3)  # mid-stance: stiff ankles, were it walking
    calibrated, _ = robot.controller.calibrate(before, s, 0.01)
    assert float(calibrated["phase"]) == 0.0
    passive = control.gain_scale(robot, calibrated, s)
    assert passive[4] == robot.controller.passive_ankle_gain  # the left ankle, phase 0
    np.testing.assert_array_equal(control.gain_scale(robot, before, s, 0.01), passive)
    assert np.all(control.gain_scale(robot, before, s) == 1.0)  # phase 0.3 itself
    walking = {**before, "clock": np.asarray(5.0)}  # after the stand: the phase runs
    np.testing.assert_array_equal(
        control.gain_scale(robot, walking, s, 0.01), control.gain_scale(robot, walking, s)
    )


def test_digit_stand_reads_the_imu_roll_and_pitch_bias_and_then_walks():
    """Digit stands 0.6 s in its start pose (soles flat on level ground) and reads the IMU's
    roll and pitch bias from its soles to 0.1 deg (the first-step reading is off by more
    than 0.5 deg: the start's joint offsets); then it walks. The shipped digit_randomised
    policy, uncalibrated, falls with -2 deg of roll bias on these tracks."""
    pol = load_policy(os.path.join(ROOT, "policies", "digit_randomised.json"))
    robot = _digit_calibrating(robot_of(pol))
    biases = [(-2.0, 0.0), (2.0, 0.0), (0.0, -2.0), (0.0, 2.0), (1.5, -1.5)]  # (pitch, roll)
    rec = {}

    def on_step(k, r):
        if k in (0, 58):  # the first step; the last standing one (clock 0.58 s)
            rec[k] = np.degrees(np.stack([r["ctrl"]["pitch_offset"], r["ctrl"]["roll_offset"]], -1))

    specs = [_imu_bias(p, r) for p, r in biases]
    starts = list(range(len(biases)))
    out = _run(robot, pol.params, specs, "0:20", 3.0, 1001, starts, on_step=on_step)
    assert not out["fell"].any()
    assert np.all(out["distance"] > 0.5)  # walking after the stand
    np.testing.assert_allclose(rec[58], biases, atol=0.1)
    assert np.max(np.abs(rec[0] - biases)) > 0.5


@pytest.mark.slow  # 26-31 s of Digit walks (the default suite's budget)
def test_the_shipped_digit_slopes_policy_walks_whatever_the_imu_bias():
    """policies/digit_slopes.json (in-sample scenario): 10 s on flat ground with IMU
    roll or pitch biases of +-2 deg walks the same distance as with a true IMU;
    digit_randomised, uncalibrated, falls at once with -2 deg of roll bias."""
    biases = [(0.0, -2.0), (0.0, 2.0), (-2.0, 0.0), (2.0, 0.0), (0.0, 0.0)]  # (pitch, roll)

    def walk(name):
        pol = load_policy(os.path.join(ROOT, "policies", name + ".json"))
        specs = [_imu_bias(p, r) for p, r in biases]
        return pol, _run(robot_of(pol), pol.params, specs, "0:20", 10.0)

    pol, out = walk("digit_slopes")
    assert pol.controller.level_start == 1.0 and pol.controller.stand_time > 0.0
    assert not out["fell"].any()
    assert np.all(out["distance"] > 3.0)
    np.testing.assert_allclose(out["distance"], out["distance"][-1], atol=0.05)
    _, ref = walk("digit_randomised")
    assert ref["fell"][0] and ref["distance"][0] < 1.0


def test_digit_terrain_level_start_reads_the_terrain_sensors_bias_and_keeps_the_pace():
    """terrain_level_start: while Digit stands on the level start the terrain sensor's
    roll and pitch are its bias; the estimate (ctrl "terrain_offset") is the bias to 0.01
    deg and is taken off every terrain reading, so a biased sensor walks the flat at the
    unbiased pace (without it +-2 deg of pitch bias halve or raise it by half). Off: the
    walk is the same floats as before the constant existed."""
    pol = load_policy(os.path.join(ROOT, "policies", "digit_slopes.json"))
    base = robot_of(pol)
    on = dataclasses.replace(
        base, controller=dataclasses.replace(base.controller, terrain_level_start=1.0)
    )
    off = dataclasses.replace(
        base, controller=dataclasses.replace(base.controller, terrain_level_start=0.0)
    )
    biases = [(-2.0, 1.5), (0.0, 0.0), (2.0, -1.5)]  # (pitch, roll) deg
    specs = [{"terrain_pitch_bias_deg": [p, p], "terrain_roll_bias_deg": [r, r]} for p, r in biases]
    rec = {}

    def on_step(k, r):
        if k == 55:  # standing (stand_time 0.6 s): the estimate after the stand's mean
            rec["offset"] = np.degrees(r["ctrl"]["terrain_offset"]).copy()

    out = _run(on, pol.params, specs, "0:10", 8.0, 9001, on_step=on_step)
    np.testing.assert_allclose(rec["offset"], [[r, p] for p, r in biases], atol=0.01)
    assert not out["fell"].any()
    d = out["distance"]
    np.testing.assert_allclose(d, d[1], rtol=0.05)
    raw = _run(off, pol.params, specs, "0:10", 8.0, 9001)
    assert raw["distance"][0] < 0.7 * raw["distance"][1]
    assert raw["distance"][2] > 1.3 * raw["distance"][1]
    np.testing.assert_array_equal(raw["distance"][1], d[1])  # no bias: the same walk


def test_rabbit_without_level_start_does_not_stand_and_walks_off_a_slope_start():
    """The stand before the walk belongs to the level-start reading: with rabbit_slopes's
    controller and level_start 0 (what `lmpc evaluate`'s level-start note advises for a
    start on a slope) the gait's phase runs from the first step, and starts on -8 / +10
    deg slopes walk 8 s; with the level start they are read as IMU bias and, standing on
    the slope, fall within 4 s."""
    from lmpc_jax import terrain
    from lmpc_jax.deploy import Runner

    pol = load_policy(os.path.join(ROOT, "policies", "rabbit_slopes.json"))
    assert pol.controller.level_start == 1.0 and pol.controller.stand_time > 0.0
    shipped = robot_of(pol)
    plain = dataclasses.replace(
        shipped, controller=dataclasses.replace(shipped.controller, level_start=0.0)
    )
    st = control.initial_state(2, xp=np)  # (clock 0: the first step)
    s = plain.sensors(np.r_[0.0, 0.7, 0.0, 0.3, -0.6, -0.3, -0.6], np.zeros(7), np.ones(2, bool))
    _, s_plain = plain.controller.calibrate(st, s, 0.01)
    assert not bool(s_plain["standing"])
    _, s_cal = shipped.controller.calibrate(st, s, 0.01)
    assert bool(s_cal["standing"])
    for spec in ("-8:10", "10:10"):
        track = terrain.parse_track(spec).starting_at(3.0)
        walked = Runner(plain, pol.params).run(track, 8.0)
        assert not walked.fell and walked.distance_m > 3.0, (spec, walked)
        fell = Runner(shipped, pol.params).run(track, 8.0)
        assert fell.fell and fell.time_s < 4.0, (spec, fell)
