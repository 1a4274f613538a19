"""Counter-based random numbers, array API: the same noise in numpy and JAX.

The sensor noise of an episode is a function of (episode seed, control step, channel):
no generator state to carry, identical in MuJoCo C (numpy) and MJX (jax.numpy), and shared
by the +/- rollouts of an ARS direction (they share the seed). The hash is MurmurHash3's
32-bit finaliser over the mixed counters (uint32 arithmetic, wrapping)."""

from __future__ import annotations

import math

from lmpc_jax._xp import namespace


def _fmix(h, xp):
    h = h ^ (h >> xp.uint32(16))
    h = h * xp.uint32(0x85EBCA6B)
    h = h ^ (h >> xp.uint32(13))
    h = h * xp.uint32(0xC2B2AE35)
    return h ^ (h >> xp.uint32(16))


def uniform(seed, step, n: int, xp=None):
    """(..., n) uniform in (0, 1): seed (...) uint32, step: int (the control step)."""
    xp = namespace(seed) if xp is None else xp
    seed = xp.asarray(seed, dtype=xp.uint32)
    k = xp.asarray(step).astype(xp.uint32)
    j = xp.arange(n, dtype=xp.uint32)
    h = _fmix(k * xp.uint32(0x9E3779B9) + j, xp)
    h = _fmix(seed[..., None] ^ h, xp)
    return ((h >> xp.uint32(8)).astype(xp.float32) + 0.5) * (1.0 / 16777216.0)


def normal(seed, step, n: int, xp=None):
    """(..., n) standard normal (Box-Muller over `uniform`)."""
    xp = namespace(seed) if xp is None else xp
    u = uniform(seed, step, 2 * n, xp)
    u1, u2 = u[..., :n], u[..., n:]
    return xp.sqrt(-2.0 * xp.log(u1)) * xp.cos((2.0 * math.pi) * u2)
