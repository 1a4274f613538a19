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


def _plane_z(pos, pitch, x):
    """Height of a support plane (point pos, pitch) above horizontal position x."""
    return pos[..., 2] + np.tan(pitch) * (x - pos[..., 0])


def test_sole_over_a_valley_rests_on_heel_and_toe():
    bp = terrain.breakpoints(terrain.parse_track("0:1,15:2"))
    h = 0.12
    x = np.asarray([0.95, 1.0, 1.08])
    pos, quat, pitch = terrain.support_plane(bp, x, h)
    for end in (x - h, x + h):  # heel and toe are on the track
        np.testing.assert_allclose(_plane_z(pos, pitch, end), terrain.height(bp, end), atol=1e-12)
    # centred on the kink: half the slope change, as a chord (not 7.5 deg exactly)
    assert math.degrees(pitch[1]) == pytest.approx(
        math.degrees(math.atan(0.5 * math.tan(math.radians(15)))), abs=1e-9
    )
    # the quaternion is the pitch's rotation about y
    np.testing.assert_allclose(-2 * np.arctan2(quat[:, 2], quat[:, 0]), pitch, atol=1e-12)


def test_sole_over_a_ridge_rests_on_the_ridge():
    bp = terrain.breakpoints(terrain.parse_track("0:1,-15:2"))
    h = 0.12
    x = np.linspace(0.9, 1.1, 9)
    pos, _, pitch = terrain.support_plane(bp, x, h)
    np.testing.assert_allclose(_plane_z(pos, pitch, 1.0), 0.0, atol=1e-12)  # on the ridge
    under = np.linspace(-h, h, 41)[:, None] + x[None, :]
    assert np.all(_plane_z(pos, pitch, under) >= terrain.height(bp, under) - 1e-12)


def test_support_plane_turns_continuously_over_a_kink():
    bp = terrain.breakpoints(terrain.parse_track("0:1,15:2,0:2,-15:2"))
    x = np.arange(0.7, 1.3, 0.001)
    _, _, pitch = terrain.support_plane(bp, x, 0.12)
    assert np.max(np.abs(np.diff(np.degrees(pitch)))) < 0.1  # slope_at jumps by 15 deg
    assert np.degrees(pitch[0]) == 0.0 and np.degrees(pitch[-1]) == pytest.approx(15.0)
    # away from kinks it is the segment's plane; for point feet exactly
    xs = np.asarray([-1.0, 0.5, 2.0, 3.5, 9.0])
    pos, quat, a = terrain.support_plane(bp, xs, 0.12)
    pos0, quat0 = terrain.patch_pose(bp, xs)
    np.testing.assert_allclose(pos, pos0, atol=1e-12)
    np.testing.assert_allclose(quat, quat0, atol=1e-12)
    np.testing.assert_allclose(a, terrain.slope_at(bp, xs), atol=1e-12)
    pos, quat, a = terrain.support_plane(bp, x, 0.0)
    pos0, quat0 = terrain.patch_pose(bp, x)
    np.testing.assert_array_equal(pos, pos0)
    np.testing.assert_array_equal(quat, quat0)
    np.testing.assert_array_equal(a, terrain.slope_at(bp, x))


def test_support_plane_batched_and_jax_agree():
    import jax.numpy as jnp

    tracks = [terrain.parse_track(s) for s in ("0:1,15:2", "0:1,-11:3,0:1", "0:4")]
    batch = terrain.stack_tracks(tracks)
    x = np.asarray([[0.93, 1.05], [1.02, 4.1], [0.0, 1.0]])  # (B, legs)
    pos, quat, pitch = terrain.support_plane(batch, x, 0.12)
    for i, t in enumerate(tracks):
        one = terrain.breakpoints(t, batch["x"].shape[-1] - 1)
        p1, q1, a1 = terrain.support_plane(one, x[i], 0.12)
        np.testing.assert_allclose(pos[i], p1, atol=1e-12)
        np.testing.assert_allclose(pitch[i], a1, atol=1e-12)
        jb = {k: jnp.asarray(v) for k, v in one.items()}
        pj, qj, aj = terrain.support_plane(jb, jnp.asarray(x[i]), 0.12)
        np.testing.assert_allclose(np.asarray(pj), p1, atol=1e-5)
        np.testing.assert_allclose(np.asarray(aj), a1, atol=1e-6)


