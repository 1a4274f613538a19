"""Robot descriptions: a robot is data (model file, joint map, kinematics, gait, seed gains)."""

from __future__ import annotations

ROBOTS = ("rabbit", "digit")


class UnknownRobotError(ValueError):
    pass


def get_robot(name: str):
    """The RobotSpec named `name` (one of ROBOTS)."""
    if name == "rabbit":
        from lmpc_jax.robots.rabbit import RABBIT

        return RABBIT
    if name == "digit":
        from lmpc_jax.robots.digit import DIGIT

        return DIGIT
    raise UnknownRobotError(f"unknown robot {name!r}; choose one of: {', '.join(ROBOTS)}")
