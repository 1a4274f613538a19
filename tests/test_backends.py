import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from lmpc_jax import ars, policy, tracks
from lmpc_jax.env import LmpcEnv
from lmpc_jax.episode import mjx as mjx_episode
from lmpc_jax.episode import resolve_backend
from lmpc_jax.episode.cpu import Episodes
from lmpc_jax.robots import get_robot
from lmpc_jax.world import pushes as world_pushes
from lmpc_jax.world import sample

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
    return pb, {"track": trk, "joint_noise": noise}


def _mjx(env, pb, worlds, n):
    return jax.jit(lambda a, b: mjx_episode.batched(env, a, b, n))(pb, worlds)


def _cpu(pb, worlds, n):
    return Episodes(ROBOT).run(*jax.device_get((pb, worlds)), n)


def test_cpu_and_mjx_rollouts_agree(batch):
    pb, worlds = batch
    env = LmpcEnv.create(ROBOT)
    j = _mjx(env, pb, worlds, 300)
    c = _cpu(pb, worlds, 300)
    np.testing.assert_array_equal(np.asarray(j["fell"]), c["fell"])
    np.testing.assert_allclose(np.asarray(j["distance"]), c["distance"], rtol=0.03, atol=0.02)
    np.testing.assert_allclose(np.asarray(j["ret"]), c["ret"], rtol=0.03)
    np.testing.assert_array_equal(np.asarray(j["steps"]), c["steps"])


@pytest.mark.slow  # MJX compiles: 30-40 s (the default suite's budget)
def test_a_calibrating_controller_runs_alike_in_both_backends(batch):
    """The controller's online calibration (Rabbit's stand before the walk, the bias
    reading and the speed integrator) runs in the MJX step as in MuJoCo C's control_step:
    the same falls, distances within 3 % (a stand of 0.5 s: without the calibration in
    MJX the robot would walk at once, about 0.3 m further in 3 s)."""
    import dataclasses

    pb, worlds = batch
    c = dataclasses.replace(
        ROBOT.controller, level_start=1.0, pitch_bias_gain=0.01, stand_time=0.5, stand_shift=0.034
    )
    robot = dataclasses.replace(ROBOT, controller=c)
    j = jax.jit(lambda a, b: mjx_episode.batched(LmpcEnv.create(robot), a, b, 300))(pb, worlds)
    cpu = Episodes(robot).run(*jax.device_get((pb, worlds)), 300)
    plain = _cpu(pb, worlds, 300)
    np.testing.assert_array_equal(np.asarray(j["fell"]), cpu["fell"])
    np.testing.assert_allclose(np.asarray(j["distance"]), cpu["distance"], rtol=0.03, atol=0.02)
    assert np.all(plain["distance"] - cpu["distance"] > 0.15)  # the stand: it is there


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
    worlds = sample.sampler(pool, cfg.tracks.start_range_m, cfg.world.pushes, env.nu)
    step = make_iteration(env, cfg, worlds, floor, "mujoco")
    new, m = step(state, ars.ARSHyper.create())
    assert int(new.iteration) == 1
    assert not np.allclose(np.asarray(new.params["M"]), np.asarray(state.params["M"]))
    assert all(np.isfinite(float(v)) for v in m.values())


def test_auto_backend_on_cpu_is_mujoco():
    assert resolve_backend("auto") == "mujoco"
    assert resolve_backend("mjx") == "mjx"
    with pytest.raises(ValueError, match="gpu"):
        resolve_backend("gpu")


@pytest.mark.slow  # brax compatibility (about 45 s on 2 quiet cores): .ci/run runs it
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


