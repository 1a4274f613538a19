import os

import jax
import numpy as np
import pytest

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


# --- Ctrl-C while a step is written -------------------------------------------------------
# A fresh Python saves step 0, then step 1 with a Ctrl-C (a real SIGINT to itself) sent
# from orbax's own worker thread just before it renames the first of step 1's temporary
# folders: the moment a Ctrl-C used to stop the write half-way (the step lost, its
# `1.orbax-checkpoint-tmp` left) and leave orbax's threads writing while the process
# ended (their tracebacks after the one line). argv: folder, how many Ctrl-Cs, and the
# seconds after which a Ctrl-C more stops the write (checkpoint.FORCE_AFTER_S).
_CTRL_C_MID_WRITE = r"""
import os, signal, sys, threading, time
import jax
from lmpc_jax import ars, checkpoint, policy
from lmpc_jax.robots import get_robot

directory, presses, force_after = sys.argv[1], int(sys.argv[2]), float(sys.argv[3])
checkpoint.FORCE_AFTER_S = force_after
st = ars.init_state(policy.seed_params(get_robot("rabbit")), jax.random.PRNGKey(0), 0.03)
checkpoint.save(directory, st)
real_rename, sent = os.rename, []

def rename(src, dst, *args, **kwargs):
    if not sent and threading.current_thread() is not threading.main_thread():
        sent.append(True)
        for _ in range(presses):
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(0.2)  # the main thread has it by now
        time.sleep(0.3)
    return real_rename(src, dst, *args, **kwargs)

os.rename = rename
try:
    checkpoint.save(directory, st.replace(iteration=st.iteration + 1))
except KeyboardInterrupt:
    print("interrupted", file=sys.stderr)
    sys.exit(130)
print("not interrupted", file=sys.stderr)
"""


