"""Default training configurations per robot (what `lmpc train ROBOT` starts from).

They live with the robot: `RobotSpec.experiments.train` (robots.base.ExperimentDefaults)
holds the overrides of `train.TrainConfig`'s defaults as plain values.
"""

from __future__ import annotations

import dataclasses


def with_overrides(cfg, overrides: dict):
    """`cfg` (a frozen dataclass) with the fields of `overrides` replaced; a dict value
    replaces fields of the nested dataclass in that field (recursively)."""
    changes = {}
    for name, value in overrides.items():
        if name not in {f.name for f in dataclasses.fields(cfg)}:
            raise ValueError(f"{type(cfg).__name__} has no field {name!r}")
        current = getattr(cfg, name)
        if isinstance(value, dict) and dataclasses.is_dataclass(current):
            value = with_overrides(current, value)
        changes[name] = value
    return dataclasses.replace(cfg, **changes)


def train_config(robot: str):
    """The TrainConfig of `lmpc train ROBOT`: TrainConfig's defaults for that robot, with
    the robot's overrides (RobotSpec.experiments.train)."""
    from lmpc_jax.robots import get_robot
    from lmpc_jax.train import TrainConfig

    spec = get_robot(robot)
    return with_overrides(TrainConfig(robot=spec.name), spec.experiments.train)