@pytest.mark.slow  # two processes compile MJX (about 25 s quiet): .ci/run runs it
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
            "from lmpc_jax.world import sample",
            "from lmpc_jax.env import LmpcEnv",
            "from lmpc_jax.robots import get_robot",
            "assert jax.device_count() == 2",
            "r = get_robot('rabbit'); env = LmpcEnv.create(r)",
            "cfg = ars.ARSConfig(n_directions=2, tracks_per_direction=1, episode_seconds=0.5)",
            "pool = tracks.track_pool(tracks.TrackConfig())",
            "st = ars.init_state(policy.seed_params(r), jax.random.PRNGKey(0), 0.03)",
            "worlds = sample.sampler(pool, (-1.0, 1.0), None, env.nu)",
            "it = jax.jit(functools.partial(ars.iteration, env, cfg, worlds,",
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


@pytest.mark.slow  # MJX compiles: 30-40 s (the default suite's budget)
def test_pushes_act_the_same_in_both_backends(batch):
    """A push (t0, fx, fy, dur) carried by the world acts in MJX and MuJoCo C alike,
    and it changes the episode (a strong backward push slows the robot down)."""
    pb, worlds = batch
    n = worlds["joint_noise"].shape[0]
    pushes = np.zeros((n, 1, 4))
    pushes[:, 0] = (1.0, -60.0, 0.0, 0.3)
    pushes[1:, 0, 0] = np.inf  # only the first rollout is pushed
    pushed = {**worlds, "pushes": jnp.asarray(pushes)}
    env = LmpcEnv.create(ROBOT)
    j = _mjx(env, pb, pushed, 250)
    c = _cpu(pb, pushed, 250)
    free = _cpu(pb, worlds, 250)
    np.testing.assert_array_equal(np.asarray(j["fell"]), c["fell"])
    np.testing.assert_allclose(np.asarray(j["distance"]), c["distance"], rtol=0.03, atol=0.02)
    # unpushed rollouts are untouched; the pushed one travels clearly less
    np.testing.assert_array_equal(c["distance"][1:], free["distance"][1:])
    assert c["distance"][0] < free["distance"][0] - 0.1


def test_sampled_pushes_respect_the_config():
    cfg = world_pushes.PushConfig(
        probability=0.5,
        fx_n=(-10.0, 20.0),
        fy_n=(0.0, 0.0),
        duration_s=(0.1, 0.2),
        start_s=(1.0, 2.0),
    )
    p = np.asarray(world_pushes.sample_pushes(cfg, jax.random.PRNGKey(0), (400,)))
    assert p.shape == (400, 1, 4)
    on = np.isfinite(p[:, 0, 0])
    assert 0.4 < on.mean() < 0.6
    assert np.all((p[on, 0, 0] >= 1.0) & (p[on, 0, 0] <= 2.0))
    assert np.all((p[:, 0, 1] >= -10.0) & (p[:, 0, 1] <= 20.0))
    assert np.all(p[:, 0, 2] == 0.0)
    assert np.all((p[:, 0, 3] >= 0.1) & (p[:, 0, 3] <= 0.2))


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"probability": 1.5}, "probability=1.5"),
        ({"fx_n": (50.0, -50.0)}, "fx_n=\\(50.0, -50.0\\)"),
        ({"duration_s": (0.0, 0.2)}, "duration_s"),
        ({"start_s": (-1.0, 2.0)}, "start_s"),
        # pushes without force would never act
        ({"probability": 0.5, "fx_n": (0.0, 0.0), "fy_n": (0.0, 0.0)}, "no force"),
    ],
)
def test_bad_push_config_names_the_value(kwargs, match):
    with pytest.raises(ValueError, match=match):
        world_pushes.PushConfig(**kwargs)


def test_a_push_config_without_force_is_allowed_when_nothing_is_pushed():
    assert world_pushes.PushConfig(fx_n=(0.0, 0.0), fy_n=(0.0, 0.0)).probability == 0.0
    assert world_pushes.PushConfig(probability=0.5, fx_n=(0.0, 0.0)).fy_n == (-50.0, 50.0)


