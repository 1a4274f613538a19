"""Checkpoints of the ARS state with orbax's CheckpointManager (StandardSave/Restore).

Saved: policy params, observation statistics, optimizer state, PRNG key, iteration.
Orbax writes each step to a temporary directory and renames it when complete, so a run
killed mid-write leaves the previous step as the latest. On restore, every step is checked
against the expected state (array names and shapes: `CheckpointMismatchError` if it was
written for another robot or optimizer, never treated as damage); a damaged step
(unreadable metadata or arrays, non-finite values) is skipped in favour of the one before
it and, with `set_aside=True` (a training that resumes), renamed to
`<step>.damaged-<time>` so that the step can be written again. Orbax's long errors are
folded into one short line (`CheckpointError`).

Ctrl-C: while a step is written, Ctrl-C is held until the step is complete and raised
then (`_ctrl_c_after`); after a Ctrl-C that stops an orbax call all the same (one pressed
FORCE_AFTER_S after the first, for a write that hangs; one outside the main thread; any
while steps are read), the threads orbax started in the call are waited for, what they
log is not shown and a step's partial temporary folder is removed
(`_settled_on_interrupt`): no orbax traceback after the command's one line, no
`<step>.orbax-checkpoint-tmp` left. A SIGTERM under `safeio.terminate_as_interrupt` (that
of `lmpc train`) is a Ctrl-C here: held the same way, then raised as `safeio.Terminated`.
"""

from __future__ import annotations

import contextlib
import glob
import logging
import os
import shutil
import signal
import threading
import time

import jax
import numpy as np


class CheckpointError(RuntimeError):
    """A checkpoint could not be written or read (one short line)."""

    def __init__(self, msg: str, exit_code: int = 1):
        super().__init__(msg)
        self.exit_code = exit_code


class CheckpointMismatchError(ValueError):
    """A readable checkpoint whose arrays do not fit the expected state (another robot or
    optimizer): bad input, not damage."""


def _short(e: BaseException, limit: int = 160) -> str:
    text = " ".join(str(e).split())
    text = text or type(e).__name__
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _errno_of(e: BaseException):
    """The OSError errno anywhere in e's chain (orbax and tensorstore wrap them)."""
    seen = set()
    while e is not None and id(e) not in seen:
        seen.add(id(e))
        if isinstance(e, OSError) and e.errno is not None:
            return e.errno
        e = e.__cause__ or e.__context__
    return None


@contextlib.contextmanager
def _quiet_absl():
    """Orbax logs through absl what it then raises or works around (a missing metadata
    file, "Failed to json parse Metadata file" for an empty one): not for users, whose
    one line says what happened. Also keeps out of stderr the "Event loop is closed"
    tracebacks that orbax's late async callbacks leave after a failed read
    (`_drop_closed_loop_reports`)."""
    _drop_closed_loop_reports()
    logger = logging.getLogger("absl")
    level = logger.level
    logger.setLevel(logging.CRITICAL)
    try:
        yield
    finally:
        logger.setLevel(level)


def _drop_closed_loop_reports() -> None:
    """Install (once) a sys.unraisablehook that drops RuntimeError('Event loop is closed'),
    which orbax's asyncio callbacks raise after a failed read (e.g. a step whose array
    folder is gone) once their loop is closed: a traceback per array, long after the
    one-line message. Everything else goes to the hook that was there."""
    import sys

    previous = sys.unraisablehook
    if getattr(previous, "_lmpc_drops_closed_loop", False):
        return

    def hook(unraisable):
        e = unraisable.exc_value
        if isinstance(e, RuntimeError) and str(e) == "Event loop is closed":
            return
        previous(unraisable)

    hook._lmpc_drops_closed_loop = True
    sys.unraisablehook = hook


#: longest wait (s), after a Ctrl-C that stops an orbax call, for the threads it started
SETTLE_S = 10.0
#: a Ctrl-C this long (s) after the first one that a checkpoint write holds stops the
#: write at once (it seems to hang); those before it are held as the first one is
FORCE_AFTER_S = 5.0


def _orbax_threads(before) -> list:
    """The live threads of orbax that are not in `before` (a set of threads)."""
    return [
        t
        for t in threading.enumerate()
        if t not in before and type(t).__module__.split(".")[0] == "orbax"
    ]


class _DropThreads(logging.Filter):
    """Drops the log records of the given threads (orbax's, of an interrupted call)."""

    def __init__(self, threads):
        super().__init__()
        self.threads = frozenset(threads)

    def filter(self, record) -> bool:
        return threading.current_thread() not in self.threads


