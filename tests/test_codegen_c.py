"""The generated C controller (traced from the array-API controller, lmpc_jax.codegen):
compiled with the system compiler under -Werror, loaded through ctypes, compared with the
numpy controller step by step and over whole MuJoCo episodes, for every robot."""

import dataclasses
import json
import os
import subprocess
import sys

import numpy as np
import pytest

from lmpc_jax import codegen_c, control, deploy, faults, policy
from lmpc_jax.codegen import emit_c, symbolic
from lmpc_jax.policy_file import load_policy, robot_of, save_policy
from lmpc_jax.robots import get_robot

RABBIT = get_robot("rabbit")
DIGIT = get_robot("digit")
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
POLICIES = os.path.join(ROOT, "policies")

pytestmark = pytest.mark.skipif(
    codegen_c.find_compiler() is None, reason="no C compiler (cc) on this machine"
)


def _random_policy(robot, seed=0):
    """The seed policy with every matrix entry and the normalisation perturbed, so that all
    observation columns and action rows are exercised."""
    rng = np.random.default_rng(seed)
    p = policy.seed_params(robot)
    p["M"] = p["M"] + rng.normal(0, 0.5, p["M"].shape)
    p["mu"] = rng.normal(0, 0.05, robot.n_obs)
    p["sigma"] = p["sigma"] * rng.uniform(0.5, 2.0, robot.n_obs)
    return p


@pytest.fixture(scope="module")
def c_rabbit(tmp_path_factory):
    return codegen_c.build(str(tmp_path_factory.mktemp("rabbit")), RABBIT, _random_policy(RABBIT))


@pytest.fixture(scope="module")
def c_digit(tmp_path_factory):
    return codegen_c.build(str(tmp_path_factory.mktemp("digit")), DIGIT, _random_policy(DIGIT))


def _random_batch(robot, rng, n):
    """n random sensor dicts and controller states (batched), around the model's pose."""
    model = robot.load_model()
    s0 = emit_c.example_sensors(robot, model)
    s = {}
    for k, v in s0.items():
        v = np.asarray(v)
        if v.dtype == bool:
            s[k] = rng.uniform(size=(n,) + v.shape) < 0.6
        else:
            s[k] = v + rng.normal(0, 0.25, (n,) + v.shape)
    st0 = emit_c.initial_state(robot, len(robot.joint_names))
    st = {k: np.broadcast_to(np.asarray(v), (n,) + np.shape(v)).copy() for k, v in st0.items()}
    st["phase"] = rng.uniform(0, 1, n)
    st["support_pitch"] = rng.uniform(-0.3, 0.3, n)
    st["contact"] = rng.uniform(size=(n, robot.n_legs)) < 0.5
    # (the contact debounce reads it: 0, 1 or 2 steps of a differing switch so far)
    st["contact_count"] = rng.integers(0, 3, (n, robot.n_legs)).astype(float)
    # (Rabbit's remembered footholds read them)
    st["planted"] = rng.uniform(size=(n, robot.n_legs)) < 0.5
    st["foothold_age"] = np.where(rng.uniform(size=(n, robot.n_legs)) < 0.2, 1e9, 0.0)
    st["foothold_age"] += rng.integers(0, 8, (n, robot.n_legs))
    st["foothold"] = rng.normal(0, 0.2, (n, robot.n_legs, 2)) + [0.0, -0.7]
    st["feet_last"] = rng.normal(0, 0.2, (n, robot.n_legs, 2)) + [0.0, -0.7]
    st["foot_motion"] = rng.normal(0, 0.005, (n, 2))
    st["speed_fast"] = rng.uniform(-0.5, 2.0, n)  # (Rabbit's overspeed step reads it)
    # (Rabbit's landing check reads them)
    st["landing"] = rng.uniform(size=(n, robot.n_legs)) < 0.3
    st["support_next"] = rng.uniform(-0.3, 0.3, n)
    st["pitch_filtered"] = rng.uniform(-0.3, 0.3, n)  # (Rabbit's IMU filter reads it)
    st["support_roll"] = rng.uniform(-0.3, 0.3, n)  # (Digit's cross-slope shear and lift)
    return s, st