def test_tread_pitch_reads_the_treads_across_a_riser_and_the_chord_elsewhere():
    """A sole across a stair edge perceives the treads' plane (0 on level stairs; the
    flight's slope on sloped treads), where support_plane's chord from the lower tread
    to the edge is tilted; on tracks without risers both are the same floats."""
    h = 0.12
    bp = terrain.breakpoints(terrain.parse_track("0:1,stairs:3:0.04:0.3,0:1,stairs:3:-0.04:0.3"))
    x = np.asarray([0.95, 1.0, 1.05, 1.3, 2.85, 3.0, 3.25])  # across risers, up and down
    _, _, chord = terrain.support_plane(bp, x, h)
    assert np.all(np.abs(np.degrees(chord)) > 4.0)  # up to atan(0.04 / 0.24) = 9.5 deg
    np.testing.assert_array_equal(terrain.tread_pitch(bp, x, h), 0.0)
    t5 = math.tan(math.radians(5))  # 5 deg treads with a 4 cm riser between them
    sloped = {
        "x": np.asarray([0.0, 1.0, 1.3, 1.3, 1.6]),
        "z": np.asarray([0.0, 0.0, 0.3 * t5, 0.3 * t5 + 0.04, 0.6 * t5 + 0.04]),
        "slope": np.radians([0.0, 5.0, 90.0, 5.0]),
    }
    a = terrain.tread_pitch(sloped, np.asarray([1.25, 1.3, 1.35]), 0.04)
    np.testing.assert_allclose(a, math.radians(5), atol=1e-12)
    for spec in ("0:1,15:2,0:2,-15:2", "0:1,10:0.25,-10:0.25,0:2", "rough:4:0.02:3"):
        bp = terrain.breakpoints(terrain.parse_track(spec))
        x = np.arange(-0.5, 5.0, 0.013)
        np.testing.assert_array_equal(
            terrain.tread_pitch(bp, x, h), terrain.support_plane(bp, x, h)[2]
        )
        np.testing.assert_array_equal(terrain.tread_pitch(bp, x, 0.0), terrain.slope_at(bp, x))


def test_kinks_are_the_breakpoints_where_the_slope_changes():
    bp = terrain.breakpoints(terrain.parse_track("0:1,15:2,15:1,0:2"), 6)
    k = terrain.kinks(bp)
    x = bp["x"]
    np.testing.assert_array_equal(np.isfinite(k), [False, True, False, True, False, False, False])
    np.testing.assert_array_equal(k[np.isfinite(k)], x[[1, 3]])


def test_ground_height_is_the_rolled_surface_at_y_and_the_fall_check_uses_it():
    """terrain.ground_height: exactly `height` on tracks without cross-slopes, and on a
    cross-slope the segment's plane at (x, y) (the plane of `patch_pose`, through its
    point at y = 0). The fall check and the reward take the hip height over that ground:
    a robot walking upright 1.3 m to the low side of a 10 deg cross-slope has not fallen
    (over the centreline's height it read 0.23 m too low, below Digit's 0.6 m band)."""
    import jax.numpy as jnp

    from lmpc_jax.reward import reward_and_done
    from lmpc_jax.robots.digit import DIGIT

    flat = terrain.breakpoints(terrain.parse_track("0:1,10:2,-5:2"))
    x = np.linspace(-1.0, 6.0, 29)
    y = np.linspace(-1.5, 1.5, 29)
    np.testing.assert_array_equal(terrain.ground_height(flat, x, y), terrain.height(flat, x))
    tr = terrain.breakpoints(terrain.parse_track("0:1,-8:20:10"))
    pos, quat = terrain.patch_pose(tr, np.array(5.0))
    w, qx, qy, qz = quat
    n = np.array([2 * (qx * qz + w * qy), 2 * (qy * qz - w * qx), 1 - 2 * (qx * qx + qy * qy)])
    for yy in (-1.3, 0.0, 0.7):
        z = terrain.ground_height(tr, np.array(5.0), np.array(yy))
        assert abs(np.dot(n, np.array([5.0, yy, float(z)]) - pos)) < 1e-12
    # an upright Digit at its hip height over the ground at y = -1.3: not fallen
    y_off = -1.3
    z_here = float(terrain.ground_height(tr, np.array(5.0), np.array(y_off)))
    z_line = float(terrain.height(tr, np.array(5.0)))
    assert z_line - z_here > 0.22  # the centreline is 0.23 m higher there
    keys = ("x", "y", "z", "roll", "pitch", "yaw", "vx")
    pose = dict.fromkeys(keys, 0.0) | {"x": 5.0, "y": y_off, "z": z_here + 0.9, "vx": 0.4}
    pose0 = pose | {"x": 4.996}
    for xp in (np, jnp):
        trk = {k: xp.asarray(v) for k, v in tr.items()}
        p0, p1 = ({k: xp.asarray(v) for k, v in p.items()} for p in (pose0, pose))
        _, done = reward_and_done(DIGIT, p0, p1, trk)
        assert not bool(done)
        _, done = reward_and_done(DIGIT, p0, p1 | {"z": xp.asarray(z_here + 0.5)}, trk)
        assert bool(done)  # 0.5 m over the ground there: below the band
