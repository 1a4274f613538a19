import numpy as np

from lmpc_jax import kinematics


def test_ik_then_fk_returns_the_target():
    l1 = l2 = 0.4
    xs, zs = np.meshgrid(np.linspace(-0.35, 0.35, 29), np.linspace(-0.78, -0.3, 25))
    x, z = xs.ravel(), zs.ravel()
    reach = np.hypot(x, z) < l1 + l2 - 2e-3
    q1, q2 = kinematics.ik_2r(x[reach], z[reach], l1, l2)
    fx, fz = kinematics.fk_2r(q1, q2, l1, l2)
    np.testing.assert_allclose(fx, x[reach], atol=1e-9)
    np.testing.assert_allclose(fz, z[reach], atol=1e-9)
    assert np.all(q2 >= 0)  # knee flexes backwards


def test_fk_known_pose():
    # thigh straight down, shin swung back by 90 deg: foot 0.4 behind the knee
    x, z = kinematics.fk_2r(np.asarray(0.0), np.asarray(np.pi / 2), 0.4, 0.4)
    assert np.isclose(x, -0.4) and np.isclose(z, -0.4)


def test_unreachable_target_is_clamped_and_finite():
    q1, q2 = kinematics.ik_2r(np.asarray([0.0, 2.0, 0.0]), np.asarray([-2.0, 0.0, 0.0]), 0.4, 0.4)
    assert np.all(np.isfinite(q1)) and np.all(np.isfinite(q2))
    fx, fz = kinematics.fk_2r(q1[0], q2[0], 0.4, 0.4)
    assert np.isclose(fx, 0.0, atol=1e-9) and np.isclose(fz, -0.799, atol=1e-6)


def test_rotate_pitch_inverse():
    x, z = kinematics.rotate_pitch(np.asarray(0.1), np.asarray(-0.7), np.asarray(0.3))
    bx, bz = kinematics.rotate_pitch(x, z, np.asarray(-0.3))
    assert np.isclose(bx, 0.1) and np.isclose(bz, -0.7)
