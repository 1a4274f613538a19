import math

import numpy as np
import pytest

from lmpc_jax import gait


@pytest.mark.parametrize(
    "phase, x, z",
    [
        # x = l/2 cos(2 pi (1 - zeta)); z = -h in stance, -h + hsf sin(2 pi (1 - zeta)) in swing
        (0.0, 0.1, -0.7),  # touchdown, foot ahead
        (0.25, 0.0, -0.7),  # mid stance, under the hip
        (0.125, 0.1 * math.cos(2 * math.pi * 0.875), -0.7),
        (0.5, -0.1, -0.7),  # lift-off, foot behind
        (0.75, 0.0, -0.7 + 0.08),  # top of the swing
        (0.625, 0.1 * math.cos(2 * math.pi * 0.375), -0.7 + 0.08 * math.sin(2 * math.pi * 0.375)),
        (0.9, 0.1 * math.cos(2 * math.pi * 0.1), -0.7 + 0.08 * math.sin(2 * math.pi * 0.1)),
    ],
)
def test_ellipse_hand_computed(phase, x, z):
    gx, gz = gait.ellipse(np.asarray(phase), np.asarray(0.2), 0.7, 0.08)
    assert gx == pytest.approx(x, abs=1e-12)
    assert gz == pytest.approx(z, abs=1e-12)


def test_ellipse_values_at_quarter_phases():
    phases = np.array([0.0, 0.25, 0.5, 0.75])
    x, z = gait.ellipse(phases, np.asarray(0.3), 0.72, 0.1)
    np.testing.assert_allclose(x, [0.15, 0.0, -0.15, 0.0], atol=1e-12)
    np.testing.assert_allclose(z, [-0.72, -0.72, -0.72, -0.62], atol=1e-12)


def test_negative_step_length_walks_backwards():
    # stance moves the foot from front to back for l > 0, back to front for l < 0
    x0, _ = gait.ellipse(np.asarray(0.0), np.asarray(-0.2), 0.7, 0.08)
    x1, _ = gait.ellipse(np.asarray(0.49), np.asarray(-0.2), 0.7, 0.08)
    assert x0 < 0 < x1


def test_transform():
    xb, yb, zb = gait.transform(
        np.asarray(0.1),
        np.asarray(-0.7),
        steering=np.asarray(0.5),
        x_shift=0.02,
        y_shift=-0.01,
        z_shift=0.03,
    )
    assert xb == pytest.approx(0.02 + 0.1 * math.cos(0.5))
    assert yb == pytest.approx(-0.01 + 0.1 * math.sin(0.5))
    assert zb == pytest.approx(-0.67)


def test_legs_half_a_cycle_apart_and_touchdowns():
    ph = gait.leg_phases(np.asarray(0.8), 2)
    np.testing.assert_allclose(ph, [0.8, 0.3])
    # a control step of f dt = 0.02 that ended at phase 0.01: the first leg just touched down
    np.testing.assert_array_equal(gait.touchdowns(np.asarray(0.01), 2.0, 0.01), [True, False])
    np.testing.assert_array_equal(gait.touchdowns(np.asarray(0.51), 2.0, 0.01), [False, True])
    assert gait.advance(np.asarray(0.99), 2.0, 0.01) == pytest.approx(0.01)
