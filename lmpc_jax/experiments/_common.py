"""Helpers shared by the experiments' compute and presentation modules (no simulation)."""

from __future__ import annotations

import json
import os


def check_results_prefix(out, what: str = "--out") -> None:
    """ValueError (one line) unless `out` (None: the experiment's default) can prefix an
    experiment's result files (OUT.json, OUT.md, OUT.png): not empty, not a folder or a
    path ending in a separator, not under a file. Checked before any walk, so a long run
    is not lost at its end; creates nothing."""
    if out is None:
        return
    raw = str(out)
    if not raw.strip():
        raise ValueError(f"{what} is empty; give a path prefix (e.g. results/my_run)")
    seps = tuple(c for c in (os.sep, os.altsep) if c)
    if raw.endswith(seps) or os.path.isdir(raw):
        raise ValueError(
            f"{what} {raw!r} is a folder; give a path prefix in it (e.g. "
            f"{os.path.join(raw, 'my_run')}): the results are PREFIX.json, .md and .png"
        )
    parent = os.path.dirname(os.path.abspath(raw))
    while not os.path.exists(parent):
        parent = os.path.dirname(parent)
    if not os.path.isdir(parent):
        raise ValueError(f"{what} {raw!r}: {parent!r} is a file, not a folder")


def write_json(path: str, doc, indent: int = 2) -> None:
    """`doc` as JSON at `path`, written atomically (readers never see a part)."""
    from lmpc_jax.safeio import atomic_write

    atomic_write(path, json.dumps(doc, indent=indent), fsync=False)


def write_text(path: str, text: str) -> None:
    """`text` at `path`, written atomically."""
    from lmpc_jax.safeio import atomic_write

    atomic_write(path, text, fsync=False)


def read_json(path: str):
    """The JSON document at `path`, or None when there is no such file."""
    if not os.path.exists(path):
        return None
    with open(path) as f:
        return json.load(f)


def is_planar(robot) -> bool:
    """True for a robot without roll (a planar biped: pushes along x only, no roll plots)."""
    return "roll" not in " ".join(robot.obs_names)


def load_policy_or_seed(robot_name: str, path: str | None = None):
    """(robot, params, label): the policy file, policies/<robot>_slopes.json by default (the
    shipped one outside the source tree), or the robot's seed when no path is given and no
    such file exists. The robot carries
    the file's controller constants (`policy_file.robot_of`)."""
    from lmpc_jax import policy
    from lmpc_jax.policy_file import load_policy, resolve_policy_path, robot_of
    from lmpc_jax.robots import get_robot

    robot = get_robot(robot_name)
    if path is None:  # outside the source tree: the shipped file
        default = resolve_policy_path(os.path.join("policies", f"{robot.name}_slopes.json"))
        if not os.path.exists(default):
            return robot, policy.seed_params(robot), "seed (no trained policy file)"
        path = default
    pol = load_policy(path)
    if pol.robot != robot.name:
        raise ValueError(f"policy {path!r} is for robot {pol.robot!r}, not {robot.name!r}")
    return robot_of(pol), pol.params, path
