"""Faults at the controller's inputs (lmpc_jax.faults): NaN, inf and out-of-range sensor
readings never give NaN or unbounded outputs, and the fallback (hold the last good
targets, then damp to the measured joint angles, then resume) is the same in numpy, JAX
and the generated C."""

import numpy as np
import pytest

from lmpc_jax import codegen_c, control, faults, policy
from lmpc_jax.codegen import emit_c
from lmpc_jax.robots import get_robot

RABBIT = get_robot("rabbit")
DIGIT = get_robot("digit")
ROBOTS = {"rabbit": RABBIT, "digit": DIGIT}
has_cc = pytest.mark.skipif(codegen_c.find_compiler() is None, reason="no C compiler")


def _setup(robot):
    model = robot.load_model()
    s = {k: np.asarray(v) for k, v in emit_c.example_sensors(robot, model).items()}
    st = emit_c.initial_state(robot, len(robot.joint_names))
    return policy.seed_params(robot), s, st, robot.control_dt(model)


def _sequence(n_good=5, n_bad=faults.HOLD_STEPS + 5, n_after=3):
    """Which steps are bad: good, a run of bad ones longer than the hold, good again."""
    return [False] * n_good + [True] * n_bad + [False] * n_after


def _spoil(s, k, bad, key, value):
    """The sensors of step k: moving a little, `key`'s first entry `value` when bad."""
    out = dict(s)
    out["q"] = s["q"] + 0.01 * np.sin(0.3 * k + np.arange(s["q"].shape[-1]))
    out["pitch"] = s["pitch"] + 0.02 * np.sin(0.2 * k)
    if bad:
        v = np.array(out[key], np.float64)
        v.reshape(-1)[0] = value
        out[key] = v
    return out


def _run(step, robot, key, value):
    """Targets and states of a fault sequence through `step` (control_step's signature)."""
    p, s, st, dt = _setup(robot)
    out = []
    for k, bad in enumerate(_sequence()):
        sk = _spoil(s, k, bad, key, value)
        targets, st, obs, action = step(robot, p, st, sk, dt)
        out.append((np.asarray(targets), {a: np.asarray(b) for a, b in st.items()}, sk))
        assert np.all(np.isfinite(np.asarray(targets)))
        assert np.all(np.isfinite(np.asarray(obs))) and np.all(np.isfinite(np.asarray(action)))
    return out


def _check_fallback(out, atol=0.0):
    """The documented fallback on `_sequence()`: hold for HOLD_STEPS bad steps, then the
    measured joint angles (damp), the state frozen, then the controller resumes."""
    seq = _sequence()
    first_bad = seq.index(True)
    last_good = out[first_bad - 1]
    for k, bad in enumerate(seq):
        targets, st, sk = out[k]
        if not bad:
            assert st["fault_count"] == 0.0
            continue
        n = k - first_bad + 1  # consecutive bad steps so far
        if n < faults.HOLD_STEPS:
            np.testing.assert_allclose(targets, last_good[0], atol=atol, rtol=0)
        else:
            # the measured joint angles; the held target where an encoder reads badly
            q = np.asarray(sk["q"], np.float64)
            q = np.where(np.abs(q) <= faults.limit("q"), q, last_good[0])
            np.testing.assert_allclose(targets, q, atol=max(atol, 1e-6), rtol=0)
        # the controller's state is held as it was at the last good step
        np.testing.assert_allclose(st["phase"], last_good[1]["phase"], atol=atol, rtol=0)
        np.testing.assert_allclose(st["fault_hold"], last_good[0], atol=atol, rtol=0)
    resumed = out[len(seq) - 1][1]
    assert resumed["fault_count"] == 0.0 and resumed["phase"] != last_good[1]["phase"]


CASES = [
    ("rabbit", "pitch", np.nan),
    ("rabbit", "pitch_rate", np.inf),
    ("rabbit", "q", -np.inf),
    ("rabbit", "pitch", 1e9),
    ("digit", "pitch", np.nan),
    ("digit", "roll_rate", 1e6),
    ("digit", "terrain_pitch", np.nan),
]


@pytest.mark.parametrize("name,key,value", CASES)
def test_numpy_fallback(name, key, value):
    out = _run(control.control_step, ROBOTS[name], key, value)
    _check_fallback(out)


@pytest.mark.parametrize("name", ["rabbit", "digit"])
def test_every_sensor_non_finite_gives_finite_outputs(name):
    robot = ROBOTS[name]
    p, s, st, dt = _setup(robot)
    for key, v in s.items():
        if v.dtype == bool:
            continue
        for value in (np.nan, np.inf, -1e12):
            bad = dict(s)
            bad[key] = np.full(v.shape, value)
            targets, new, obs, action = control.control_step(robot, p, st, bad, dt)
            for x in (targets, obs, action, *new.values()):
                assert np.all(np.isfinite(np.asarray(x, np.float64))), (key, value)