def _compare(robot, ctrl, params, n, seed=1, atol=1e-9, clocks=None):
    """C against numpy on n random cases in one batched call; returns the worst target
    difference and how many support-plane estimates changed. clocks: the controller
    state's clock (s) is drawn uniformly in [0, clocks), a quarter of it 0."""
    rng = np.random.default_rng(seed)
    s, st = _random_batch(robot, rng, n)
    if clocks is not None:
        st["clock"] = np.where(rng.uniform(size=n) < 0.25, 0.0, rng.uniform(0, clocks, n))
    tn, sn, on, an = control.control_step(robot, params, st, s, ctrl.dt)
    gn = control.gain_scale(robot, st, s, ctrl.dt)
    tc, sc, oc, ac, gc = ctrl.step_with_gains(robot, params, st, s, ctrl.dt)
    np.testing.assert_allclose(oc, on, atol=atol, rtol=0)
    np.testing.assert_allclose(ac, an, atol=atol, rtol=0)
    np.testing.assert_allclose(tc, tn, atol=atol, rtol=0)
    np.testing.assert_allclose(gc, np.ones_like(tn) if gn is None else gn, atol=0, rtol=0)
    assert sorted(sc) == sorted(sn)
    for k in sn:
        if np.asarray(sn[k]).dtype == bool:
            np.testing.assert_array_equal(sc[k], sn[k])
        else:
            np.testing.assert_allclose(sc[k], sn[k], atol=atol, rtol=0)
    return float(np.max(np.abs(tc - tn))), int(np.sum(sn["support_pitch"] != st["support_pitch"]))


def test_rabbit_control_step_matches_numpy(c_rabbit):
    p = _random_policy(RABBIT)
    worst, updates = _compare(RABBIT, c_rabbit, p, 3000)
    assert worst < 1e-12  # double: only libm vs numpy rounding differences
    assert updates > 100  # the support-plane estimate was exercised


def test_digit_control_step_matches_numpy(c_digit):
    p = _random_policy(DIGIT)
    worst, updates = _compare(DIGIT, c_digit, p, 2000)
    assert worst < 1e-12
    assert updates > 100


@pytest.mark.parametrize(
    "robot, constants",
    [
        (
            RABBIT,
            {
                "level_start": 1.0,
                "pitch_bias_gain": 0.02,
                "stand_time": 0.5,
                "stand_shift": 0.03,
                "swing_lift": 0.015,
                "handover_update": 1.0,
                "support_filter": 0.7,
                "overspeed_step": 0.15,
                "overspeed_threshold": 0.2,
                "fast_speed_filter": 0.3,
                "level_weight": 0.7,
                "landing_check": 1.0,
                "imu_filter": 0.9,
                "contact_debounce": 2.0,
            },
        ),
        (
            RABBIT,
            {
                "level_start": 1.0,
                "pitch_bias_gain": 0.02,
                "stand_time": 0.5,
                "support_filter": 0.7,
                "imu_filter": 0.9,
                "foothold_memory": 1.0,
                "landing_window": 0.2,
                "contact_debounce": 2.0,
            },
        ),
        (
            DIGIT,
            {
                "level_start": 1.0,
                "stand_time": 0.5,
                "stand_shift": 0.01,
                "swing_lift": 0.01,
                "roll_shear": 0.4,
                "roll_lift": 0.1,
                "lateral_placement": 0.1,
                "incline_lead": 0.25,
                "incline_from": 0.1,
                "stair_placement": 0.06,
                "terrain_level_start": 1.0,
                "slope_start": 0.1,
                "contact_debounce": 3.0,
            },
        ),
    ],
    ids=["rabbit", "rabbit-footholds", "digit"],
)
def test_calibrating_controllers_match_numpy(tmp_path, robot, constants):
    """The IMU calibration (the level start, the stand before the walk, Rabbit's speed
    integrator; with a swing lift, the overspeed step, the landing check and the IMU
    filter, the contact debounce, the remembered footholds, and for Digit the cross-slope
    shear and lift, the lateral foot placement, the incline lead, the stair placement
    and the terrain sensor's calibration) in the generated C: numpy's step on random
    states standing and walking."""
    calibrating = dataclasses.replace(
        robot, controller=dataclasses.replace(robot.controller, **constants)
    )
    p = _random_policy(robot)
    ctrl = codegen_c.build(str(tmp_path / robot.name), calibrating, p)
    worst, _ = _compare(calibrating, ctrl, p, 1000, clocks=3.0)
    assert worst < 1e-9
    s, st = _random_batch(robot, np.random.default_rng(3), 200)
    moved = (
        ctrl(calibrating, p, st, s, ctrl.dt)[0] - control.control_step(robot, p, st, s, ctrl.dt)[0]
    )
    assert np.max(np.abs(moved)) > 1e-3  # the calibration changes the step


