"""Robot descriptions: a robot is data (model file, joint map, kinematics, gait, controller
constants, seed gains).

Adding a robot: a MuJoCo model in mjcf/, a description module defining a `RobotSpec`
(see `base`), and one entry in REGISTRY (name -> "module:ATTR", imported on first use).
"""

from __future__ import annotations

from lmpc_jax.robots.base import load_attr

#: robot name -> "module:ATTR" of its RobotSpec
REGISTRY = {
    "rabbit": "lmpc_jax.robots.rabbit:RABBIT",
    "digit": "lmpc_jax.robots.digit:DIGIT",
}
ROBOTS = tuple(REGISTRY)


class UnknownRobotError(ValueError):
    pass


def get_robot(name: str):
    """The RobotSpec named `name` (one of ROBOTS)."""
    try:
        target = REGISTRY[name]
    except (KeyError, TypeError):
        raise UnknownRobotError(
            f"unknown robot {name!r}; choose one of: {', '.join(ROBOTS)}"
        ) from None
    return load_attr(target)