def test_good_inputs_are_untouched():
    """Finite, in-range inputs: the guarded step is the plain step, bit for bit."""
    rng = np.random.default_rng(0)
    for robot in (RABBIT, DIGIT):
        p, s, st, dt = _setup(robot)
        for _ in range(20):
            sk = {
                k: v if v.dtype == bool else v + rng.normal(0, 0.1, v.shape) for k, v in s.items()
            }
            st = {**st, "phase": np.asarray(rng.uniform())}
            a = control.control_step(robot, p, st, sk, dt)
            b = control._step(robot, p, st, sk, dt)
            np.testing.assert_array_equal(a[0], b[0])
            np.testing.assert_array_equal(a[2], b[2])
            for k in b[1]:
                if not k.startswith("fault_"):
                    np.testing.assert_array_equal(a[1][k], b[1][k])
            np.testing.assert_array_equal(a[1]["fault_hold"], b[0])  # the new good targets
            assert a[1]["fault_count"] == 0.0


def test_state_without_fault_memory_damps_at_once():
    p, s, st, dt = _setup(RABBIT)
    st = control.initial_state(RABBIT.n_legs)  # an old caller's state
    bad = {**s, "pitch": np.asarray(np.nan)}
    targets, new, _, _ = control.control_step(RABBIT, p, st, bad, dt)
    np.testing.assert_array_equal(targets, s["q"])
    assert new["phase"] == st["phase"]


def test_pd_torque_never_nan():
    qt, q, qd = np.zeros(4), np.array([0.1, np.nan, np.inf, 0.2]), np.array([1.0, 0, 0, np.nan])
    tau = control.pd_torque(qt, q, qd, 2000.0, 110.0, 150.0)
    assert np.all(np.isfinite(tau))
    # joint 0: 2000 (0 - 0.1) - 110 * 1 = -310 -> -150; 1, 2: no error term; 3: -400 -> -150
    np.testing.assert_allclose(tau, [-150.0, 0.0, 0.0, -150.0])


def test_jax_fallback_matches_numpy():
    import jax
    import jax.numpy as jnp

    step = jax.jit(control.control_step, static_argnums=(0, 4))

    def jstep(robot, p, st, s, dt):
        cast = lambda d: {k: jnp.asarray(v) for k, v in d.items()}  # noqa: E731
        t, new, obs, a = step(robot, cast(p), cast(st), cast(s), dt)
        return np.asarray(t), {k: np.asarray(v) for k, v in new.items()}, obs, a

    out_j = _run(jstep, RABBIT, "pitch", np.nan)
    _check_fallback(out_j, atol=1e-5)
    out_n = _run(control.control_step, RABBIT, "pitch", np.nan)
    for (tj, _, _), (tn, _, _) in zip(out_j, out_n, strict=True):
        np.testing.assert_allclose(tj, tn, atol=1e-4)
    tau = jax.jit(control.pd_torque)(
        jnp.zeros(4), jnp.array([0.1, jnp.nan, jnp.inf, 0.2]), jnp.array([1.0, 0, 0, jnp.nan]),
        2000.0, 110.0, 150.0,
    )  # fmt: skip
    assert bool(jnp.all(jnp.isfinite(tau)))


@has_cc
@pytest.mark.parametrize("name,key,value", [CASES[0], CASES[2], CASES[4], CASES[6]])
def test_c_fallback_matches_numpy(name, key, value):
    robot = ROBOTS[name]
    ctrl = codegen_c.build_for_robot(robot)
    out_c = _run(ctrl, robot, key, value)
    _check_fallback(out_c, atol=1e-12)
    out_n = _run(control.control_step, robot, key, value)
    for (tc, sc, _), (tn, sn, _) in zip(out_c, out_n, strict=True):
        np.testing.assert_allclose(tc, tn, atol=1e-12, rtol=0)
        for k in sn:
            np.testing.assert_allclose(
                np.asarray(sc[k], float), np.asarray(sn[k], float), atol=1e-12
            )
    # the C PD law never returns NaN either
    nu = len(robot.joint_names)
    q = np.full(nu, np.nan)
    assert np.all(np.isfinite(ctrl.pd_torque(np.zeros(nu), q, np.full(nu, np.inf))))
    out, _ = ctrl.step_outputs(
        policy.seed_params(robot),
        _setup(robot)[2],
        {**_setup(robot)[1], key: np.full(np.shape(_setup(robot)[1][key]), value)},
    )
    assert out["inputs_ok"][0] == 0


def test_batch_with_some_bad_rows():
    """A batch where some simulations read NaN: the good ones are untouched (bit for bit),
    the bad ones take the fallback (a state without good targets: damp)."""
    p, s, st, dt = _setup(DIGIT)
    n = 8
    sb = {k: np.broadcast_to(v, (n,) + v.shape).copy() for k, v in s.items()}
    stb = {k: np.broadcast_to(np.asarray(v), (n,) + np.shape(v)).copy() for k, v in st.items()}
    sb["pitch"][::2] = np.nan
    targets, new, _, _ = control.control_step(DIGIT, p, stb, sb, dt)
    good = np.arange(n) % 2 == 1
    clean = control._step(DIGIT, p, stb, {**sb, "pitch": np.where(good, sb["pitch"], 0.0)}, dt)
    np.testing.assert_array_equal(targets[good], clean[0][good])
    np.testing.assert_array_equal(targets[~good], sb["q"][~good])  # damp: measured angles
    np.testing.assert_array_equal(new["phase"][~good], stb["phase"][~good])
    assert np.all(new["phase"][good] > 0) and np.all(np.isfinite(targets))
    assert np.array_equal(new["fault_count"], np.where(good, 0.0, faults.HOLD_STEPS))
