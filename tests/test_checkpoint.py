import os

import jax
import numpy as np

from lmpc_jax import ars, checkpoint, policy
from lmpc_jax.robots import get_robot

ROBOT = get_robot("rabbit")


def _state(seed):
    st = ars.init_state(policy.seed_params(ROBOT), jax.random.PRNGKey(seed), 0.03)
    M = st.params["M"] + jax.random.normal(jax.random.PRNGKey(seed + 1), st.params["M"].shape)
    return st.replace(params={**st.params, "M": M}, iteration=st.iteration + seed)


def _equal(a, b):
    la, lb = jax.tree_util.tree_leaves(a), jax.tree_util.tree_leaves(b)
    assert len(la) == len(lb)
    for x, y in zip(la, lb, strict=True):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))


def test_save_restore_round_trip(tmp_path):
    st = _state(3)
    checkpoint.save(str(tmp_path), st)
    restored, step = checkpoint.restore(str(tmp_path), _state(0))
    assert step == 3
    _equal(restored, st)


def test_damaged_latest_checkpoint_falls_back(tmp_path):
    a, b = _state(2), _state(5)
    checkpoint.save(str(tmp_path), a)
    checkpoint.save(str(tmp_path), b)
    # cut every file of the newest step short, as a crash during a copy would
    for root, _, files in os.walk(tmp_path / "5"):
        for f in files:
            with open(os.path.join(root, f), "r+b") as fh:
                fh.truncate(max(0, os.path.getsize(os.path.join(root, f)) // 3))
    messages = []
    restored, step = checkpoint.restore(str(tmp_path), _state(0), log=messages.append)
    assert step == 2
    _equal(restored, a)
    assert any("damaged" in m or "non-finite" in m for m in messages)
