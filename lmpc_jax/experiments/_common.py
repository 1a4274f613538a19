"""Helpers shared by the experiments' compute and presentation modules (no simulation)."""

from __future__ import annotations

import json
import os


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
