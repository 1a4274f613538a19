"""Rabbit's remembered footholds (`RabbitController.foothold_memory`): the support-plane
estimate reads the chord from a landing foot to the other foot's foothold, carried along
by leg odometry, so that a landing after a flight phase or with the other foot's switch
open still updates it, and a contact in mid-swing is no landing. Off by default (every
walk bit for bit as before); numpy and JAX here, the generated C in
tests/test_codegen_c.py."""

import dataclasses
import math

import jax.numpy as jnp
import numpy as np
import pytest

from lmpc_jax import control, kinematics
from lmpc_jax.robots import get_robot
from lmpc_jax.robots.rabbit import SHIN, THIGH

RABBIT = get_robot("rabbit")


def _with(robot, **kw):
    return dataclasses.replace(robot, controller=dataclasses.replace(robot.controller, **kw))


FOOTHOLDS = _with(RABBIT, foothold_memory=1.0, support_filter=1.0)


def test_off_by_default_and_checked():
    c = RABBIT.controller
    assert c.foothold_memory == 0.0 and c.landing_window == 0.15
    st = control.initial_state(2, xp=np)
    assert not st["planted"].any() and (st["foothold_age"] == 1e9).all()
    assert st["foothold"].shape == (2, 2) and st["foot_motion"].shape == (2,)
    FOOTHOLDS.controller.check()
    with pytest.raises(ValueError, match="foothold_memory=1.0 replaces handover_update"):
        _with(FOOTHOLDS, handover_update=1.0).controller.check()
    with pytest.raises(ValueError, match="landing_window=0.6 is out of range"):
        _with(FOOTHOLDS, landing_window=0.6).controller.check()


def _sensors(xp, feet, contact):
    """Rabbit's sensors with the feet at `feet` ((x, z) per leg, hip frame, m), level."""
    fx, fz = np.array(feet, float).T
    hip, knee = kinematics.ik_2r(fx, fz, THIGH, SHIN)
    q = np.stack([hip[0], knee[0], hip[1], knee[1]])
    np.testing.assert_allclose(np.stack(kinematics.fk_2r(hip, knee, THIGH, SHIN), -1), feet)
    s = RABBIT.sensors(np.zeros(7), np.zeros(7), np.asarray(contact))
    return {**s, "q": xp.asarray(q), "contact": xp.asarray(contact)}


def _walk(robot, xp, steps):
    """perceive() over (leg 0's phase, feet, contact) steps; the estimates (rad)."""
    st = control.initial_state(2, xp=xp)
    out = []
    for phase, feet, contact in steps:
        st = {**st, "phase": xp.asarray(phase)}
        st, _ = control.perceive(robot, st, _sensors(xp, feet, contact), 0.01)
        out.append(float(st["support_pitch"]))
    return out, st


#: leg 0 planted and walked over (its foot 1 cm further back per step), then lifted: a
#: flight step (both switches open), then leg 1 lands 5 cm lower, 13 cm ahead of where
#: leg 0 stood (a steep decline)
FLIGHT = [
    (0.20, [(0.10, -0.70), (-0.05, -0.62)], [True, False]),
    (0.24, [(0.09, -0.70), (0.00, -0.64)], [True, False]),
    (0.52, [(0.10, -0.66), (0.12, -0.68)], [False, False]),
    (0.56, [(0.05, -0.65), (0.20, -0.75)], [False, True]),
]


@pytest.mark.parametrize("xp", [np, jnp], ids=["numpy", "jax"])
def test_a_landing_after_a_flight_reads_the_chord_to_the_carried_foothold(xp):
    """Leg 0's foothold is where it stood at its last planted step (0.09, -0.70), carried
    by the hip's last move seen by the planted foot (-0.01, 0) for the two steps since:
    (0.07, -0.70); leg 1's landing at (0.20, -0.75) gives atan(0.05 / -0.13). The paper's
    estimate (and the handover update) sees no double support and keeps 0."""
    got, st = _walk(FOOTHOLDS, xp, FLIGHT)
    want = math.atan(0.05 / -0.13)
    assert got[:3] == [0.0, 0.0, 0.0]
    assert got[3] == pytest.approx(want, abs=1e-5)  # (JAX: float32)
    np.testing.assert_allclose(np.asarray(st["foothold"])[0], [0.07, -0.70], atol=1e-5)
    np.testing.assert_array_equal(np.asarray(st["planted"]), [False, True])
    for old in (RABBIT, _with(RABBIT, handover_update=1.0)):
        assert _walk(old, xp, FLIGHT)[0] == [0.0] * 4