def _settle(before) -> bool:
    """After a Ctrl-C stopped an orbax call: wait (up to SETTLE_S s; another Ctrl-C ends
    the wait) for the threads that orbax started in it (those not in `before`), which
    would otherwise go on writing while the process ends and fail with a traceback of
    their own ("cannot schedule new futures after shutdown"); what those threads log from
    now on is not shown (the command's one line says what happened). Logs of any other
    thread are untouched. True when none of them is left."""
    threads = _orbax_threads(before)
    if not threads:
        return True
    logging.getLogger("absl").addFilter(_DropThreads(threads))
    deadline = time.monotonic() + SETTLE_S
    with contextlib.suppress(KeyboardInterrupt):
        for t in threads:
            t.join(max(0.0, deadline - time.monotonic()))
    return not any(t.is_alive() for t in threads)


def _remove_partial(directory: str, step: int) -> None:
    """Remove the temporary folders of an unfinished write of `step` in `directory`
    (orbax renames `<step>.orbax-checkpoint-tmp...` to `<step>` only when it is complete)."""
    pattern = os.path.join(glob.escape(os.path.abspath(directory)), f"{step}.orbax-checkpoint-tmp*")
    for path in glob.glob(pattern):
        if os.path.isdir(path) and not os.path.islink(path):
            shutil.rmtree(path, ignore_errors=True)


@contextlib.contextmanager
def _settled_on_interrupt(directory: str | None = None, step: int | None = None):
    """Around an orbax call: a KeyboardInterrupt out of it passes on once orbax's threads
    of the call are settled (`_settle`) and, given `step`, that step's partial temporary
    folder is removed (when no thread of orbax may still write into it)."""
    before = set(threading.enumerate())
    try:
        yield
    except KeyboardInterrupt:
        if _settle(before) and step is not None:
            _remove_partial(directory, step)
        raise


@contextlib.contextmanager
def _ctrl_c_after():
    """Inside, Ctrl-C is held and raised (KeyboardInterrupt) when the block ends: a step
    is written whole, not left half-written with orbax's threads still at work (a Ctrl-C
    landing in orbax's or tensorstore's machinery can even abort the process). One
    pressed FORCE_AFTER_S or more after the first raises at once: a write that hangs can
    still be stopped. Only in the main thread under Python's own Ctrl-C handler or
    `safeio.interrupts_after_imports`' (elsewhere nothing changes); a failure of the
    block passes unchanged.

    A SIGTERM under `safeio.terminate_as_interrupt` (lmpc train's, as a cluster scheduler
    sends before it kills a job) is held the same way and raised at the end as that
    block's `safeio.Terminated`; a SIGTERM with any other handler is left alone."""
    from lmpc_jax import safeio

    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = {}  # the handlers replaced: SIGINT's (Python's own or lmpc's), SIGTERM's (ours)
    if safeio.is_ctrl_c_handler(signal.getsignal(signal.SIGINT)):
        previous[signal.SIGINT] = signal.getsignal(signal.SIGINT)
    if safeio.is_terminate_handler(signal.getsignal(signal.SIGTERM)):
        previous[signal.SIGTERM] = signal.getsignal(signal.SIGTERM)
    if not previous:
        yield
        return
    first, held = [], []  # the time of the first signal; the signals held, in order

    def raise_for(signum, frame):
        if signum != signal.SIGTERM:
            raise KeyboardInterrupt
        # safeio.Terminated, or nothing for a SIGTERM more after the one it raised
        previous[signal.SIGTERM](signum, frame)

    def hold(signum, frame):
        if not first:
            first.append(time.monotonic())
        elif time.monotonic() - first[0] >= FORCE_AFTER_S:
            raise_for(signum, frame)
        held.append(signum)

    for signum in previous:
        signal.signal(signum, hold)
    try:
        yield
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)
    for signum in held:
        raise_for(signum, None)


def _manager(directory: str, max_to_keep: int = 3):
    import orbax.checkpoint as ocp

    os.makedirs(directory, exist_ok=True)
    extra = {}
    if jax.process_count() > 1:  # a distributed run: this process alone reads and writes
        me = jax.process_index()
        extra["multiprocessing_options"] = ocp.options.MultiprocessingOptions(
            primary_host=me, active_processes={me}
        )
    options = ocp.CheckpointManagerOptions(
        max_to_keep=max_to_keep, create=True, enable_async_checkpointing=False, **extra
    )
    return ocp.CheckpointManager(os.path.abspath(directory), options=options)