def test_sideways_only_training_pushes_on_planar_rabbit_are_refused():
    from lmpc_jax.train import TrainConfig
    from lmpc_jax.world.sample import WorldConfig

    side = world_pushes.PushConfig(probability=0.5, fx_n=(0.0, 0.0))
    with pytest.raises(ValueError, match="rabbit is planar"):
        TrainConfig(robot="rabbit", world=WorldConfig(pushes=side)).validate()
    TrainConfig(robot="digit", world=WorldConfig(pushes=side)).validate()  # 3D: they act


def test_training_with_pushes_differs_only_by_the_pushes():
    """With pushes off the iteration is the one without the feature (same keys); with them
    on, the same directions and tracks are drawn and the pushes are added."""
    N, T = 2, 1
    pool = tracks.track_pool(tracks.TrackConfig())
    params = jax.tree_util.tree_map(jnp.asarray, policy.seed_params(ROBOT))
    state = ars.init_state(params, jax.random.PRNGKey(3), 0.02)
    hyper = ars.ARSHyper.create()
    cfg = ars.ARSConfig(n_directions=N, tracks_per_direction=T)

    def ask(pushes):
        asked, pb, keys = ars.ask(cfg, state, hyper)
        worlds = sample.training_worlds(pool, (-1.0, 1.0), pushes, 4, keys, (N + 1, T))
        return asked, pb, ars.rollout_worlds(cfg, worlds)

    off = ask(None)
    on = ask(world_pushes.PushConfig(probability=1.0))
    assert "pushes" not in off[2]
    np.testing.assert_array_equal(np.asarray(off[0][1]), np.asarray(on[0][1]))
    np.testing.assert_array_equal(np.asarray(off[2]["track"]["x"]), np.asarray(on[2]["track"]["x"]))
    p = np.asarray(on[2]["pushes"])
    assert p.shape == ((2 * N + 1) * T, 1, 4) and np.all(np.isfinite(p[:, 0, 0]))
    # a direction's + and - rollouts share their push
    np.testing.assert_array_equal(p[:N], p[N : 2 * N])


def test_mirror_symmetric_search_stays_symmetric():
    """With ars.mirror_symmetric the perturbations are mirror-symmetric (K = P_a K P_s):
    the Digit seed is symmetric, so every perturbed policy and update is too."""
    from lmpc_jax.train import TrainConfig

    digit = get_robot("digit")
    rng = np.random.default_rng(0)
    M = jnp.asarray(rng.normal(size=(10, 8)))
    P = ars.mirror_project(M, digit.mirror)
    np.testing.assert_allclose(np.asarray(ars.mirror_project(P, digit.mirror)), P, atol=1e-6)
    obs_signs, perm, act_signs = digit.mirror
    # the left leg's step-length gain on roll is minus the right leg's (roll flips sign)
    np.testing.assert_allclose(P[0, 0], -P[5, 0], atol=1e-6)
    np.testing.assert_allclose(P[0, 1], P[5, 1], atol=1e-6)  # pitch: the same

    params = jax.tree_util.tree_map(jnp.asarray, policy.seed_params(digit))
    np.testing.assert_allclose(
        np.asarray(ars.mirror_project(params["M"], digit.mirror)), params["M"], atol=1e-5
    )
    state = ars.init_state(params, jax.random.PRNGKey(1), 0.02)
    cfg = ars.ARSConfig(n_directions=3, tracks_per_direction=1, mirror_symmetric=True)
    (_, deltas), pb, _ = ars.ask(cfg, state, ars.ARSHyper.create(), digit.mirror)
    np.testing.assert_allclose(
        np.asarray(ars.mirror_project(deltas, digit.mirror)), deltas, atol=1e-6
    )
    with pytest.raises(ValueError, match="mirror"):
        ars.ask(cfg, state, ars.ARSHyper.create())
    with pytest.raises(ValueError, match="'rabbit' has no left-right mirror"):
        TrainConfig(robot="rabbit", ars=cfg).validate()
