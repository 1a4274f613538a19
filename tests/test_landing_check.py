"""Rabbit's landing check (`RabbitController.landing_check`): a landing updates the
support-plane estimate only once the feet that landed still read down at the next control
step. Off by default (every walk bit for bit as before); the same in numpy and JAX (the
generated C: tests/test_codegen_c.py); it walks through wrong contact readings
(`world.randomize`'s contact_error_prob) that topple the paper's estimate."""

import dataclasses
import math
import os

import jax.numpy as jnp
import numpy as np
import pytest

from lmpc_jax import control, stats
from lmpc_jax.policy_file import load_policy, robot_of
from lmpc_jax.robots import get_robot
from lmpc_jax.robots.rabbit import feet_in_gravity_frame

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
RABBIT = get_robot("rabbit")
SLOPES = load_policy(os.path.join(ROOT, "policies", "rabbit_slopes.json"))
TOL = {"numpy": 1e-12, "jax.numpy": 1e-6}  # (jax: float32)


def _with(robot, **kw):
    return dataclasses.replace(robot, controller=dataclasses.replace(robot.controller, **kw))


def _sensors(contact, xp):
    # the front foot 0.2 m ahead and 4 cm higher than the back one: an incline
    return {
        "pitch": xp.asarray(0.0),
        "pitch_rate": xp.asarray(0.0),
        "q": xp.asarray([0.35, -0.3, -0.35, -0.6]),
        "contact": xp.asarray(contact),
    }


def test_off_by_default():
    assert RABBIT.controller.landing_check == 0.0
    st = control.initial_state(2, xp=np)
    assert st["support_next"] == 0.0 and not np.any(st["landing"])


@pytest.mark.parametrize("xp", [np, jnp], ids=["numpy", "jax"])
def test_a_landing_counts_at_the_next_step_and_a_one_step_closing_not_at_all(xp):
    on = _with(RABBIT, landing_check=1.0).controller
    off = RABBIT.controller
    land = _sensors([True, True], xp)
    x, z = (np.asarray(a) for a in feet_in_gravity_frame(land))
    reading = math.atan((z[0] - z[1]) / (x[0] - x[1]))
    assert abs(reading) > 0.05  # the test's pose reads a real slope
    st = {**control.initial_state(2, xp=xp), "contact": xp.asarray([True, False])}
    td = xp.asarray([False, False])
    # the paper's estimate takes the landing at once
    now = off.support_update(st, land, td)
    assert float(now["support_pitch"]) == pytest.approx(reading, abs=TOL[xp.__name__])
    # the check holds it for a step, with the kinematics of the landing
    first = on.support_update(st, land, td)
    assert float(first["support_pitch"]) == 0.0
    assert float(first["support_next"]) == pytest.approx(reading, abs=TOL[xp.__name__])
    assert np.asarray(first["landing"]).tolist() == [False, True]
    # still down at the next step (the legs moved on): confirmed, the landing's reading
    later = {**_sensors([True, True], xp), "q": xp.asarray([0.3, -0.35, -0.3, -0.65])}
    kept = on.support_update(first, later, td)
    assert float(kept["support_pitch"]) == pytest.approx(reading, abs=TOL[xp.__name__])
    assert not np.any(np.asarray(kept["landing"]))
    again = on.support_update(kept, later, td)["support_pitch"]
    assert float(again) == pytest.approx(reading, abs=TOL[xp.__name__])
    # in the air again at the next step (a spurious closing in swing): no landing
    air = on.support_update(first, _sensors([True, False], xp), td)
    assert float(air["support_pitch"]) == 0.0 and not np.any(np.asarray(air["landing"]))


def _success(robot, error_prob, n=16):
    spec = {"contact_error_prob": [error_prob, error_prob]}
    out = stats.evaluate_many(
        robot, SLOPES.params, n, 1001, 20.0, random_tracks="random:15:0.5:3", randomize=spec
    )
    return out["success_rate"]


def test_it_walks_through_wrong_contact_readings_that_topple_the_papers_estimate():
    """TUNE seed 1001, 16 episodes of 20 s on random slopes to 15 deg, each contact switch
    wrong at 5 % of the control steps: `rabbit_slopes`'s sixth revision (no check, no IMU
    filter, the paper's estimate with handover updates; the shipped eighth has the filter
    and the remembered footholds, not the check) falls in most episodes (a spurious
    closing in swing reads the swing foot's height as a slope), with the landing check it
    walks nearly all; without contact errors both walk every episode."""
    shipped = robot_of(SLOPES)
    assert shipped.controller.landing_check == 0.0  # an option (README: its cost in delays)
    base = _with(shipped, imu_filter=0.0, foothold_memory=0.0, handover_update=1.0)
    checked = _with(base, landing_check=1.0)
    assert _success(base, 0.0) == 1.0 and _success(checked, 0.0) == 1.0
    assert _success(base, 0.05) <= 0.5
    assert _success(checked, 0.05) >= 0.85
