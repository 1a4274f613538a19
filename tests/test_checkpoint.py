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


def test_restore_checks_array_shapes_against_the_robot(tmp_path):
    """A Rabbit checkpoint restored for Digit (or with another optimizer) is refused at
    once, naming the array, instead of failing later in export."""
    import pytest

    from lmpc_jax.train import seed_state_template

    checkpoint.save(str(tmp_path), _state(2))
    with pytest.raises(checkpoint.CheckpointMismatchError, match=r"'params.M' has shape \(3, 3\)"):
        checkpoint.restore(str(tmp_path), seed_state_template(get_robot("digit")))
    with pytest.raises(checkpoint.CheckpointMismatchError, match="optimizer"):
        checkpoint.restore(str(tmp_path), seed_state_template(ROBOT, "adam"))
    assert os.listdir(tmp_path) == ["2"]  # nothing set aside: the checkpoint is fine


def test_damaged_newest_step_is_set_aside_and_can_be_written_again(tmp_path):
    a, b = _state(2), _state(5)
    checkpoint.save(str(tmp_path), a)
    checkpoint.save(str(tmp_path), b)
    with open(tmp_path / "5" / "default" / "_METADATA", "r+b") as f:
        f.truncate(10)  # the reproduction
    messages = []
    restored, step = checkpoint.restore(
        str(tmp_path), _state(0), log=messages.append, set_aside_damaged=True
    )
    assert step == 2
    _equal(restored, a)
    aside = [d for d in os.listdir(tmp_path) if d.startswith("5.damaged-")]
    assert len(aside) == 1 and any(aside[0] in m for m in messages)
    assert checkpoint.steps(str(tmp_path)) == [2]
    checkpoint.save(str(tmp_path), b)  # no "Checkpoint for step 5 already exists"
    assert checkpoint.steps(str(tmp_path)) == [2, 5]


def test_no_readable_checkpoint_is_one_short_line_and_nothing_is_renamed(tmp_path):
    import pytest

    checkpoint.save(str(tmp_path), _state(2))
    with open(tmp_path / "2" / "default" / "_METADATA", "r+b") as f:
        f.truncate(10)
    with pytest.raises(checkpoint.CheckpointError) as e:
        checkpoint.restore(str(tmp_path), _state(0), log=lambda m: None, set_aside_damaged=True)
    msg = str(e.value)
    assert "\n" not in msg and len(msg) < 300 and "step 2" in msg
    assert os.listdir(tmp_path) == ["2"]


def test_save_errors_are_one_short_line(tmp_path):
    import pytest

    (tmp_path / "file").write_text("x")
    with pytest.raises(checkpoint.CheckpointError) as e:
        checkpoint.save(str(tmp_path / "file" / "ck"), _state(1))
    assert "\n" not in str(e.value) and len(str(e.value)) < 300


def test_a_step_without_its_metadata_file_resumes_without_orbax_log_lines(tmp_path, caplog):
    """orbax works around a step whose _CHECKPOINT_METADATA is gone, and logs a warning
    through absl while restoring or saving next to it: not for users (a resumed run
    printed a stray 'WARNING:absl:Metadata file does not exist' line)."""
    import logging

    checkpoint.save(str(tmp_path), _state(1))
    checkpoint.save(str(tmp_path), _state(2))
    os.remove(tmp_path / "2" / "_CHECKPOINT_METADATA")
    with caplog.at_level(logging.DEBUG, logger="absl"):
        restored, step = checkpoint.restore(str(tmp_path), _state(0))
        checkpoint.save(str(tmp_path), _state(3))
    assert step == 2
    _equal(restored, _state(2))
    assert checkpoint.steps(str(tmp_path)) == [1, 2, 3]
    assert not [r for r in caplog.records if r.name == "absl" and r.levelno >= logging.WARNING]