def test_one_policy_per_simulation(c_rabbit):
    """The batched step takes one policy per simulation (as in training)."""
    n = 64
    ps = [_random_policy(RABBIT, seed=i) for i in range(n)]
    p = {k: np.stack([q[k] for q in ps]) for k in ps[0]}
    s, st = _random_batch(RABBIT, np.random.default_rng(7), n)
    tn = np.stack(
        [
            control.control_step(
                RABBIT,
                ps[i],
                {k: v[i] for k, v in st.items()},
                {k: v[i] for k, v in s.items()},
                c_rabbit.dt,
            )[0]
            for i in range(n)
        ]
    )
    tc = c_rabbit(RABBIT, p, st, s, c_rabbit.dt)[0]
    np.testing.assert_allclose(tc, tn, atol=1e-12, rtol=0)
    assert np.ptp(tc[:, 0]) > 1e-3  # the policies really differ


def test_init_and_pd_torque(c_digit):
    st = c_digit.initial_state()
    ref = emit_c.initial_state(DIGIT, len(DIGIT.joint_names))
    assert sorted(st) == sorted(ref)
    for k in ref:
        np.testing.assert_array_equal(st[k], ref[k])
    pd = codegen_c.pd_constants(DIGIT.load_model())
    rng = np.random.default_rng(2)
    for _ in range(200):
        qt, q = rng.uniform(-1, 1, (2, 12))
        qd, g = rng.normal(0, 3, 12), rng.uniform(0, 1, 12)
        tau = control.pd_torque(qt, q, qd, pd["kp"] * g, pd["kd"] * g, pd["tau_high"])
        np.testing.assert_allclose(c_digit.pd_torque(qt, q, qd, g), tau, atol=1e-9, rtol=0)


def test_pd_law_is_the_models_actuator():
    import mujoco

    model = RABBIT.load_model()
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


SLOPE_PUSH = ("0:2,8:4,0:3,-8:4,0:3", "t=2.0,fx=10,fy=0,dur=0.25")


def _c_vs_numpy_episode(robot, name, track, push):
    from lmpc_jax.world.pushes import parse_push

    pol = load_policy(os.path.join(POLICIES, f"{name}.json"))
    runner = deploy.Runner(robot_of(pol), pol.params)
    pushes = (parse_push(push),)
    ref = runner.run(track, 20.0, pushes=pushes)
    ctrl = codegen_c.build_for_robot(robot_of(pol), runner.model)
    got = runner.run(track, 20.0, pushes=pushes, controller=ctrl)
    assert not ref.fell and not got.fell
    assert ref.distance_m > 3.0
    assert abs(got.distance_m - ref.distance_m) < 1e-6
    assert abs(got.max_abs_pitch_deg - ref.max_abs_pitch_deg) < 1e-6


@pytest.mark.parametrize("name", ["rabbit_slopes", "rabbit_nominal"])
def test_rabbit_episode_with_c_in_the_loop_matches_numpy(name):
    """20 s on slopes with a push in MuJoCo C: the compiled controller walks the numpy
    controller's distance to 1e-6 m (the shipped policy and the nominal-world one)."""
    _c_vs_numpy_episode(RABBIT, name, *SLOPE_PUSH)


@pytest.mark.slow
def test_digit_episode_with_c_in_the_loop_matches_numpy():
    _c_vs_numpy_episode(DIGIT, "digit_nominal", "0:1,13:3,0:2,-13:3,0:3", SLOPE_PUSH[1])


