"""Faults at the controller's inputs: what the controller does with a bad sensor reading.

Written once against the array API, so the numpy runtime, the jitted JAX controller and
the generated C (`lmpc_jax.codegen`, which traces this code) behave the same.

A control step's inputs are **good** when every real-valued sensor reading is finite and
within its plausible range (`limit`: |value| <= bound, e.g. 2 pi rad for angles, 50
rad/s for gyro rates; contact switches are booleans and always good). Then the
controller runs as usual and this module changes nothing (bit for bit). Otherwise:

1. the bad readings are replaced by 0 before the controller sees them (so nothing
   non-finite ever reaches its arithmetic), and its output is not used;
2. for the first `HOLD_STEPS` consecutive bad steps (0.1 s at 100 Hz) the joint targets
   are the last good step's (**hold**), and the controller's whole state (phase clock,
   support plane, estimator) is kept as it was before the first bad step;
3. after that the targets are the measured joint angles where those encoders read well
   (the held targets for the others): **damp** -- the PD law kp (q* - q) - kd qdot then
   only brakes the joints (-kd qdot), the robot goes limp instead of acting on garbage;
4. the first good step resumes the controller from its held state.

The memory for this (`fault_hold`, the last good targets (nu,); `fault_count`, the
number of consecutive bad steps, HOLD_STEPS meaning "no good targets held") is part of
the controller state (`initial_state`); a state without it (old callers) damps at the
first bad step. `pd_torque` never returns NaN: a non-finite position error or joint rate
contributes no torque.
"""

from __future__ import annotations

import functools
import math

import numpy as np

from lmpc_jax._xp import namespace
from lmpc_jax.codegen.symbolic import BOOL, Sym

#: consecutive bad steps during which the last good targets are held, before damping
HOLD_STEPS = 10

#: plausible |value| of a sensor reading, by key (units of the reading); keys not listed
#: fall back on `_SUFFIX_LIMITS`, then DEFAULT_LIMIT
LIMITS = {
    "roll": 2.0 * math.pi,  # rad
    "pitch": 2.0 * math.pi,
    "yaw": 2.0 * math.pi,
    "q": 2.0 * math.pi,  # rad, joint encoders
    "qdot": 200.0,  # rad/s, joint rates
    "qd": 200.0,
    "vx": 20.0,  # m/s
    "vy": 20.0,
    "stairs": 1.0,  # 1: a stair edge perceived, 0: none
    "uneven": 1.0,  # 1: uneven ground perceived, 0: none
}
_SUFFIX_LIMITS = (
    ("_rate", 50.0),  # rad/s: gyro full scale (about 2900 deg/s)
    ("_pitch", 0.5 * math.pi),  # rad: terrain and foot planes
    ("_roll", 0.5 * math.pi),
)
DEFAULT_LIMIT = 1.0e6


def limit(key: str) -> float:
    """The plausible |value| of sensor `key`."""
    if key in LIMITS:
        return LIMITS[key]
    for suffix, bound in _SUFFIX_LIMITS:
        if key.endswith(suffix):
            return bound
    return DEFAULT_LIMIT


def initial_state(n_joints: int, xp=None):
    """The fault memory of a fresh controller: no good targets held yet."""
    if xp is None:
        import numpy as xp
    return {"fault_hold": xp.zeros((n_joints,)), "fault_count": xp.asarray(float(HOLD_STEPS))}


def _is_bool(x) -> bool:
    if isinstance(x, Sym):
        return x.dtype == BOOL
    dt = getattr(x, "dtype", None)
    if dt is None:
        return isinstance(x, bool)
    if str(dt) == "object":  # symbolic arrays: their elements say
        first = x.ravel()[0] if x.ndim else x[()]
        return isinstance(first, bool) or isinstance(first, Sym) and first.dtype == BOOL
    return str(dt) == "bool"


def _trailing(ok, v):
    """`ok` (batch) broadcast against v (batch + features)."""
    extra = v.ndim - ok.ndim
    return ok if extra <= 0 else ok[(...,) + (None,) * extra]


