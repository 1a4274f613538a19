import jax
import jax.numpy as jnp
import numpy as np
import pytest

from lmpc_jax import policy, terrain, tracks
from lmpc_jax.deploy import Runner
from lmpc_jax.env import LmpcEnv
from lmpc_jax.episode import mjx as mjx_episode
from lmpc_jax.evaluate import evaluate
from lmpc_jax.robots import get_robot

ROBOT = get_robot("rabbit")


@pytest.fixture(scope="module")
def env():
    return LmpcEnv.create(ROBOT)


@pytest.mark.slow  # MJX compiles: 30-40 s (the default suite's budget)
def test_batched_rollout_has_no_nan(env):
    pool = tracks.track_pool(tracks.TrackConfig())
    n = 6
    trk = tracks.sample_tracks(jax.random.PRNGKey(0), pool, (n,), (-1.0, 1.0))
    noise = jax.random.uniform(jax.random.PRNGKey(1), (n, env.nu), minval=-0.01, maxval=0.01)
    p = jax.tree_util.tree_map(jnp.asarray, policy.seed_params(ROBOT))
    pb = {k: jnp.broadcast_to(v, (n,) + v.shape) for k, v in p.items()}
    pb["M"] = pb["M"] + 0.3 * jax.random.normal(jax.random.PRNGKey(2), pb["M"].shape)
    worlds = {"track": trk, "joint_noise": noise}
    out = jax.jit(lambda pb, w: mjx_episode.batched(env, pb, w, 150))(pb, worlds)
    for name, v in out.items():
        assert np.all(np.isfinite(np.asarray(v))), name
    assert np.all(np.asarray(out["steps"]) > 0)


@pytest.mark.slow  # MJX compiles: 30-40 s (the default suite's budget)
def test_env_step_is_pure(env):
    bp = jax.tree_util.tree_map(jnp.asarray, terrain.breakpoints(terrain.parse_track("0:5")))
    st = env.reset(jax.random.PRNGKey(0), bp)
    step = jax.jit(env.step)
    a = jnp.asarray(ROBOT.nominal_action, jnp.float32)
    s1 = step(st, a)
    s2 = step(st, a)
    np.testing.assert_array_equal(
        np.asarray(s1.pipeline_state.qpos), np.asarray(s2.pipeline_state.qpos)
    )
    assert float(s1.info["ctrl"]["phase"]) == pytest.approx(ROBOT.gait.frequency * env.dt)


@pytest.mark.slow  # two 10 s walks, one in MJX (about 40 s): .ci/run runs it
def test_seed_walks_flat_ground_in_both_backends():
    p = policy.seed_params(ROBOT)
    results = {b: evaluate(ROBOT, p, "0:30", 10.0, b) for b in ("mujoco", "mjx")}
    for b, r in results.items():
        assert not r["fell"], (b, r)
        assert r["time_s"] == pytest.approx(10.0)
        assert r["distance_m"] > 3.0, (b, r)
    d_c, d_j = results["mujoco"]["distance_m"], results["mjx"]["distance_m"]
    assert abs(d_c - d_j) / d_c < 0.10


@pytest.mark.slow  # MJX compiles: 30-40 s (the default suite's budget)
def test_mjx_and_mujoco_agree_on_a_slope():
    p = policy.seed_params(ROBOT)
    spec = "0:1,7:3,0:2,-7:3,0:3"
    c = evaluate(ROBOT, p, spec, 10.0, "mujoco")
    j = evaluate(ROBOT, p, spec, 10.0, "mjx")
    assert not c["fell"] and not j["fell"]
    assert abs(c["distance_m"] - j["distance_m"]) / c["distance_m"] < 0.10


def test_feet_rest_on_the_track():
    # walking up a slope, no foot sinks into the track and the lower foot's contact point
    # lies on its surface, once the start (feet placed by their sites) has settled
    track = terrain.parse_track("3:10")
    bp = terrain.breakpoints(track)
    r = Runner(ROBOT, policy.seed_params(ROBOT))
    feet = []
    r.run(track, 1.0, watch=lambda b: feet.append(b.site_xpos[0, r.episodes.foot_sites].copy()))
    feet = np.asarray(feet)
    assert feet.shape == (int(round(1.0 / r.dt)) * ROBOT.n_substeps, 2, 3)
    gap = feet[..., 2] - ROBOT.foot_radius - terrain.height(bp, feet[..., 0])
    gap = gap[int(round(0.2 / r.model.opt.timestep)) :]
    assert gap.min() > -0.01  # the soft contact gives a few mm under load
    assert np.mean(gap.min(axis=1) < 5e-3) > 0.95
