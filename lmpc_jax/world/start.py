"""The start of an episode: standing at x = 0 on the track, phase 0, with small joint
offsets (uniform in +-JOINT_NOISE rad) that make episodes differ."""

from __future__ import annotations

import numpy as np

from lmpc_jax import terrain
from lmpc_jax._xp import namespace

#: initial joint offsets: uniform in +-JOINT_NOISE rad
JOINT_NOISE = 0.01


def initial_qpos(robot, track_bp, joint_noise, nq: int, nu: int):
    """Standing pose at x = 0 on the track plus the joint offsets: qpos (..., nq).

    track_bp: breakpoints (batched: (..., K+1)); joint_noise (..., nu) offsets of the
    actuated joints (the last nu entries of qpos)."""
    xp = namespace(track_bp["x"], joint_noise)
    x0 = xp.zeros_like(track_bp["x"][..., 0])
    z0 = terrain.height(track_bp, x0)
    s0 = terrain.slope_at(track_bp, x0)
    qpos = robot.initial_qpos(x0, z0, s0)
    pad = xp.zeros_like(qpos[..., : nq - nu])
    return qpos + xp.concatenate([pad, xp.asarray(joint_noise, dtype=qpos.dtype)], axis=-1)


def seeded_joint_noise(seed, nu: int):
    """Joint offsets (nu,) of a seeded evaluation (numpy's generator), zeros without a
    seed."""
    if seed is None:
        return np.zeros(nu)
    return np.random.default_rng(seed).uniform(-JOINT_NOISE, JOINT_NOISE, size=nu)


def sample_joint_noise(key, shape):
    """Joint offsets of training episodes, (*shape) uniform in +-JOINT_NOISE (jax)."""
    import jax

    return jax.random.uniform(key, shape, minval=-JOINT_NOISE, maxval=JOINT_NOISE)
