"""The fall check (the paper's termination, Sec. IV-B), array API: the torso tilts past
the limits, or the hip leaves the height band above the terrain under it."""

from __future__ import annotations

from lmpc_jax._xp import namespace


def fallen(robot, pose, ground_z):
    """bool (...): the robot has fallen (pose: robot.torso_pose; ground_z: the terrain's
    height under the hip, m)."""
    xp = namespace(pose["x"])
    term = robot.termination
    h = pose["z"] - ground_z
    return (
        (xp.abs(pose["pitch"]) > term.max_abs_pitch)
        | (xp.abs(pose["roll"]) > term.max_abs_roll)
        | (h < term.min_height)
        | (h > term.max_height)
    )
