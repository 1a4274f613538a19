"""The throughput benchmark's physics-only ceiling is the physics of a walk."""

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
from throughput import WalkReplay  # noqa: E402

from lmpc_jax.robots import get_robot  # noqa: E402


@pytest.mark.parametrize("name", ["rabbit", "digit"])
def test_the_ceiling_replays_the_walk_and_the_robot_stays_up(name):
    robot = get_robot(name)
    replay = WalkReplay(robot, 4, 1.0)  # (raises unless the replay ends in the walk's state)
    assert replay.rate() > 0
    assert replay.calls == (1 if name == "rabbit" else 100)
    np.testing.assert_allclose(replay.batch.qpos, replay.end, rtol=0, atol=1e-9)
    # on its feet at the end: the old ceiling's Rabbit (constant controls) fell through
    # the ground within about 0.6 s
    z = 1 if name == "rabbit" else 2  # the torso's height in qpos (Rabbit: root_z slide)
    start_z = replay.start[:, 1 + z]  # (the state row: time, then qpos)
    end_z = replay.batch.qpos[:, z]
    assert np.all(end_z > 0.9 * start_z)