def test_episodes_auto_controller_falls_back_to_numpy(monkeypatch):
    from lmpc_jax.codegen import runtime
    from lmpc_jax.episode.cpu import Episodes

    ep = Episodes(RABBIT)
    assert ep.controller_fn("auto") is not control.control_step
    monkeypatch.setattr(runtime, "find_compiler", lambda: None)
    ep2 = Episodes(RABBIT)
    assert ep2.controller_fn("auto") is control.control_step
    with pytest.raises(runtime.NoCompilerError):
        runtime.compile_shared(".", "x.so")
    with pytest.raises(ValueError, match="'fortran' is unknown"):
        ep2.controller_fn("fortran")


def test_generated_numbers_come_from_the_policy():
    p = _random_policy(RABBIT)
    src = codegen_c.generate(RABBIT, p, name="x").source
    assert codegen_c.lit(p["M"][1, 2]) in src
    assert codegen_c.lit(p["sigma"][0]) in src
    other = {**p, "M": p["M"] * 2.0}
    assert codegen_c.generate(RABBIT, other, name="x").source != src


def test_swept_controller_exports_its_constants(tmp_path):
    """The C is traced from robot.controller: a swept controller compiles to C that matches
    the swept numpy controller, not the default."""
    c = dataclasses.replace(
        RABBIT.controller, level_fraction=0.8, slope_follow=0.3, min_contact_spacing=0.06
    )
    swept = dataclasses.replace(RABBIT, controller=c)
    p = _random_policy(RABBIT)
    ctrl = codegen_c.build(str(tmp_path / "swept"), swept, p)
    _compare(swept, ctrl, p, 1000)
    s, st = _random_batch(RABBIT, np.random.default_rng(5), 200)
    moved = ctrl(swept, p, st, s, ctrl.dt)[0] - control.control_step(RABBIT, p, st, s, ctrl.dt)[0]
    assert np.max(np.abs(moved)) > 1e-3


def test_python_control_flow_on_traced_values_is_refused():
    """A controller that branches on a measured value cannot become straight-line C: the
    tracer says so in one line instead of generating something else."""

    @dataclasses.dataclass(frozen=True)
    class Branchy(type(RABBIT.controller)):
        def joint_targets(self, action, phase, s):
            q = super().joint_targets(action, phase, s)
            return q * 0.5 if s["pitch"] > 0 else q

    robot = dataclasses.replace(RABBIT, controller=Branchy())
    with pytest.raises(symbolic.TracingError, match="xp.where") as e:
        codegen_c.generate(robot, policy.seed_params(RABBIT))
    assert "\n" not in str(e.value)


def _lmpc(*args, env=None):
    return subprocess.run(
        [sys.executable, "-m", "lmpc_jax.cli", *args],
        capture_output=True,
        text=True,
        timeout=300,
        env=env,
    )


#: a worked example: what a robot's computer runs (init, step, PD torque), compiled
#: against the exported files with the strict flags
EXAMPLE = r"""
#include <math.h>
#include <stdio.h>
#include "lmpc_controller.h"

int main(void)
{
    lmpc_inputs in = {0};
    lmpc_state st;
    lmpc_outputs out;
    double q[LMPC_N_JOINTS] = {0}, qdot[LMPC_N_JOINTS] = {0}, tau[LMPC_N_JOINTS];
    int k, j, bad = 0;
    lmpc_init(&st);
    for (k = 0; k < 200; ++k) {
        in.pitch = k == 50 ? NAN : 0.01 * sin(0.1 * k);
        in.contact[0] = 1;
        lmpc_step(&in, &st, &out);
        lmpc_pd_torque(&out, q, qdot, tau);
        for (j = 0; j < LMPC_N_JOINTS; ++j) bad += !isfinite(out.q_target[j]) || !isfinite(tau[j]);
        if (k == 50 && out.inputs_ok) bad += 1;
    }
    printf("%d %.6f\n", bad, st.phase);
    return bad != 0;
}
"""