def _tree(state):
    return {
        "params": state.params,
        "obs_stats": state.obs_stats,
        "opt_state": state.opt_state,
        "key": state.key,
        "iteration": state.iteration,
    }


def save(directory: str, state, max_to_keep: int = 3) -> int:
    """Save `state` (an ARSState) as step state.iteration. Returns the step.

    Failures are one short CheckpointError line (exit code 3 for a full disk). A Ctrl-C
    (or lmpc train's SIGTERM, `safeio.terminate_as_interrupt`) is raised once the step
    is written (`_ctrl_c_after`); one that stops the write
    (FORCE_AFTER_S after the first) leaves the steps before it and no partial folder
    (`_settled_on_interrupt`)."""
    import orbax.checkpoint as ocp

    from lmpc_jax.safeio import ENVIRONMENT_ERRNOS, EXIT_ENVIRONMENT, os_error_message

    step = int(state.iteration)
    tree = jax.tree_util.tree_map(np.asarray, _tree(state))
    try:
        # (quiet: orbax logs what it works around in the older steps, e.g. a missing
        # metadata file of one, while it decides which to keep; a failure is raised below)
        with _settled_on_interrupt(directory, step), _ctrl_c_after(), _quiet_absl():
            mgr = _manager(directory, max_to_keep)
            try:
                mgr.save(step, args=ocp.args.StandardSave(tree), force=True)
                mgr.wait_until_finished()
            finally:
                mgr.close()
    except Exception as e:
        code = _errno_of(e)
        if code is not None:
            msg = os_error_message(OSError(code, os.strerror(code)), directory)
            exit_code = EXIT_ENVIRONMENT if code in ENVIRONMENT_ERRNOS else 2
            if code == 28 or "No space left" in str(e):
                exit_code = EXIT_ENVIRONMENT
        elif "No space left" in str(e):
            msg, exit_code = f"no space left on device writing {directory}", EXIT_ENVIRONMENT
        else:
            msg, exit_code = _short(e), 1
        raise CheckpointError(
            f"could not save checkpoint step {step} in {directory}: {msg}", exit_code
        ) from e
    return step


def steps(directory: str) -> list[int]:
    """The checkpoint steps in `directory`, oldest first (none if it does not exist)."""
    if not os.path.isdir(directory):
        return []
    with _settled_on_interrupt(), _quiet_absl():
        mgr = _manager(directory)
        try:
            return sorted(int(s) for s in mgr.all_steps())
        finally:
            mgr.close()


def latest_step(directory: str):
    found = steps(directory)
    return found[-1] if found else None


def _leaves(tree) -> dict[str, tuple]:
    """{'params.M': shape, ...} of a tree of arrays, ShapeDtypeStructs or orbax metadata."""
    out = {}

    def name(k):
        for attr in ("key", "name", "idx"):
            if hasattr(k, attr):
                return str(getattr(k, attr))
        return str(k)

    for path, leaf in jax.tree_util.tree_flatten_with_path(tree)[0]:
        out[".".join(name(k) for k in path)] = tuple(
            np.shape(leaf) if not hasattr(leaf, "shape") else leaf.shape
        )
    return out


def _stored_leaves(step_dir: str) -> dict[str, tuple]:
    """The array names and shapes a step holds, from its metadata (raises if unreadable)."""
    import orbax.checkpoint as ocp

    with _quiet_absl():
        md = ocp.StandardCheckpointer().metadata(os.path.join(step_dir, "default"))
    md = getattr(md, "item_metadata", md)
    md = getattr(md, "tree", md)
    if not isinstance(md, dict) or not md:
        raise ValueError("no array metadata")
    return _leaves(md)


def _mismatch(stored: dict, expected: dict) -> str | None:
    """Why the stored arrays do not fit the expected ones, or None."""
    missing = sorted(set(expected) - set(stored))
    extra = sorted(set(stored) - set(expected))
    if missing or extra:
        what = []
        if missing:
            what.append(f"lacks {', '.join(missing[:3])}")
        if extra:
            what.append(f"holds {', '.join(extra[:3])} not expected")
        return " and ".join(what) + " (written with another optimizer or robot?)"
    for k in sorted(expected, key=lambda k: not k.startswith("params.")):
        if tuple(stored[k]) != tuple(expected[k]):
            return f"{k!r} has shape {tuple(stored[k])}, expected {tuple(expected[k])}"
    return None


