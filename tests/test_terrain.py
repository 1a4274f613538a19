import math

import numpy as np
import pytest

from lmpc_jax import terrain


def test_parse_and_heights():
    t = terrain.parse_track("0:2,13:4,0:3,-13:4,0:3")
    bp = terrain.breakpoints(t)
    top = 4 * math.sin(math.radians(13))
    assert terrain.height(bp, np.asarray(-5.0)) == pytest.approx(0.0)
    assert terrain.height(bp, np.asarray(1.0)) == pytest.approx(0.0)
    x_mid = 2 + 2 * math.cos(math.radians(13))
    assert terrain.height(bp, np.asarray(x_mid)) == pytest.approx(top / 2)
    assert terrain.slope_at(bp, np.asarray(x_mid)) == pytest.approx(math.radians(13))
    assert terrain.height(bp, np.asarray(100.0)) == pytest.approx(0.0, abs=1e-12)
    assert terrain.slope_at(bp, np.asarray(100.0)) == 0.0


def test_padding_keeps_the_track():
    t = terrain.parse_track("0:1,7:2")
    a, b = terrain.breakpoints(t), terrain.breakpoints(t, 5)
    xs = np.linspace(-1, 6, 50)
    np.testing.assert_allclose(terrain.height(a, xs), terrain.height(b, xs))
    np.testing.assert_allclose(terrain.slope_at(a, xs), terrain.slope_at(b, xs))


@pytest.mark.parametrize(
    "spec", ["", "0:2,", "abc", "0:2,13", "0:-1", "90:2", "nan:2", "0:inf", "1e9:1"]
)
def test_bad_specs(spec):
    with pytest.raises(terrain.TrackSpecError):
        terrain.parse_track(spec)


def test_patch_plane_contains_the_track():
    t = terrain.parse_track("0:1,-11:3,0:2")
    bp = terrain.breakpoints(t)
    x = np.asarray([0.5, 2.0, 4.5])
    pos, quat = terrain.patch_pose(bp, x)
    np.testing.assert_allclose(pos[:, 2], terrain.height(bp, x))
    # the plane's normal (rotated z) is perpendicular to the segment direction
    a = -2 * np.arctan2(quat[:, 2], quat[:, 0])  # rotation about y
    np.testing.assert_allclose(a, terrain.slope_at(bp, x), atol=1e-12)


def test_segment_planes_are_the_patch_planes():
    t = terrain.parse_track("0:1,-11:3,0:2,15:2")
    bp = terrain.breakpoints(t, 6)
    x = np.linspace(-2.0, 12.0, 57)
    pos, quat = terrain.patch_pose(bp, x)
    tp, tq = terrain.segment_planes(bp)
    i = terrain.segment_index(bp, x)
    np.testing.assert_allclose(tq[i], quat, atol=1e-12)
    # same plane: the patch point lies on the table's plane (normal = rotated z)
    a = terrain.slope_at(bp, x)
    normal = np.stack([-np.sin(a), np.zeros_like(a), np.cos(a)], -1)
    np.testing.assert_allclose(np.sum((pos - tp[i]) * normal, -1), 0.0, atol=1e-12)
