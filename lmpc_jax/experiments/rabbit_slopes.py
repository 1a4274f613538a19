"""Train Rabbit on inclines and declines from the seed, export, and check the result.

    python -m experiments.rabbit_slopes [--iterations 150 --run-dir runs/rabbit_slopes ...]

Trains with ARS from the seed policy (eqs. 1 and 4) on tracks of +-7, 11 and 13 deg with
plateaus, checkpoints as it goes (`--resume` continues), exports the final policy to
`--export` (default policies/rabbit_nominal.json) and prints its walk on the acceptance
tracks in the CPU runtime.
"""

from __future__ import annotations

import dataclasses
import json
import sys

from lmpc_jax.ars import ARSConfig
from lmpc_jax.experiments._common import check_trains
from lmpc_jax.train import TrainConfig


@dataclasses.dataclass(frozen=True)
class RabbitSlopes:
    """Configuration of the Rabbit slope experiment."""

    train: TrainConfig = TrainConfig(
        robot="rabbit",
        iterations=150,
        run_dir="runs/rabbit_slopes",
        export="policies/rabbit_nominal.json",
        ars=ARSConfig(n_directions=16, tracks_per_direction=2, episode_seconds=10.0),
    )
    check_seconds: float = 20.0
    """length of each acceptance walk (s)"""
    check: bool = True
    """walk the exported policy on the acceptance tracks after training"""

    def validate(self):
        self.train.validate()
        check_trains(self.train, "rabbit")
        from lmpc_jax.evaluate import check_seconds

        check_seconds(self.check_seconds, "--check-seconds")


def acceptance_tracks(slopes=(7, 11, 13)):
    """Incline-plateau-decline and decline-first tracks of the paper's training slopes."""
    from lmpc_jax.experiments.acceptance import tracks_for

    return tracks_for(slopes)


def run(cfg: RabbitSlopes):
    from lmpc_jax.evaluate import evaluate
    from lmpc_jax.policy_file import load_policy, robot_of
    from lmpc_jax.train import train

    _, path = train(cfg.train)
    print(f"exported {path}")
    if not cfg.check:
        return []
    pol = load_policy(path)
    robot = robot_of(pol)
    rows = []
    for spec in acceptance_tracks():
        r = evaluate(robot, pol.params, spec, cfg.check_seconds, "mujoco")
        rows.append({"track": spec, **r})
        print(json.dumps(rows[-1]))
    return rows


def main(argv=None):
    from lmpc_jax import config_cli

    return config_cli.run_main(RabbitSlopes, run, argv, prog="python -m experiments.rabbit_slopes")


if __name__ == "__main__":
    sys.exit(main())