def set_aside(
    directory: str, step: int, log=print, why: str | None = None, using: int | None = None
) -> str | None:
    """Rename step `step` of `directory` to '<step>.damaged-<time>'; returns the new path.
    The one line logged says why (`why`) and which step is used instead (`using`)."""
    src = os.path.join(directory, str(step))
    if not os.path.isdir(src):
        return None
    dst = f"{src}.damaged-{time.strftime('%Y%m%d-%H%M%S')}"
    n = 1
    while os.path.exists(dst):
        dst = f"{src}.damaged-{time.strftime('%Y%m%d-%H%M%S')}-{n}"
        n += 1
    os.rename(src, dst)
    because = f" ({why})" if why else ""
    instead = f"; using step {using}" if using is not None else ""
    log(f"warning: set the damaged checkpoint step {step} aside as {dst}{because}{instead}")
    return dst


def restore(directory: str, template, log=print, set_aside_damaged: bool = False):
    """Restore the newest readable checkpoint into the structure of `template` (an ARSState
    of arrays or an abstract one, `ars.state_template`).

    Returns (state, step), or (None, None) if there is no checkpoint. Damaged steps are
    skipped with a one-line message in favour of an older readable one (and then renamed
    aside with `set_aside_damaged`); if none is readable, CheckpointError. A step that
    does not fit `template` raises CheckpointMismatchError. The one line per damaged step
    comes once the step used instead is known.
    """
    if not os.path.isdir(directory):
        return None, None
    abstract = jax.tree_util.tree_map(
        lambda x: jax.ShapeDtypeStruct(np.shape(x), x.dtype), _tree(template)
    )
    expected = _leaves(abstract)
    with _settled_on_interrupt(), _quiet_absl():
        restored, damaged = _newest_readable(directory, abstract, expected)
    if restored is None:
        if damaged:  # none readable: nothing is set aside (it may be our reader, not them)
            step, why = damaged[0]
            older = f"; {len(damaged) - 1} older step(s) damaged too" if len(damaged) > 1 else ""
            raise CheckpointError(
                f"no checkpoint in {directory} is readable (newest, step {step}: {why}{older}); "
                "move that folder away to start the run again from the seed",
                exit_code=2,
            )
        return None, None
    good = restored[1]  # said once it is known, so that no line promises a step that fails
    for step, why in damaged:
        if set_aside_damaged:  # the newer steps that could not be read: out of the way
            set_aside(directory, step, log, why=why, using=good)
        else:
            log(f"checkpoint step {step} in {directory} is damaged: {why}; using step {good}")
    return restored


def _newest_readable(directory, abstract, expected):
    """((state, step) of the newest readable step or None, [(step, why) of each newer
    damaged step]); CheckpointMismatchError for a step that does not fit."""
    import orbax.checkpoint as ocp

    from lmpc_jax.ars import ARSState

    mgr = _manager(directory)
    damaged = []
    try:
        for step in sorted(mgr.all_steps(), reverse=True):
            why = None
            try:
                stored = _stored_leaves(os.path.join(os.path.abspath(directory), str(step)))
            except Exception as e:  # unreadable metadata: a damaged step
                logging.debug("checkpoint %s metadata failed: %r", step, e)
                why = f"its metadata cannot be read ({type(e).__name__})"
            else:
                bad = _mismatch(stored, expected)
                if bad is not None:
                    raise CheckpointMismatchError(
                        f"checkpoint step {step} in {directory} does not fit this run: {bad}"
                    )
                try:
                    with _quiet_absl():
                        tree = mgr.restore(step, args=ocp.args.StandardRestore(abstract))
                except Exception as e:  # damaged or incomplete arrays
                    logging.debug("checkpoint %s failed: %r", step, e)
                    why = f"its arrays cannot be read ({type(e).__name__})"
                else:
                    bad = _mismatch(_leaves(tree), expected)
                    if bad is not None:
                        raise CheckpointMismatchError(
                            f"checkpoint step {step} in {directory} does not fit this run: {bad}"
                        )
                    leaves = jax.tree_util.tree_leaves(tree)
                    if not all(
                        np.all(np.isfinite(np.asarray(x)))
                        for x in leaves
                        if np.asarray(x).dtype.kind == "f"
                    ):
                        why = "it holds non-finite values"
            if why is not None:
                damaged.append((step, why))
                continue
            state = ARSState(
                params=tree["params"],
                obs_stats=tree["obs_stats"],
                opt_state=tree["opt_state"],
                key=tree["key"],
                iteration=tree["iteration"],
            )
            state = jax.tree_util.tree_map(jax.numpy.asarray, state)
            restored = state, step
            break
        else:
            restored = None
    finally:
        mgr.close()
    return restored, damaged
