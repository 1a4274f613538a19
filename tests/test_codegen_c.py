"""The generated C controller: compiled with the system compiler, loaded through ctypes,
compared with the numpy runtime step by step and over a whole MuJoCo episode."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from lmpc_jax import codegen_c, control, deploy, policy
from lmpc_jax.policy_file import load_policy, save_policy
from lmpc_jax.robots import get_robot

ROBOT = get_robot("rabbit")

pytestmark = pytest.mark.skipif(
    codegen_c.find_compiler() is None, reason="no C compiler (cc) on this machine"
)


def _random_policy(seed=0):
    """The seed policy with every matrix entry and the normalisation perturbed, so that all
    observation columns and action rows are exercised."""
    rng = np.random.default_rng(seed)
    p = policy.seed_params(ROBOT)
    p["M"] = p["M"] + rng.normal(0, 0.5, p["M"].shape)
    p["mu"] = rng.normal(0, 0.05, ROBOT.n_obs)
    p["sigma"] = p["sigma"] * rng.uniform(0.5, 2.0, ROBOT.n_obs)
    return p


@pytest.fixture(scope="module")
def random_policy():
    return _random_policy()


@pytest.fixture(scope="module")
def c_double(tmp_path_factory, random_policy):
    return codegen_c.build(str(tmp_path_factory.mktemp("c64")), ROBOT, random_policy)


@pytest.fixture(scope="module")
def c_float(tmp_path_factory, random_policy):
    return codegen_c.build(str(tmp_path_factory.mktemp("c32")), ROBOT, random_policy, real="float")


def _random_case(rng):
    qpos = np.zeros(7)
    qpos[2] = rng.uniform(-0.4, 0.4)
    qpos[3:7] = rng.uniform([-0.6, 0.0, -0.6, 0.0], [0.6, 1.2, 0.6, 1.2])
    qvel = rng.normal(0, 1, 7)
    contact = rng.uniform(size=2) < 0.6
    cstate = {
        "phase": np.asarray(rng.uniform(0, 1)),
        "support_pitch": np.asarray(rng.uniform(-0.3, 0.3)),
        "support_roll": np.asarray(0.0),
        "contact": rng.uniform(size=2) < 0.5,
    }
    return ROBOT.sensors(qpos, qvel, contact), cstate


def _compare_steps(ctrl, params, n, atol, seed=1):
    rng = np.random.default_rng(seed)
    dt = ctrl.dt
    worst = 0.0
    updates = 0
    for _ in range(n):
        s, cs = _random_case(rng)
        tn, csn, on, an = control.control_step(ROBOT, params, cs, s, dt)
        tc, csc, oc, ac = ctrl(ROBOT, params, cs, s, dt)
        np.testing.assert_allclose(oc, on, atol=atol, rtol=0)
        np.testing.assert_allclose(ac, an, atol=atol, rtol=0)
        np.testing.assert_allclose(tc, tn, atol=atol, rtol=0)
        np.testing.assert_allclose(csc["support_pitch"], csn["support_pitch"], atol=atol)
        np.testing.assert_allclose(csc["phase"], csn["phase"], atol=atol)
        np.testing.assert_array_equal(csc["contact"], csn["contact"])
        updates += csn["support_pitch"] != cs["support_pitch"]
        worst = max(worst, float(np.max(np.abs(tc - tn))))
    return worst, updates


def test_control_step_matches_numpy_double(c_double, random_policy):
    worst, updates = _compare_steps(c_double, random_policy, 3000, atol=1e-5)
    assert worst < 1e-9  # double: only libm vs numpy rounding differences
    assert updates > 100  # the support-plane estimate was exercised


def test_control_step_matches_numpy_float(c_float, random_policy):
    worst, _ = _compare_steps(c_float, random_policy, 3000, atol=1e-5)
    assert worst > 0  # really single precision


def test_pieces_match_numpy(c_double, random_policy):
    rng = np.random.default_rng(2)
    model = ROBOT.load_model()
    pd = codegen_c.pd_constants(model)
    for _ in range(1000):
        obs = rng.normal(0, 0.3, ROBOT.n_obs)
        np.testing.assert_allclose(
            c_double.policy(obs), policy.act(random_policy, obs), atol=1e-12, rtol=0
        )
        # actions beyond the limits reach the IK's clamp to the reachable annulus
        action = rng.uniform(-0.6, 0.6, ROBOT.n_act)
        phase, pitch, slope = rng.uniform(0, 1), rng.uniform(-0.5, 0.5), rng.uniform(-0.4, 0.4)
        # the gait sees the controller's state (support-plane estimate) as s["ctrl"]
        s = {"pitch": np.asarray(pitch), "ctrl": {"support_pitch": np.asarray(slope)}}
        expected = ROBOT.joint_targets(action, np.asarray(phase), s)
        np.testing.assert_allclose(
            c_double.joint_targets(action, phase, pitch, slope), expected, atol=1e-12, rtol=0
        )
        qt, q = rng.uniform(-1, 1, 4), rng.uniform(-1, 1, 4)
        qd = rng.normal(0, 3, 4)
        tau = control.pd_torque(qt, q, qd, pd["kp"], pd["kd"], pd["tau_high"])
        np.testing.assert_allclose(c_double.pd_torque(qt, q, qd), tau, atol=1e-9, rtol=0)


def test_pd_law_is_the_models_actuator():
    import mujoco

    model = ROBOT.load_model()
    data = mujoco.MjData(model)
    pd = codegen_c.pd_constants(model)
    rng = np.random.default_rng(3)
    data.qpos[3:7] = rng.uniform(-0.5, 0.5, 4)
    data.qvel[3:7] = rng.normal(0, 2, 4)
    data.ctrl[:] = rng.uniform(-0.5, 0.5, 4)
    mujoco.mj_forward(model, data)
    tau = control.pd_torque(
        data.ctrl, data.qpos[3:7], data.qvel[3:7], pd["kp"], pd["kd"], pd["tau_high"]
    )
    np.testing.assert_allclose(data.actuator_force, tau, atol=1e-9)


def test_episode_driven_by_c_matches_numpy(c_double, c_float):
    """20 s on slopes in MuJoCo C with the seed policy: the C controller walks as far as
    the numpy one (double: the same to rounding; float: within 1 %)."""
    seed = policy.seed_params(ROBOT)
    runner = deploy.Runner(ROBOT, seed)
    track = "0:2,8:4,0:3,-8:4,0:3"
    ref = runner.run(track, 20.0)
    assert not ref.fell and ref.distance_m > 10.0
    import tempfile

    with tempfile.TemporaryDirectory() as d:
        c64 = codegen_c.build(os.path.join(d, "64"), ROBOT, seed)
        c32 = codegen_c.build(os.path.join(d, "32"), ROBOT, seed, real="float")
        r64 = runner.run(track, 20.0, controller=c64)
        r32 = runner.run(track, 20.0, controller=c32)
    assert not r64.fell and not r32.fell
    assert abs(r64.distance_m - ref.distance_m) < 0.01 * ref.distance_m
    assert abs(r64.distance_m - ref.distance_m) < 1e-6
    assert abs(r32.distance_m - ref.distance_m) < 0.01 * ref.distance_m


def test_default_runner_path_unchanged():
    """controller=None is the numpy control_step, bit for bit."""
    seed = policy.seed_params(ROBOT)
    runner = deploy.Runner(ROBOT, seed)
    a = runner.run("0:1,5:2", 2.0, record=True)
    b = runner.run("0:1,5:2", 2.0, record=True, controller=control.control_step)
    assert a.distance_m == b.distance_m
    assert a.trace["obs"] == b.trace["obs"]


def test_generated_numbers_come_from_the_policy(tmp_path, random_policy):
    src = codegen_c.generate(ROBOT, random_policy, name="x").source
    assert codegen_c.lit(random_policy["M"][1, 2]) in src
    assert codegen_c.lit(random_policy["sigma"][0]) in src
    other = {**random_policy, "M": random_policy["M"] * 2.0}
    assert codegen_c.generate(ROBOT, other, name="x").source != src


def _lmpc(*args):
    return subprocess.run(
        [sys.executable, "-m", "lmpc_jax.cli", *args], capture_output=True, text=True, timeout=120
    )


def test_cli_export_c_from_a_policy_file(tmp_path, random_policy):
    path, _ = save_policy(tmp_path / "p.json", ROBOT, random_policy, name="p")
    out = tmp_path / "c"
    r = _lmpc("export", path, "--format", "c", "--out", str(out))
    assert r.returncode == 0, r.stderr
    assert sorted(os.listdir(out)) == sorted([codegen_c.HEADER_NAME, codegen_c.SOURCE_NAME])
    ctrl = codegen_c.CController(
        codegen_c.compile_shared(str(out), str(tmp_path / "lib.so")),
        ROBOT,
        ROBOT.control_dt(ROBOT.load_model()),
    )
    params = load_policy(path).params
    _compare_steps(ctrl, params, 200, atol=1e-9)
    # the JSON format accepts a policy file too (re-export)
    r = _lmpc("export", path, "--out", str(tmp_path / "q.json"))
    assert r.returncode == 0, r.stderr
    assert (
        json.load(open(tmp_path / "q.json"))["policy"]["M"] == json.load(open(path))["policy"]["M"]
    )


@pytest.mark.parametrize(
    "args",
    [
        ("export", "missing.json", "--format", "c", "--out", "x"),
        ("export", "missing.json", "--format", "rust"),
    ],
)
def test_cli_export_bad_input(tmp_path, args):
    r = _lmpc(*args)
    assert r.returncode == 2
    assert len(r.stderr.strip().splitlines()) == 1


def test_swept_controller_exports_its_constants(tmp_path, random_policy):
    """The generated C reads Rabbit's controller constants from robot.controller: a swept
    controller compiles to C that matches the swept numpy controller, not the default."""
    import dataclasses

    c = dataclasses.replace(
        ROBOT.controller, level_fraction=0.8, slope_follow=0.3, min_contact_spacing=0.06
    )
    swept = dataclasses.replace(ROBOT, controller=c)
    src = codegen_c.generate(swept, random_policy, name="x").source
    for v in (-0.8, 0.3, 0.06):
        assert codegen_c.lit(v) in src
    ctrl = codegen_c.build(str(tmp_path / "swept"), swept, random_policy)
    rng = np.random.default_rng(4)
    moved = 0.0
    for _ in range(200):
        action = rng.uniform(-0.3, 0.3, ROBOT.n_act)
        phase, pitch, slope = rng.uniform(0, 1), rng.uniform(-0.4, 0.4), rng.uniform(-0.3, 0.3)
        s = {"pitch": np.asarray(pitch), "ctrl": {"support_pitch": np.asarray(slope)}}
        expected = swept.joint_targets(action, np.asarray(phase), s)
        got = ctrl.joint_targets(action, phase, pitch, slope)
        np.testing.assert_allclose(got, expected, atol=1e-12, rtol=0)
        moved = max(moved, float(np.max(np.abs(got - ROBOT.joint_targets(action, phase, s)))))
    assert moved > 1e-3
    # and over whole control steps (the support-plane estimate's spacing too)
    rng = np.random.default_rng(5)
    for _ in range(500):
        s, cs = _random_case(rng)
        tn, csn, _, _ = control.control_step(swept, random_policy, cs, s, ctrl.dt)
        tc, csc, _, _ = ctrl(swept, random_policy, cs, s, ctrl.dt)
        np.testing.assert_allclose(tc, tn, atol=1e-9, rtol=0)
        np.testing.assert_allclose(csc["support_pitch"], csn["support_pitch"], atol=1e-9)


def test_robots_without_a_c_generator_are_refused(random_policy):
    digit = get_robot("digit")
    p = policy.seed_params(digit)
    for call in (lambda: codegen_c.generate(digit, p), lambda: codegen_c.sensor_layout(digit)):
        with pytest.raises(ValueError, match="no C code generator for robot 'digit'") as e:
            call()
        assert "\n" not in str(e.value)
    with pytest.raises(ValueError, match="; have: rabbit$"):
        codegen_c.generate(digit, p)
