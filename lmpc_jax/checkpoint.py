"""Checkpoints of the ARS state with orbax's CheckpointManager (StandardSave/Restore).

Saved: policy params, observation statistics, optimizer state, PRNG key, iteration.
Orbax writes each step to a temporary directory and renames it when complete, so a run
killed mid-write leaves the previous step as the latest; a step whose files are damaged
is reported and skipped in favour of the one before it.
"""

from __future__ import annotations

import logging
import os

import jax
import numpy as np


def _manager(directory: str, max_to_keep: int = 3):
    import orbax.checkpoint as ocp

    os.makedirs(directory, exist_ok=True)
    options = ocp.CheckpointManagerOptions(
        max_to_keep=max_to_keep, create=True, enable_async_checkpointing=False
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
    """Save `state` (an ARSState) as step state.iteration. Returns the step."""
    import orbax.checkpoint as ocp

    step = int(state.iteration)
    mgr = _manager(directory, max_to_keep)
    tree = jax.tree_util.tree_map(np.asarray, _tree(state))
    mgr.save(step, args=ocp.args.StandardSave(tree), force=True)
    mgr.wait_until_finished()
    mgr.close()
    return step


def latest_step(directory: str):
    if not os.path.isdir(directory):
        return None
    mgr = _manager(directory)
    steps = sorted(mgr.all_steps())
    mgr.close()
    return steps[-1] if steps else None


def restore(directory: str, template, log=print):
    """Restore the newest readable checkpoint into the structure of `template` (an ARSState
    of arrays or an abstract one, `ars.state_template`).

    Returns (state, step), or (None, None) if there is no checkpoint. Damaged steps are
    skipped with a message.
    """
    import orbax.checkpoint as ocp

    from lmpc_jax.ars import ARSState

    if not os.path.isdir(directory):
        return None, None
    mgr = _manager(directory)
    steps = sorted(mgr.all_steps(), reverse=True)
    abstract = jax.tree_util.tree_map(
        lambda x: jax.ShapeDtypeStruct(np.shape(x), x.dtype), _tree(template)
    )
    try:
        for step in steps:
            try:
                tree = mgr.restore(step, args=ocp.args.StandardRestore(abstract))
            except Exception as e:  # damaged or incomplete step: fall back to the previous one
                logging.debug("checkpoint %s failed: %r", step, e)
                log(
                    f"checkpoint step {step} in {directory} is damaged ({type(e).__name__}); "
                    "using the previous one"
                )
                continue
            leaves = jax.tree_util.tree_leaves(tree)
            if not all(
                np.all(np.isfinite(np.asarray(x)))
                for x in leaves
                if np.asarray(x).dtype.kind == "f"
            ):
                log(
                    f"checkpoint step {step} in {directory} holds non-finite values; "
                    "using the previous one"
                )
                continue
            state = ARSState(
                params=tree["params"],
                obs_stats=tree["obs_stats"],
                opt_state=tree["opt_state"],
                key=tree["key"],
                iteration=tree["iteration"],
            )
            state = jax.tree_util.tree_map(jax.numpy.asarray, state)
            return state, step
    finally:
        mgr.close()
    return None, None
