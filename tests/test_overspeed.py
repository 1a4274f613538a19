"""Rabbit's overspeed step (`RabbitController.overspeed_step`): a fast kinematic speed
estimate (state `speed_fast`) and a step length that grows with the speed above a
threshold. Off by default (every walk bit for bit as before); the same in numpy and JAX
(the generated C: tests/test_codegen_c.py); it recovers forward pushes on inclines."""

import dataclasses
import os

import jax.numpy as jnp
import numpy as np

from lmpc_jax import control, terrain
from lmpc_jax.episode.cpu import Episodes
from lmpc_jax.policy_file import load_policy, robot_of
from lmpc_jax.robots import get_robot
from lmpc_jax.world.pushes import Push, push_rows

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
RABBIT = get_robot("rabbit")
SLOPES = load_policy(os.path.join(ROOT, "policies", "rabbit_slopes.json"))


def _with(robot, **kw):
    return dataclasses.replace(robot, controller=dataclasses.replace(robot.controller, **kw))


def _sensors(xp=np):
    q = xp.asarray([0.3, -0.5, -0.2, -0.4])
    return {
        "pitch": xp.asarray(0.05),
        "pitch_rate": xp.asarray(0.1),
        "q": q,
        "contact": xp.asarray([True, False]),
    }


def test_off_by_default_and_its_state_is_zero():
    assert RABBIT.controller.overspeed_step == 0.0
    assert control.initial_state(2, xp=np)["speed_fast"] == 0.0
    assert not RABBIT.controller.calibrates  # no calibration hook runs without it


def test_the_step_grows_by_the_gain_times_the_excess_speed_in_numpy_and_jax():
    k, thr = 0.15, 0.9
    on = _with(RABBIT, overspeed_step=k, overspeed_threshold=thr).controller
    off = RABBIT.controller
    action = np.asarray([0.2, 0.01, -0.005])
    for xp in (np, jnp):
        s = _sensors(xp)
        for speed, extra in ((0.5, 0.0), (thr, 0.0), (1.4, k * 0.5)):
            st = {**control.initial_state(2, xp=xp), "speed_fast": xp.asarray(speed)}
            st["support_pitch"] = xp.asarray(0.1)
            got = on.joint_targets(xp.asarray(action), xp.asarray(0.7), {**s, "ctrl": st})
            a = action + np.asarray([extra, 0.0, 0.0])
            want = off.joint_targets(xp.asarray(a), xp.asarray(0.7), {**s, "ctrl": st})
            np.testing.assert_allclose(np.asarray(got), np.asarray(want), atol=1e-12, rtol=0)
            if extra:  # the change is real: a longer step moves the hips
                plain = off.joint_targets(xp.asarray(action), xp.asarray(0.7), {**s, "ctrl": st})
                assert np.max(np.abs(np.asarray(got) - np.asarray(plain))) > 1e-3


def _walk(robot, track, push=None, seconds=12.0):
    eps = Episodes(robot)
    bp = terrain.breakpoints(terrain.parse_track(track))
    worlds = {"track": {k: v[None] for k, v in bp.items()}, "joint_noise": np.zeros((1, eps.nu))}
    if push is not None:
        worlds["pushes"] = push_rows((push,))[None]
    params = {k: np.asarray(v)[None] for k, v in SLOPES.params.items()}
    rec = []

    def on_step(k, r):
        rec.append((r["t"], float(r["ctrl"]["speed_fast"][0]), float(r["pose"]["vx"][0])))

    out = eps.run(params, worlds, int(round(seconds / eps.dt)), on_step=on_step)
    return out, np.asarray(rec)


def test_the_fast_estimate_follows_the_walking_speed():
    """On flat ground the fast estimate (encoders and IMU only) averages, over a second of
    walking, to the simulator's speed within 0.08 m/s, and follows a push within 0.2 s."""
    # the estimate, not acting on it (threshold 5 m/s)
    robot = _with(robot_of(SLOPES), overspeed_step=0.15, overspeed_threshold=5.0)
    out, rec = _walk(robot, "0:30", Push(t=6.0, fx=80.0, dur=0.2), seconds=8.0)
    assert not out["fell"][0]
    t, est, vx = rec.T
    calm = (t > 4.0) & (t < 5.0)
    assert vx[calm].mean() > 0.3  # it walks
    assert abs(est[calm].mean() - vx[calm].mean()) < 0.08  # (it reads about 0.04 low)
    after = (t > 6.2) & (t < 6.4)
    assert est[after].mean() > est[calm].mean() + 0.2  # the push is seen at once
