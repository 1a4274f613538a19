"""Rabbit's IMU filter (`RabbitController.imu_filter`): a complementary filter of the IMU
pitch with the gyro's rate, before every use of the pitch. Off by default (every walk bit
for bit as before); the same in numpy and JAX (the generated C: tests/test_codegen_c.py);
it walks through IMU angle noise that topples the unfiltered controller."""

import dataclasses
import os

import jax.numpy as jnp
import numpy as np
import pytest

from lmpc_jax import control, stats
from lmpc_jax.policy_file import load_policy, robot_of
from lmpc_jax.robots import get_robot

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
RABBIT = get_robot("rabbit")
SLOPES = load_policy(os.path.join(ROOT, "policies", "rabbit_slopes.json"))
DT = 0.01


def _with(robot, **kw):
    return dataclasses.replace(robot, controller=dataclasses.replace(robot.controller, **kw))


def test_off_by_default():
    assert RABBIT.controller.imu_filter == 0.0  # (rabbit_slopes's seventh revision: 0.9)
    assert robot_of(SLOPES).controller.imu_filter == 0.9
    assert control.initial_state(2, xp=np)["pitch_filtered"] == 0.0
    assert _with(RABBIT, imu_filter=0.9).controller.calibrates
    with pytest.raises(ValueError, match="imu_filter=1.0 is out of range"):
        _with(RABBIT, imu_filter=1.0).controller.check()


@pytest.mark.parametrize("xp", [np, jnp], ids=["numpy", "jax"])
def test_the_filter_is_the_complementary_law_and_cuts_the_angle_noise(xp):
    """The first reading as it is, then a (last + rate dt) + (1 - a) reading, rate the
    trapezoid of the gyro's last two samples; on a torso pitching at a varying rate, read
    with 2 deg of white noise on the angle and a clean rate, the filtered pitch errs by
    under a third of the noise (sqrt((1 - a) / (1 + a)) = 0.23 of it in theory) and
    without a bias (its mean within 0.3 deg: 2.5 standard errors of a mean of 350 steps
    correlated over about 10)."""
    a = 0.9
    ctrl = _with(RABBIT, imu_filter=a).controller
    rng = np.random.default_rng(4)
    rate, noise = 0.2, np.radians(2.0)
    st = control.initial_state(2, xp=xp)
    q = xp.asarray([0.3, -0.5, -0.2, -0.4])
    errs, last, rate_last = [], None, None
    for k in range(400):
        t = k * DT  # pitch 0.05 + 0.2 t + 0.3 sin(2 t) (rad), its rate exact
        true = 0.05 + rate * t + 0.3 * np.sin(2.0 * t)
        rate_k = rate + 0.6 * np.cos(2.0 * t)
        reading = true + noise * rng.normal()
        s = {
            "pitch": xp.asarray(reading),
            "pitch_rate": xp.asarray(rate_k),
            "q": q,
            "contact": xp.asarray([True, True]),
        }
        st, out = ctrl.calibrate(st, s, DT)
        got = float(out["pitch"])
        mean_rate = None if k == 0 else 0.5 * (rate_last + rate_k)
        want = reading if k == 0 else a * (last + mean_rate * DT) + (1 - a) * reading
        assert got == pytest.approx(want, abs=1e-6)
        assert float(st["pitch_filtered"]) == pytest.approx(got, abs=1e-12)
        assert float(st["pitch_rate_last"]) == pytest.approx(rate_k, abs=1e-6)
        last, rate_last = got, rate_k
        errs.append(got - true)
    errs = np.array(errs[50:])
    assert np.std(errs) < noise / 3 and abs(np.mean(errs)) < np.radians(0.3)


def test_the_trapezoid_follows_a_rate_jump_that_the_last_sample_alone_overshoots():
    """Clean readings of a torso whose pitch rate jumps from 0 to 1 rad/s halfway through
    a control step (an impact): the trapezoid of the gyro's two samples, 0.5 rad/s over
    the step, propagates the pitch exactly; the last sample alone (1 rad/s over the
    whole step) would overshoot by a x dt / 2 (0.26 deg at a = 0.9, dt = 10 ms)."""
    a = 0.9
    ctrl = _with(RABBIT, imu_filter=a).controller
    st = control.initial_state(2, xp=np)
    q = np.asarray([0.3, -0.5, -0.2, -0.4])

    def step(st, pitch, rate):
        s = {"pitch": np.asarray(pitch), "pitch_rate": np.asarray(rate), "q": q}
        return ctrl.calibrate(st, {**s, "contact": np.asarray([True, True])}, DT)

    st, _ = step(st, 0.1, 0.0)
    true = 0.1 + 0.5 * DT  # rate 0 for half the step, then 1 rad/s
    st, out = step(st, true, 1.0)
    assert float(out["pitch"]) == pytest.approx(true, abs=1e-12)
    last_sample_only = a * (0.1 + 1.0 * DT) + (1 - a) * true
    assert last_sample_only - true == pytest.approx(a * DT / 2, rel=1e-9)


def _success(robot, noise_deg, n=16):
    spec = {"imu_noise_deg": [0.0, noise_deg]}
    out = stats.evaluate_many(
        robot, SLOPES.params, n, 1001, 20.0, random_tracks="random:15:0.5:3", randomize=spec
    )
    return out["success_rate"]


def test_it_walks_through_imu_angle_noise_that_topples_the_unfiltered_controller():
    """TUNE seed 1001, 16 episodes of 20 s on random slopes to 15 deg, IMU angle noise of up
    to 4 deg (std, drawn per episode): `rabbit_slopes`'s sixth revision (no filter) falls
    in most episodes, with the filter (a = 0.9), the shipped seventh revision, it walks
    nearly all; without noise both walk every episode."""
    shipped = robot_of(SLOPES)
    base = _with(shipped, imu_filter=0.0)
    assert _with(base, imu_filter=0.9).controller == shipped.controller
    assert _success(base, 0.0) == 1.0 and _success(shipped, 0.0) == 1.0
    assert _success(base, 4.0) <= 0.5
    assert _success(shipped, 4.0) >= 0.85
