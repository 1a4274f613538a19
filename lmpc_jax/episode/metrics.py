"""Per-episode sums, updated every control step: array API, the same in both backends.

An episode keeps only these accumulators (memory O(1) in its length). Each update gets
the step's record:

    alive   bool (...)  the episode was running before this step
    live    bool (...)  ... and its state is finite after it
    obs     (..., n)    the observation the policy acted on
    reward  (...)       the step's reward (0 where the state is not finite)
    pose    dict        robot.torso_pose after the step
    x_start (...)       the torso's x at the start (m)
    center  (n,)        the point the observation sums are taken about (params["mu"])
    peak_angles bool    whether the settling time is over (torso roll / pitch peaks count)

Metrics: ret (sum of rewards), steps (control steps alive), s1 / s2 (sums of obs - center
and its square), distance (x - x_start at the last live step, m), max_abs_y (m, from the
start), max_abs_roll / max_abs_pitch (rad, after the settling time), excursion (largest
|x - x_start|, m).
"""

from __future__ import annotations

from lmpc_jax._xp import namespace

#: the sums ARS needs
TRAINING = ("ret", "steps", "s1", "s2", "distance")
#: everything
ALL = TRAINING + ("max_abs_y", "max_abs_roll", "max_abs_pitch", "excursion")


def init(names, shape, n_obs: int, xp):
    """Zeroed accumulators of batch shape `shape` (() for one episode)."""
    acc = {}
    for name in names:
        if name == "steps":
            acc[name] = xp.zeros(shape, dtype=xp.int32 if xp.__name__ != "numpy" else int)
        elif name in ("s1", "s2"):
            acc[name] = xp.zeros(tuple(shape) + (n_obs,))
        elif name in ALL:
            acc[name] = xp.zeros(shape)
        else:
            raise ValueError(f"unknown episode metric {name!r}; choose from: {', '.join(ALL)}")
    return acc


def update(acc, r, all_alive: bool = False):
    """The accumulators after one control step of record r (see the module docstring).
    all_alive: the caller knows every episode of r["alive"] is (a Python bool, as the
    MuJoCo C episode does): the sums then skip masking with it, the same numbers."""
    xp = namespace(r["reward"], r["obs"])
    alive, live, pose = r["alive"], r["live"], r["pose"]
    every = all_alive is True  # (where(alive, a, b) is then a)
    out = dict(acc)
    if "ret" in acc:
        out["ret"] = acc["ret"] + (r["reward"] if every else xp.where(alive, r["reward"], 0.0))
    if "steps" in acc:
        out["steps"] = acc["steps"] + (1 if every else alive.astype(acc["steps"].dtype))
    if "s1" in acc or "s2" in acc:
        dev = r["obs"] - r["center"]
        dev = dev if every else xp.where(alive[..., None], dev, 0.0)
        if "s1" in acc:
            out["s1"] = acc["s1"] + dev
        if "s2" in acc:
            out["s2"] = acc["s2"] + dev * dev
    if "distance" in acc:
        out["distance"] = xp.where(live, pose["x"] - r["x_start"], acc["distance"])
    if "excursion" in acc:
        exc = xp.maximum(acc["excursion"], xp.abs(pose["x"] - r["x_start"]))
        out["excursion"] = xp.where(live, exc, acc["excursion"])
    if "max_abs_y" in acc:
        y = xp.maximum(acc["max_abs_y"], xp.abs(pose["y"]))
        out["max_abs_y"] = xp.where(live, y, acc["max_abs_y"])
    for key in ("roll", "pitch"):
        name = f"max_abs_{key}"
        if name in acc:
            peak = xp.where(live, xp.maximum(acc[name], xp.abs(pose[key])), acc[name])
            out[name] = xp.where(r["peak_angles"], peak, acc[name])
    return out


def finish(acc, alive):
    """The episode's results: the accumulators with non-finite sums zeroed, plus `fell`
    (bool: the episode ended before its last step)."""
    xp = namespace(alive)
    out = {"fell": ~alive}
    for k, v in acc.items():
        out[k] = v if k == "steps" else xp.where(xp.isfinite(v), v, 0.0)
    return out
