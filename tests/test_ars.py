import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from brax.envs.base import State

from lmpc_jax import ars, policy, tracks
from lmpc_jax.world import sample


class ToyEnv:
    """Observations cycle through fixed states; reward = -|a(s) - K* s|^2."""

    dt = 0.01
    nu = 1

    def __init__(self):
        self.K_star = jnp.array([[0.5, -0.2], [0.1, 0.3]])
        self.states = jnp.array([[1.0, 0.0], [0.0, 1.0], [0.7, -0.7], [-0.5, 0.2]])

    def reset(self, key, track, joint_noise=None):
        z = jnp.zeros(())
        return State(
            pipeline_state=jnp.zeros((), jnp.int32),
            obs=self.states[0],
            reward=z,
            done=z,
            metrics={"distance": z},
            info={},
        )

    def pose(self, state):
        z = jnp.zeros(())
        return {"x": state.metrics["distance"], "y": z, "roll": z, "pitch": z}

    def finite(self, state):
        return jnp.ones((), bool)

    def policy_step(self, state, params):
        a = policy.act(params, state.obs)
        r = -jnp.sum((a - self.K_star @ state.obs) ** 2)
        i = (state.pipeline_state + 1) % self.states.shape[0]
        return state.replace(
            pipeline_state=i,
            obs=self.states[i],
            reward=r,
            metrics={"distance": state.metrics["distance"] + 1.0},
        )


def _params():
    return {
        "M": np.zeros((2, 2)),
        "mu": np.zeros(2),
        "sigma": np.ones(2),
        "a0": np.zeros(2),
        "scale": np.ones(2),
        "low": -10 * np.ones(2),
        "high": 10 * np.ones(2),
    }


def _worlds(pool):
    return sample.sampler(pool, (0.0, 0.0), None, 1)


def _run(n_iter, hyper=None):
    env = ToyEnv()
    cfg = ars.ARSConfig(
        n_directions=8, tracks_per_direction=1, episode_seconds=0.2, normalize_observations=False
    )
    pool = tracks.track_pool(tracks.TrackConfig())
    hyper = hyper or ars.ARSHyper.create(lr=0.05, noise=0.05, top_frac=0.5)
    st = ars.init_state(_params(), jax.random.PRNGKey(0), hyper.lr)
    it = jax.jit(functools.partial(ars.iteration, env, cfg, _worlds(pool), jnp.ones(2) * 1e-3))
    rewards = []
    for _ in range(n_iter):
        st, m = it(st, hyper)
        rewards.append(float(m["reward_policy"]))
    return st, rewards, env


def test_one_iteration_changes_m():
    st, _, _ = _run(1)
    assert not np.allclose(np.asarray(st.params["M"]), 0.0)
    assert int(st.iteration) == 1


def test_ars_improves_a_toy_objective():
    st, rewards, env = _run(60)
    assert rewards[-1] > 0.2 * rewards[0]  # rewards are negative: |error| shrinks 5x
    err0 = float(jnp.sum(env.K_star**2))
    err = float(jnp.sum((policy.physical_gains(st.params) - env.K_star) ** 2))
    assert err < 0.1 * err0


def test_hyperparameters_vmap():
    env = ToyEnv()
    cfg = ars.ARSConfig(
        n_directions=4, tracks_per_direction=1, episode_seconds=0.1, normalize_observations=False
    )
    pool = tracks.track_pool(tracks.TrackConfig())
    hyper = ars.ARSHyper(
        lr=jnp.array([0.01, 0.1]),
        noise=jnp.array([0.05, 0.05]),
        top_frac=jnp.array([0.5, 1.0]),
        slope_limit=jnp.array([jnp.inf, jnp.inf]),
    )
    st = jax.vmap(lambda lr: ars.init_state(_params(), jax.random.PRNGKey(0), lr))(hyper.lr)
    it = jax.jit(
        jax.vmap(functools.partial(ars.iteration, env, cfg, _worlds(pool), jnp.ones(2) * 1e-3))
    )
    st2, m = it(st, hyper)
    M = np.asarray(st2.params["M"])
    assert M.shape == (2, 2, 2)
    # same directions, ten times the learning rate: (nearly) ten times the step
    n0, n1 = np.linalg.norm(M[0]), np.linalg.norm(M[1])
    assert n1 > 3 * n0 > 0


