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
    if robot == "digit":
        from lmpc_jax.tracks import TrackConfig

        return TrainConfig(
            robot="digit",
            iterations=30,
            run_dir="runs/digit",
            ars=ARSConfig(n_directions=8, tracks_per_direction=1, episode_seconds=7.0),
            tracks=TrackConfig(run_up_m=1.0, slope_length_m=(2.0, 3.0), start_range_m=(-0.5, 0.8)),
            warmup_rollouts=8,
        )
    raise ValueError(f"no default configuration for robot {robot!r}")
