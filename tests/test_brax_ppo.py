"""brax's PPO trainer on our brax `Env` (lmpc_jax.brax_env.BraxEnv), a few steps.

brax 0.14.2 (the newest today) calls jax.device_put_replicated, which jax 0.10 removed
(google/brax#671): with jax >= 0.10 PPO stops at its first step. The test is an expected
failure there (not hidden: it runs, and passes again once brax or jax changes); jax 0.9.2
is reported to work with brax 0.14. brax's ARS does work (tests/test_backends.py).
"""

import jax
import numpy as np
import pytest

JAX_VERSION = tuple(int(p) for p in jax.__version__.split(".")[:2])


@pytest.mark.xfail(
    JAX_VERSION >= (0, 10),
    reason="brax PPO uses jax.device_put_replicated, removed in jax 0.10 (google/brax#671)",
    raises=AttributeError,
    strict=False,
)
@pytest.mark.slow  # 16-35 s (the default suite's budget); .ci/run runs it
def test_brax_ppo_trains_a_few_steps_on_our_env():
    from brax.training.agents.ppo import train as ppo

    from lmpc_jax.brax_env import BraxEnv
    from lmpc_jax.robots import get_robot

    env = BraxEnv(get_robot("rabbit"))
    _, _, metrics = ppo.train(
        env,
        num_timesteps=64,
        episode_length=8,
        num_envs=4,
        batch_size=4,
        num_minibatches=1,
        unroll_length=4,
        num_updates_per_batch=1,
        num_evals=2,
        num_eval_envs=2,
    )
    assert np.isfinite(float(metrics["eval/episode_reward"]))
