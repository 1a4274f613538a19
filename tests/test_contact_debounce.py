"""The contact debounce (`Controller.debounce_contacts`, constant contact_debounce): a
switch's change of reading is taken once it has held N control steps. Off by default
(every walk bit for bit as before); the same law in numpy and JAX (the generated C:
tests/test_codegen_c.py); Rabbit walks through wrong contact readings that topple it
without it."""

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
DIGIT = get_robot("digit")
SLOPES = load_policy(os.path.join(ROOT, "policies", "rabbit_slopes.json"))


def _with(robot, **kw):
    return dataclasses.replace(robot, controller=dataclasses.replace(robot.controller, **kw))


@pytest.mark.parametrize("robot", [RABBIT, DIGIT], ids=["rabbit", "digit"])
def test_off_by_default_and_checked(robot):
    assert robot.controller.contact_debounce == 0.0
    assert "contact_debounce" in robot.controller.constants()
    np.testing.assert_array_equal(control.initial_state(2, xp=np)["contact_count"], [0.0, 0.0])
    st = control.initial_state(2, xp=np)
    s = {"pitch": np.asarray(0.1), "contact": np.asarray([False, True])}
    for n in (0.0, 1.0):  # off: the readings as they are, the state untouched
        st2, s2 = _with(robot, contact_debounce=n).controller.debounce_contacts(st, s)
        assert st2 is st and s2 is s
    for bad in (1.5, -1.0, 11.0):
        with pytest.raises(ValueError, match=f"contact_debounce={bad!r} is out of range"):
            _with(robot, contact_debounce=bad).controller.check()
    _with(robot, contact_debounce=2.0).controller.check()


def _reference(raw, n):
    """The debounce written as a loop: the output changes to the raw reading once the
    raw reading has differed from it n steps in a row."""
    out, held, run = [], True, 0
    for r in raw:
        run = run + 1 if r != held else 0
        if run >= n:
            held, run = r, 0
        out.append(held)
    return out


@pytest.mark.parametrize("xp", [np, jnp], ids=["numpy", "jax"])
@pytest.mark.parametrize("n", [2, 3])
def test_the_law_on_random_switch_sequences(xp, n):
    """Two legs' random raw readings (runs of 1-4 steps): the controller's contact is the
    loop's, step for step; every reading shorter than n steps is dropped, every longer
    one is taken n - 1 steps late."""
    ctrl = _with(RABBIT, contact_debounce=float(n)).controller
    rng = np.random.default_rng(n)
    raw = np.repeat(rng.uniform(size=(60, 2)) < 0.5, rng.integers(1, 5, 60), axis=0)
    st = control.initial_state(2, xp=xp)
    got = []
    for r in raw:
        st, s = ctrl.debounce_contacts(st, {"pitch": xp.asarray(0.0), "contact": xp.asarray(r)})
        got.append(np.asarray(s["contact"]))
        st = {**st, "contact": s["contact"]}  # (what the step's support update keeps)
    got = np.array(got)
    for leg in range(2):
        np.testing.assert_array_equal(got[:, leg], _reference(raw[:, leg], n))
    assert (got != raw).any() and (got[:, 0] != got[0, 0]).any()  # both cases met


def test_a_single_wrong_reading_starts_no_support_update():
    """Rabbit in double support reads one spurious lift-off and landing of a foot (one
    step each): without the debounce that is a touchdown, the support-plane estimate
    jumps to the chord through the feet at that step; with 2 it is not seen."""
    q = np.asarray([0.35, -0.6, -0.25, -0.3])  # the feet at different heights

    def run(robot):
        st = control.initial_state(2, xp=np)
        for contact in ([True, True], [True, False], [True, True], [True, True]):
            s = robot.sensors(np.zeros(7), np.zeros(7), np.asarray(contact))
            s = {**s, "q": q}
            st, _ = control.perceive(robot, *robot.controller.debounce_contacts(st, s), 0.01)
        return float(st["support_pitch"])

    assert abs(run(RABBIT)) > 0.05
    assert run(_with(RABBIT, contact_debounce=2.0)) == 0.0


def _success(robot, error, n=16):
    spec = {"contact_error_prob": [error, error]}
    out = stats.evaluate_many(
        robot, SLOPES.params, n, 1001, 20.0, random_tracks="random:15:0.5:3", randomize=spec
    )
    return out["success_rate"]


def test_it_walks_through_wrong_contact_readings_that_topple_rabbit_without_it():
    """TUNE seed 1001, 16 episodes of 20 s on random slopes to 15 deg, each contact switch
    wrong at 5 % of the control steps: `rabbit_slopes` with the paper's support-plane
    estimate (its seventh revision: handover updates, no remembered footholds) falls in
    most episodes without the debounce, with 2 steps it walks nearly all."""
    shipped = robot_of(SLOPES)
    base = _with(shipped, contact_debounce=0.0, foothold_memory=0.0, handover_update=1.0)
    assert _success(base, 0.05) <= 0.5
    assert _success(_with(base, contact_debounce=2.0), 0.05) >= 0.85