def check(s, batch_ndim: int, xp):
    """(good (batch,), sanitised sensors): good when every real reading is within its
    limit (|x| <= bound is false for NaN and inf); bad readings replaced by 0."""
    good = None
    clean = dict(s)
    for key, v in s.items():
        if _is_bool(v) or isinstance(v, dict):
            continue
        v = xp.asarray(v)
        ok = xp.abs(v) <= limit(key)
        clean[key] = xp.where(ok, v, 0.0)
        if v.ndim > batch_ndim:
            ok = xp.all(ok, axis=tuple(range(batch_ndim, v.ndim)))
        good = ok if good is None else good & ok
    return good, clean


@functools.lru_cache(maxsize=64)
def _limit_vector(sizes: tuple) -> np.ndarray:
    """The limits of a concatenation of readings ((key, size) pairs)."""
    return np.concatenate([np.full(n, limit(k)) for k, n in sizes])


def _good_numpy(s, batch_ndim: int):
    """`check`'s verdict alone, in few numpy calls (the numpy runtime's common case)."""
    vals, sizes = [], []
    for key, v in s.items():
        if isinstance(v, dict):
            continue
        v = np.asarray(v)
        if v.dtype == bool:
            continue
        flat = v.reshape(v.shape[:batch_ndim] + (-1,))
        vals.append(flat)
        sizes.append((key, flat.shape[-1]))
    if not vals:
        return None
    x = np.concatenate(vals, axis=-1)
    return np.all(np.abs(x) <= _limit_vector(tuple(sizes)), axis=-1)


def guarded(step, robot, params, ctrl_state, s, dt: float):
    """`step(robot, params, ctrl_state, s, dt)` (the control step) with the fallback of
    this module around it. Same return value: (targets, new state, obs, action)."""
    xp = namespace(ctrl_state["phase"], s.get("q"), params["M"])
    batch_ndim = xp.asarray(ctrl_state["phase"]).ndim
    if xp is np:  # numpy, all inputs good: the general path's result, without its copies
        good = _good_numpy(s, batch_ndim)
        if good is None or bool(np.all(good)):
            targets, new, obs, action = step(robot, params, ctrl_state, s, dt)
            if good is not None and "fault_hold" in ctrl_state:
                count = np.zeros(np.shape(good))
                new = {**new, "fault_hold": targets, "fault_count": count}
            return targets, new, obs, action
    good, clean = check(s, batch_ndim, xp)
    targets, new, obs, action = step(robot, params, ctrl_state, clean, dt)
    if good is None:  # no real-valued sensor: nothing can be bad
        return targets, new, obs, action
    good = xp.asarray(good)
    if "fault_hold" in ctrl_state:
        hold = ctrl_state["fault_hold"]
        count = xp.minimum(ctrl_state["fault_count"] + 1.0, float(HOLD_STEPS))
    else:
        hold = xp.zeros_like(targets)
        count = xp.asarray(float(HOLD_STEPS))
    # damp: the measured joint angles where they read well, the held targets elsewhere
    q = s.get("q")
    if q is not None and xp.asarray(q).shape[-1:] == targets.shape[-1:]:
        q = xp.asarray(q)
        damp = xp.where(xp.abs(q) <= limit("q"), clean["q"], hold)
    else:
        damp = hold
    fallback = xp.where(_trailing(xp.asarray(count < HOLD_STEPS), targets), hold, damp)
    out = xp.where(_trailing(good, targets), targets, fallback)
    state = {
        k: xp.where(_trailing(good, xp.asarray(v)), v, ctrl_state[k])
        for k, v in new.items()
        if k in ctrl_state
    }
    state.update({k: v for k, v in new.items() if k not in ctrl_state})
    if "fault_hold" in ctrl_state:
        state["fault_hold"] = xp.where(_trailing(good, targets), targets, hold)
        state["fault_count"] = xp.where(good, 0.0, count)
    return out, state, obs, action


def pd_torque(q_target, q, qdot, kp, kd, limit_nm):
    """Joint PD law (N m): clip(kp (q* - q) - kd qdot, -limit, limit), a non-finite
    position error or rate contributing 0 (never NaN)."""
    xp = namespace(q_target, q, qdot)
    err = q_target - q
    err = xp.where(xp.isfinite(err), err, 0.0)
    rate = xp.where(xp.isfinite(qdot), qdot, 0.0)
    return xp.clip(kp * err - kd * rate, -limit_nm, limit_nm)
