"""brax's `Env` interface over the lmpc environment, so brax's trainers (ARS, PPO) run on it.

`reset(rng)` samples a training track and start position; `step(state, action)` is one
control step. brax's policies start at zero output, so by default the action is a
residual on the seed policy, in the robot's action units:
a = seed(obs) + action_scale * u, with u brax's action. Set `residual=False` for raw
actions (step length, shifts, ...).
"""

from __future__ import annotations

from lmpc_jax._mjx import mjx  # noqa: F401  # isort: skip  (first: silences MJX's prints)

import jax
import jax.numpy as jnp
from brax.envs.base import Env, State

from lmpc_jax import policy, tracks
from lmpc_jax.env import LmpcEnv


class BraxEnv(Env):
    """A robot walking the training tracks, as a brax environment."""

    def __init__(
        self, robot, track_config: tracks.TrackConfig | None = None, residual: bool = True
    ):
        self.inner = LmpcEnv.create(robot)
        self.robot = robot
        self.track_config = track_config or tracks.TrackConfig()
        self.pool = {k: jnp.asarray(v) for k, v in tracks.track_pool(self.track_config).items()}
        self.residual = residual
        self.seed_params = jax.tree_util.tree_map(
            lambda x: jnp.asarray(x, jnp.float32), policy.seed_params(robot)
        )

    def reset(self, rng: jax.Array) -> State:
        k_track, k_noise = jax.random.split(rng)
        trk = tracks.sample_tracks(k_track, self.pool, (), self.track_config.start_range_m)
        return self.inner.reset(k_noise, trk)

    def step(self, state: State, action: jax.Array) -> State:
        if self.residual:
            a = policy.act(self.seed_params, state.obs)
            action = a + jnp.asarray(self.robot.action_scale, jnp.float32) * action
        return self.inner.step(state, action)

    @property
    def observation_size(self) -> int:
        return self.robot.n_obs

    @property
    def action_size(self) -> int:
        return self.robot.n_act

    @property
    def backend(self) -> str:
        return "mjx"