@pytest.mark.parametrize(
    "name", ["rabbit_slopes", "digit_slopes", "rabbit_nominal", "digit_nominal"]
)
def test_cli_export_c_of_every_robot(tmp_path, name):
    """`lmpc export POLICY --format c` for both robots: the files compile with zero
    warnings under -std=c99 -Wall -Wextra -pedantic -Werror and a worked example runs."""
    out = tmp_path / "c"
    r = _lmpc("export", os.path.join(POLICIES, f"{name}.json"), "--format", "c", "--out", str(out))
    assert r.returncode == 0, r.stderr
    assert sorted(os.listdir(out)) == sorted([codegen_c.HEADER_NAME, codegen_c.SOURCE_NAME])
    (tmp_path / "main.c").write_text(EXAMPLE)
    exe = tmp_path / "example"
    cmd = [codegen_c.find_compiler(), *codegen_c.CFLAGS, "-I", str(out), "-o", str(exe)]
    cmd += [str(tmp_path / "main.c"), str(out / codegen_c.SOURCE_NAME), "-lm"]
    cc = subprocess.run(cmd, capture_output=True, text=True)
    assert cc.returncode == 0 and cc.stderr == "", cc.stderr
    run = subprocess.run([str(exe)], capture_output=True, text=True)
    assert run.returncode == 0, run.stdout
    phase = float(run.stdout.split()[1])
    robot = robot_of(load_policy(os.path.join(POLICIES, f"{name}.json")))
    if robot.controller.level_start:
        # a calibrating controller first stands on the level start (Rabbit until both
        # feet are down, which this example never sets); its clock against numpy's:
        # test_calibrating_controllers_match_numpy
        assert 0.0 <= phase < 1.0
    else:
        # 199 good steps advance the clock by 199 f dt (the bad step holds it)
        expected = (199 * robot.gait.frequency * robot.control_dt(robot.load_model())) % 1.0
        assert abs(phase - expected) < 1e-5


def test_cli_export_c_from_a_policy_file(tmp_path):
    p = _random_policy(RABBIT)
    path, _ = save_policy(tmp_path / "p.json", RABBIT, p, name="p")
    out = tmp_path / "c"
    r = _lmpc("export", path, "--format", "c", "--out", str(out))
    assert r.returncode == 0, r.stderr
    src = (out / codegen_c.SOURCE_NAME).read_text()
    assert codegen_c.lit(load_policy(path).params["M"][1, 2]) in src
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
        ("evaluate", "policies/rabbit_seed.json", "--track", "0:1", "--seconds", "1")
        + ("--controller", "fortran"),
        ("evaluate", "policies/rabbit_seed.json", "--track", "0:1", "--seconds", "1")
        + ("--controller", "c", "--backend", "mjx"),
    ],
)
def test_cli_bad_input(args):
    r = _lmpc(*args)
    assert r.returncode == 2
    assert len(r.stderr.strip().splitlines()) == 1


def test_cli_evaluate_controller_c_gives_the_numpy_json():
    args = ["evaluate", os.path.join(POLICIES, "rabbit_nominal.json"), "--track"]
    args += [SLOPE_PUSH[0], "--push", SLOPE_PUSH[1], "--seconds", "6", "--json"]
    ref = _lmpc(*args)
    got = _lmpc(*args, "--controller", "c")
    assert ref.returncode == 0 and got.returncode == 0, got.stderr
    assert json.loads(got.stdout) == json.loads(ref.stdout)


def test_cli_evaluate_controller_c_without_a_compiler(tmp_path):
    # an empty library cache: a library compiled earlier would be used without a compiler
    env = {**os.environ, "PATH": str(tmp_path), "CC": "", "LMPC_C_CACHE": str(tmp_path / "c")}
    r = _lmpc(
        "evaluate", os.path.join(POLICIES, "rabbit_seed.json"), "--track", "0:1", "--seconds",
        "1", "--controller", "c", env=env,
    )  # fmt: skip
    assert r.returncode == 3  # the environment lacks something
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "no C compiler found" in lines[0]


def test_fault_memory_is_part_of_the_generated_state():
    src = codegen_c.generate(RABBIT, policy.seed_params(RABBIT)).header
    assert "double fault_hold[4];" in src and "double fault_count;" in src
    assert f"LMPC_FAULT_HOLD_STEPS {faults.HOLD_STEPS}" in src
