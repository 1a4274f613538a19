"""Default training configurations per robot (what `lmpc train ROBOT` starts from)."""

from __future__ import annotations

from lmpc_jax.ars import ARSConfig
from lmpc_jax.train import TrainConfig


def train_config(robot: str) -> TrainConfig:
    if robot == "rabbit":
        return TrainConfig(
            robot="rabbit",
            iterations=40,
            run_dir="runs/rabbit",
            ars=ARSConfig(n_directions=16, tracks_per_direction=2, episode_seconds=10.0),
        )
    raise ValueError(f"no default configuration for robot {robot!r}")