def test_a_contact_in_mid_swing_is_no_landing():
    """Leg 1's switch closes for one step at leg phase 0.74 (mid-swing: its foot 8 cm up):
    with the footholds that is no landing; at leg phase 0.9 (the last landing_window of
    its swing) or in stance it is one. The paper's estimate takes the mid-swing reading
    as double support and jumps to the chord through the lifted foot."""
    stance = (0.10, -0.70)

    def spurious(robot, phase):
        steps = [
            (0.20, [stance, (-0.10, -0.62)], [True, False]),
            (phase, [stance, (0.05, -0.62)], [True, True]),
        ]
        return _walk(robot, np, steps)[0][-1]

    assert spurious(FOOTHOLDS, 0.24) == 0.0  # leg 1 at 0.74: mid-swing
    jump = math.atan(-0.08 / 0.05)
    assert spurious(RABBIT, 0.24) == pytest.approx(max(jump, -RABBIT.controller.max_support_pitch))
    late = spurious(FOOTHOLDS, 0.40)  # leg 1 at 0.90: a landing
    assert late == pytest.approx(max(jump, -FOOTHOLDS.controller.max_support_pitch))


def test_double_support_reads_as_the_papers_estimate():
    """A landing while the other foot is planted: the chord through both feet now, as
    the paper's estimate at double support (the same number)."""
    steps = [
        (0.30, [(0.05, -0.70), (-0.10, -0.62)], [True, False]),
        (0.50, [(0.04, -0.70), (0.25, -0.66)], [True, True]),
    ]
    got = _walk(FOOTHOLDS, np, steps)[0][-1]
    assert got == pytest.approx(_walk(_with(RABBIT, support_filter=1.0), np, steps)[0][-1])
    assert got == pytest.approx(math.atan(-0.04 / -0.21))


def test_a_foothold_is_used_for_foothold_steps_after_its_foot_was_planted():
    """The same flight, the switches open for more steps before leg 1 lands: with leg 0
    last planted foothold_steps (8) steps before the landing its foothold is read, one
    step later it is not (odometry drifts; a switch open that long is not a flight)."""

    def landing_after(gap):
        open_step = (0.52, [(0.10, -0.66), (0.12, -0.68)], [False, False])
        steps = FLIGHT[:2] + [open_step] * gap + FLIGHT[3:]
        return _walk(FOOTHOLDS, np, steps)[0][-1]

    n = int(FOOTHOLDS.controller.foothold_steps)
    assert n == 8
    # leg 0 last planted at step 2; the landing is gap + 1 steps later
    assert landing_after(n - 1) == pytest.approx(math.atan(0.05 / (0.09 - 0.01 * n - 0.20)))
    assert landing_after(n) == 0.0


def test_with_the_landing_check_a_landing_needs_two_readings():
    """landing_check = 1 with the footholds: leg 1's switch closing at a landing phase is
    a landing only at its second reading down in a row (one wrong reading is none)."""
    checked = _with(FOOTHOLDS, landing_check=1.0)
    stance, swing = (0.10, -0.70), (0.05, -0.62)
    first = [(0.20, [stance, (-0.10, -0.62)], [True, False])]
    once = first + [(0.40, [stance, swing], [True, True])]
    twice = once + [(0.42, [stance, swing], [True, True])]
    assert _walk(checked, np, once)[0][-1] == 0.0
    assert _walk(_with(checked, landing_check=0.0), np, once)[0][-1] != 0.0
    want = max(math.atan(-0.08 / 0.05), -checked.controller.max_support_pitch)
    assert _walk(checked, np, twice)[0][-1] == pytest.approx(want)
