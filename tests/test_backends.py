import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from lmpc_jax import ars, policy, tracks
from lmpc_jax.env import LmpcEnv
from lmpc_jax.robots import get_robot
from lmpc_jax.rollout import resolve_backend
from lmpc_jax.rollout.cpu import CpuRollouts

ROBOT = get_robot("rabbit")


@pytest.fixture(scope="module")
def batch():
    pool = tracks.track_pool(tracks.TrackConfig())
    n = 4
    trk = tracks.sample_tracks(jax.random.PRNGKey(0), pool, (n,), (-1.0, 1.0))
    noise = jax.random.uniform(jax.random.PRNGKey(1), (n, 4), minval=-0.01, maxval=0.01)
    p = jax.tree_util.tree_map(jnp.asarray, policy.seed_params(ROBOT))
    pb = {k: jnp.broadcast_to(v, (n,) + v.shape) for k, v in p.items()}
    pb["M"] = pb["M"] + 0.05 * jax.random.normal(jax.random.PRNGKey(2), pb["M"].shape)
    return pb, trk, noise


def test_cpu_and_mjx_rollouts_agree(batch):
    pb, trk, noise = batch
    env = LmpcEnv.create(ROBOT)
    j = jax.jit(lambda a, b, c: ars.batched_rollouts(env, a, b, c, 300))(pb, trk, noise)
    c = CpuRollouts(ROBOT).run(*jax.device_get((pb, trk, noise)), 300)
    np.testing.assert_array_equal(np.asarray(j["fell"]), c["fell"])
    np.testing.assert_allclose(np.asarray(j["distance"]), c["distance"], rtol=0.03, atol=0.02)
    np.testing.assert_allclose(np.asarray(j["ret"]), c["ret"], rtol=0.03)
    np.testing.assert_array_equal(np.asarray(j["steps"]), c["steps"])


def test_cpu_backend_iteration_updates_m():
    from lmpc_jax.train import TrainConfig, make_iteration, seed_state

    cfg = TrainConfig(
        ars=ars.ARSConfig(n_directions=2, tracks_per_direction=1, episode_seconds=1.0),
        warmup_rollouts=2,
    )
    env = LmpcEnv.create(ROBOT)
    pool = tracks.track_pool(cfg.tracks)
    floor = jnp.asarray(ROBOT.obs_std_floor, jnp.float32)
    state = seed_state(env, ROBOT, cfg, pool, jax.random.PRNGKey(0), "mujoco")
    step = make_iteration(env, cfg, pool, floor, "mujoco")
    new, m = step(state, ars.ARSHyper.create())
    assert int(new.iteration) == 1
    assert not np.allclose(np.asarray(new.params["M"]), np.asarray(state.params["M"]))
    assert all(np.isfinite(float(v)) for v in m.values())


def test_auto_backend_on_cpu_is_mujoco():
    assert resolve_backend("auto") == "mujoco"
    assert resolve_backend("mjx") == "mjx"
    with pytest.raises(ValueError, match="gpu"):
        resolve_backend("gpu")


def test_brax_ars_runs_on_our_environment():
    from brax.training.agents.ars import train as brax_ars

    from lmpc_jax.brax_env import BraxEnv

    env = BraxEnv(ROBOT)
    _, params, metrics = brax_ars.train(
        env,
        num_timesteps=2 * 2 * 2 * 10,
        episode_length=10,
        number_of_directions=2,
        top_directions=1,
        num_eval_envs=2,
        num_evals=2,
    )
    assert np.isfinite(float(metrics["eval/episode_reward"]))
    assert float(metrics["eval/episode_distance"]) > 0.0


def test_sharded_iteration_matches_one_device(tmp_path):
    # two forced CPU devices in a subprocess (XLA flags must be set before jax starts)
    import subprocess
    import sys

    code = functools.reduce(
        lambda a, b: a + "\n" + b,
        [
            "import os",
            "os.environ['XLA_FLAGS'] = '--xla_force_host_platform_device_count=2'",
            "import jax, jax.numpy as jnp, numpy as np, functools",
            "from lmpc_jax import ars, policy, tracks",
            "from lmpc_jax.env import LmpcEnv",
            "from lmpc_jax.robots import get_robot",
            "assert jax.device_count() == 2",
            "r = get_robot('rabbit'); env = LmpcEnv.create(r)",
            "cfg = ars.ARSConfig(n_directions=2, tracks_per_direction=1, episode_seconds=0.5)",
            "pool = tracks.track_pool(tracks.TrackConfig())",
            "st = ars.init_state(policy.seed_params(r), jax.random.PRNGKey(0), 0.03)",
            "it = jax.jit(functools.partial(ars.iteration, env, cfg, pool, (-1.0, 1.0),",
            "             jnp.asarray(r.obs_std_floor, jnp.float32)))",
            "st2, _ = it(st, ars.ARSHyper.create())",
            "import sys; np.save(sys.argv[1], np.asarray(st2.params['M']))",
        ],
    )
    f2, f1 = str(tmp_path / "two.npy"), str(tmp_path / "one.npy")
    two = subprocess.run([sys.executable, "-c", code, f2], capture_output=True, timeout=300)
    assert two.returncode == 0, two.stderr.decode()[-2000:]
    one = subprocess.run(
        [
            sys.executable,
            "-c",
            code.replace("count=2", "count=1").replace(
                "assert jax.device_count() == 2", "assert jax.device_count() == 1"
            ),
            f1,
        ],
        capture_output=True,
        timeout=300,
    )
    assert one.returncode == 0, one.stderr.decode()[-2000:]
    m2, m1 = np.load(f2), np.load(f1)
    # float32 physics vectorised over 2 x 3 instead of 1 x 5 rollouts rounds differently
    # (about 1e-5 after an episode); a sharding bug would differ by the update itself (~1e-2)
    np.testing.assert_allclose(m2, m1, rtol=1e-4, atol=1e-4)
    assert not np.allclose(m1, policy.seed_params(ROBOT)["M"], atol=1e-3)  # it did update
