"""The linear policy a = clip(a0 + scale * (M (s - mu) / sigma)) and the seed of eqs. 1-4.

`params` is a dict pytree: M (m, n), dimensionless (whitened observations to actions in
units of `scale`); mu (n,), sigma (n,) the observation normalisation; a0 (m,) the nominal
action; scale (m,) the action unit (m or rad per unit of M s); low, high (m,) the action
limits. In physical units the policy is a = a0 + K (s - mu), K = diag(scale) M
diag(1/sigma). Array-API generic (numpy or jax).
"""

from __future__ import annotations

import numpy as np

from lmpc_jax._xp import namespace


def normalise(params, obs):
    return (obs - params["mu"]) / params["sigma"]


def act(params, obs):
    """Action (..., m) from observation (..., n)."""
    xp = namespace(params["M"], obs)
    s = normalise(params, obs)
    a = params["a0"] + params["scale"] * (params["M"] @ s[..., None])[..., 0]
    return xp.clip(a, params["low"], params["high"])


def physical_gains(params):
    """K = diag(scale) M diag(1 / sigma) (physical units), so that a = a0 + K (s - mu)."""
    return params["scale"][..., :, None] * params["M"] / params["sigma"][..., None, :]


def with_gains(params, K):
    """Params whose physical gains are K (inverse of `physical_gains`)."""
    return {**params, "M": K * params["sigma"][..., None, :] / params["scale"][..., :, None]}


def seed_params(robot, mu=None, sigma=None):
    """The hand-tuned seed policy (paper eqs. 1-4) in normalised units, numpy arrays.

    The seed gains K (physical units) become M = K diag(sigma); the mean is folded into
    a0 so that the seed acts exactly as a = a0 + K s.
    """
    mu = np.zeros(robot.n_obs) if mu is None else np.asarray(mu, np.float64)
    sigma = np.asarray(robot.obs_scale if sigma is None else sigma, np.float64)
    K = np.asarray(robot.seed_gains, np.float64)
    scale = np.asarray(robot.action_scale, np.float64)
    return {
        "M": K * sigma[None, :] / scale[:, None],
        "scale": scale,
        "mu": mu,
        "sigma": sigma,
        "a0": np.asarray(robot.nominal_action, np.float64) + K @ mu,
        "low": np.asarray(robot.action_low, np.float64),
        "high": np.asarray(robot.action_high, np.float64),
    }