def test_preserving_renormalisation_keeps_the_policy():
    p = jax.tree_util.tree_map(jnp.asarray, {**_params(), "M": np.array([[0.3, -0.1], [0.2, 0.4]])})
    q = ars.renormalise(p, jnp.array([0.1, -0.2]), jnp.array([2.0, 0.5]), preserve=True)
    for s in ([0.3, 0.2], [-1.0, 0.5]):
        np.testing.assert_allclose(
            policy.act(q, jnp.array(s)), policy.act(p, jnp.array(s)), atol=1e-6
        )


def test_diverged_rollouts_never_reach_m():
    class Diverging(ToyEnv):
        def policy_step(self, state, params):
            new = super().policy_step(state, params)
            bad = jnp.abs(params["M"][0, 0]) > 0.01  # some directions blow up
            return new.replace(
                reward=jnp.where(bad, jnp.nan, new.reward),
                obs=jnp.where(bad, jnp.inf, new.obs),
                done=jnp.where(bad, 1.0, 0.0),
            )

    env = Diverging()
    cfg = ars.ARSConfig(n_directions=8, tracks_per_direction=1, episode_seconds=0.1)
    pool = tracks.track_pool(tracks.TrackConfig())
    hyper = ars.ARSHyper.create(lr=0.05, noise=0.05)
    st = ars.init_state(_params(), jax.random.PRNGKey(0), hyper.lr)
    it = jax.jit(functools.partial(ars.iteration, env, cfg, _worlds(pool), jnp.ones(2) * 1e-3))
    for _ in range(3):
        st, m = it(st, hyper)
    for leaf in jax.tree_util.tree_leaves(st):
        arr = np.asarray(leaf)
        if arr.dtype.kind == "f":
            assert np.all(np.isfinite(arr))


@pytest.mark.slow  # compiles a whole MJX iteration (about a minute): in .ci/run's slow set
def test_diverging_physics_counts_as_a_fall_and_keeps_m_finite():
    # Rabbit with absurd joint gains: the simulation blows up within a few steps
    import mujoco

    from lmpc_jax.env import LmpcEnv
    from lmpc_jax.robots import get_robot

    robot = get_robot("rabbit")
    model = robot.load_model()
    model.actuator_gainprm[:, 0] = 1e12
    model.actuator_biasprm[:, 1] = -1e12
    model.actuator_forcerange[:] = [-1e15, 1e15]
    model.opt.integrator = mujoco.mjtIntegrator.mjINT_EULER
    model.opt.timestep = 0.05
    env = LmpcEnv.create(robot, model)
    bp = jax.tree_util.tree_map(jnp.asarray, tracks.track_pool(tracks.TrackConfig()))
    bp = jax.tree_util.tree_map(lambda x: x[0], bp)
    s = env.reset(jax.random.PRNGKey(0), bp)
    step = jax.jit(env.step)
    a = jnp.asarray(robot.nominal_action, jnp.float32) + 0.05
    finite = []
    for _ in range(20):
        s = step(s, a)
        finite.append(bool(np.all(np.isfinite(np.asarray(s.pipeline_state.qpos)))))
    assert not all(finite), "the absurd model was expected to diverge"
    cfg = ars.ARSConfig(n_directions=2, tracks_per_direction=1, episode_seconds=2.0)
    pool = tracks.track_pool(tracks.TrackConfig())
    st = ars.init_state(policy.seed_params(robot), jax.random.PRNGKey(0), 0.03)
    it = jax.jit(
        functools.partial(
            ars.iteration,
            env,
            cfg,
            sample.sampler(pool, (-1.0, 1.0), None, env.nu),
            jnp.asarray(robot.obs_std_floor, jnp.float32),
        )
    )
    st, m = it(st, ars.ARSHyper.create())
    assert float(m["falls_perturbed"]) == 1.0 and float(m["falls_policy"]) == 1.0
    for leaf in jax.tree_util.tree_leaves(st):
        arr = np.asarray(leaf)
        if arr.dtype.kind == "f":
            assert np.all(np.isfinite(arr))