def _ctrl_c_mid_write(directory, presses, force_after=5.0):
    import subprocess
    import sys

    r = subprocess.run(
        [sys.executable, "-c", _CTRL_C_MID_WRITE, str(directory), str(presses), str(force_after)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.stderr == "interrupted\n", r.stderr[-3000:]  # no orbax traceback after it
    assert r.returncode == 130
    return sorted(os.listdir(directory))


def test_a_ctrl_c_while_a_step_is_written_waits_for_the_step(tmp_path):
    """The Ctrl-C is raised once step 1 is complete: step 1 is kept (and restores), no
    partial folder is left, nothing follows the one line."""
    assert _ctrl_c_mid_write(tmp_path, presses=1) == ["0", "1"]
    restored, step = checkpoint.restore(str(tmp_path), _state(0))
    assert step == 1 and int(restored.iteration) == 1


def test_a_ctrl_c_that_stops_a_write_leaves_the_steps_before_it_and_no_tmp_folder(tmp_path):
    """A second Ctrl-C FORCE_AFTER_S after the first (here 0.1 s: a write that seems to
    hang) stops the write at once: orbax's threads are waited for, step 1's partial
    folder is removed, step 0 is kept, and nothing follows the one line."""
    assert _ctrl_c_mid_write(tmp_path, presses=2, force_after=0.1) == ["0"]
    restored, step = checkpoint.restore(str(tmp_path), _state(0))
    assert step == 0
    checkpoint.save(str(tmp_path), _state(1))  # and step 1 can be written again
    assert checkpoint.steps(str(tmp_path)) == [0, 1]


def test_ctrl_c_is_held_only_in_the_main_thread_under_pythons_handler():
    import signal
    import threading

    import pytest

    # held, then raised at the end of the block
    with pytest.raises(KeyboardInterrupt), checkpoint._ctrl_c_after():
        signal.getsignal(signal.SIGINT)(signal.SIGINT, None)  # a Ctrl-C lands
        done = True
    assert done and signal.getsignal(signal.SIGINT) is signal.default_int_handler
    with pytest.raises(ValueError), checkpoint._ctrl_c_after():  # a failure passes unchanged
        raise ValueError("x")
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
    seen = []

    def elsewhere():
        with checkpoint._ctrl_c_after():
            seen.append(signal.getsignal(signal.SIGINT))

    t = threading.Thread(target=elsewhere)
    t.start()
    t.join()
    assert seen == [signal.default_int_handler]  # (another thread changes nothing)


# A fresh Python where a Ctrl-C lands in a garbage-collector callback (JAX installs one):
# Python reports it as "Exception ignored in ..." with a traceback and goes on, as if the
# Ctrl-C had not been pressed (a training ran to its end that way).
_CTRL_C_IN_GC_CALLBACK = r"""
import gc, sys, time
from lmpc_jax import safeio

safeio.keep_interrupts()
landed = []

def callback(phase, info):
    if not landed:
        landed.append(True)
        raise KeyboardInterrupt  # where a Ctrl-C lands during a collection

gc.callbacks.append(callback)
try:
    gc.collect()
    for _ in range(500):
        time.sleep(0.01)
except KeyboardInterrupt:
    print("interrupted", file=sys.stderr)
    sys.exit(130)
print("the Ctrl-C was lost", file=sys.stderr)
"""


def test_a_ctrl_c_in_a_gc_callback_is_not_lost():
    import subprocess
    import sys

    r = subprocess.run(
        [sys.executable, "-c", _CTRL_C_IN_GC_CALLBACK], capture_output=True, text=True, timeout=60
    )
    assert (r.returncode, r.stderr) == (130, "interrupted\n"), r.stderr[-3000:]


# A Ctrl-C landing in JAX's gc callback while a C extension initialises (ml_dtypes', as
# jax is imported): Python runs nothing but gc callbacks there, so the interrupt raised again
# landed in one more, and again; the hook that started a thread for each was hit by one
# while it waited for that thread to start, and the Ctrl-C was lost (the command went on)
_CTRL_C_IN_GC_CALLBACKS_MANY_TIMES = """
import sys, threading, time
from lmpc_jax import safeio

safeio.keep_interrupts()
hook = sys.unraisablehook
threads = threading.active_count()

class Landing:
    exc_type, exc_value, exc_traceback, err_msg, object = KeyboardInterrupt, None, None, None, None

try:
    for _ in range(200):  # the interrupt lands in gc callbacks 200 times in a row
        landing = Landing()
        landing.exc_value = KeyboardInterrupt()
        hook(landing)
    assert threading.active_count() == threads, "the hook started a thread"
    for _ in range(500):
        time.sleep(0.01)
except KeyboardInterrupt:
    print("interrupted", file=sys.stderr)
    sys.exit(130)
print("the Ctrl-C was lost", file=sys.stderr)
"""


def test_a_ctrl_c_landing_in_gc_callbacks_again_and_again_is_not_lost():
    """The hook only flags the interrupt (it starts no thread and waits for nothing: an
    interrupt raised again while it waited was lost); it comes back in the main thread."""
    import subprocess
    import sys

    r = subprocess.run(
        [sys.executable, "-c", _CTRL_C_IN_GC_CALLBACKS_MANY_TIMES],
        capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert (r.returncode, r.stderr) == (130, "interrupted\n"), r.stderr[-3000:]


# `lmpc train` in a fresh Python, with the Ctrl-C of _CTRL_C_MID_WRITE landing while its
# first checkpoint (step 2) is written; the rest of argv is `lmpc`'s.
_TRAIN_CTRL_C_MID_WRITE = r"""
import os, signal, sys, threading, time
from lmpc_jax import cli

real_rename, sent = os.rename, []

def rename(src, dst, *args, **kwargs):
    if not sent and threading.current_thread() is not threading.main_thread():
        if ".orbax-checkpoint-tmp" in str(src):
            sent.append(True)
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(0.5)
    return real_rename(src, dst, *args, **kwargs)

os.rename = rename
sys.exit(cli.main(sys.argv[1:]))
"""

TINY_TRAIN = [
    "--iterations", "4", "--checkpoint-every", "2", "--ars.n-directions", "2",
    "--ars.tracks-per-direction", "1", "--ars.episode-seconds", "0.4",
    "--warmup-rollouts", "2", "--no-progress", "--validation-episodes", "0",
]  # fmt: skip


@pytest.mark.parametrize("sig", ["SIGINT", "SIGTERM"])
def test_lmpc_train_interrupted_while_checkpointing_is_one_line_and_keeps_the_step(tmp_path, sig):
    """Ctrl-C (SIGINT) or SIGTERM (a scheduler's stop) while a checkpoint is written: one
    line, exit 130, the step being written kept whole (the run resumes from it: `lmpc
    train --resume` restores the newest readable step), no partial folder, no lock left
    (SIGTERM used to end it on the spot: exit 143, the lock and possibly
    `2.orbax-checkpoint-tmp` left)."""
    import subprocess
    import sys

    from lmpc_jax.iteration import seed_state_template

    run = tmp_path / "run"
    argv = ["train", "rabbit", "--run-dir", str(run), *TINY_TRAIN]
    script = _TRAIN_CTRL_C_MID_WRITE.replace("signal.SIGINT", f"signal.{sig}")
    r = subprocess.run(
        [sys.executable, "-c", script, *argv], capture_output=True, text=True, timeout=300
    )
    assert r.stderr == "lmpc train: interrupted\n", r.stderr[-3000:]
    assert r.returncode == 130
    assert sorted(os.listdir(run / "checkpoints")) == ["2"]
    assert not (run / ".lock").exists() and not (run / "policy.json").exists()
    restored, step = checkpoint.restore(str(run / "checkpoints"), seed_state_template(ROBOT))
    assert step == 2 and int(restored.iteration) == 2


def test_a_sigterm_of_terminate_as_interrupt_is_held_as_a_ctrl_c_is():
    """Under safeio.terminate_as_interrupt (lmpc train's), a SIGTERM while a step is
    written waits for the block and is raised then as safeio.Terminated; the SIGTERM
    handler is back afterwards. A SIGTERM handler of someone else's is left alone."""
    import signal

    import pytest

    from lmpc_jax import safeio

    outer = signal.signal(signal.SIGTERM, signal.SIG_DFL)
    try:
        with safeio.terminate_as_interrupt():
            ours = signal.getsignal(signal.SIGTERM)
            assert safeio.is_terminate_handler(ours)
            done = False
            with pytest.raises(safeio.Terminated), checkpoint._ctrl_c_after():
                signal.getsignal(signal.SIGTERM)(signal.SIGTERM, None)  # a SIGTERM lands
                done = True
            assert done and signal.getsignal(signal.SIGTERM) is ours
            # a SIGTERM more while the interrupted command cleans up is ignored, held or not
            with checkpoint._ctrl_c_after():
                signal.getsignal(signal.SIGTERM)(signal.SIGTERM, None)
        assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL

        def theirs(signum, frame):
            pass

        signal.signal(signal.SIGTERM, theirs)
        with checkpoint._ctrl_c_after():
            assert signal.getsignal(signal.SIGTERM) is theirs
        assert signal.getsignal(signal.SIGTERM) is theirs
    finally:
        signal.signal(signal.SIGTERM, outer)
