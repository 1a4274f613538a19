"""Array-API dispatch: the controller runs under `jax.numpy` (training) and `numpy` (robot).

No module of the controller imports JAX at import time; `namespace` picks `jax.numpy`
only when it is handed a JAX array (or tracer), so `lmpc_jax.deploy` stays numpy-only.
Handed a symbolic array (`lmpc_jax.codegen.symbolic`: the C generator tracing the
controller) it returns the symbolic namespace.
"""

from __future__ import annotations

import numpy as np


def namespace(*arrays):
    """Return `jax.numpy` if any argument is a JAX array or tracer, the symbolic
    namespace for a symbolic array, else `numpy`."""
    for a in arrays:
        t = type(a)
        if t in _NUMPY_TYPES:
            continue
        mod = t.__module__
        if mod.startswith("jax") or mod.startswith("jaxlib"):
            import jax.numpy as jnp

            return jnp
        if mod == "lmpc_jax.codegen.symbolic":
            from lmpc_jax.codegen.symbolic import XP

            return XP
    return np


_NUMPY_TYPES = frozenset(
    {np.ndarray, float, int, bool, np.float64, np.float32, np.int64, np.int32, np.bool_, type(None)}
)


def where(xp, cond, a, b):
    return xp.where(cond, a, b)
