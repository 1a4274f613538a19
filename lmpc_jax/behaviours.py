"""Behaviours: the same robot and controller with another nominal action (and seed gains).

A behaviour is forward walking (the robot as described), walking backwards (a negative
nominal step length) or stepping in place (a zero nominal step length). It changes only
data of the `RobotSpec`, through `dataclasses.replace`: the nominal action a0, the seed
gains K (physical units, a = a0 + K s) and the reward's nominal velocity v_nx (m/s) and
progress weight W (per metre along +x), so that the seed policy (`policy.seed_params`) and
a training (`TrainConfig.behaviour`) both follow it.

Each robot's settings are data of its description (`RobotSpec.behaviours`: name ->
`Behaviour`). Rabbit's figures come from a grid search of the seed in the CPU runtime
(`python -m lmpc_jax.experiments.behaviours` checks them in both backends). The policy
observes no velocity and no position: the walking speed is set by the x-shift of the
ellipse (about 0.02 m/s per mm of x-shift near zero speed for Rabbit), so stepping in
place is an open-loop balance of the speed, not a position regulator.
"""

from __future__ import annotations

import dataclasses

import numpy as np

#: What a behaviour changes in a robot description; each robot's settings are its
#: description's `RobotSpec.behaviours` (name -> Behaviour).
from lmpc_jax.robots.base import Behaviour

BEHAVIOURS = ("forward", "backward", "in_place")


class UnknownBehaviourError(ValueError):
    pass


def _table(robot_name: str) -> dict:
    from lmpc_jax.robots import UnknownRobotError, get_robot

    try:
        return dict(get_robot(robot_name).behaviours)
    except UnknownRobotError:
        return {}


def __getattr__(name):
    """TABLE (robot name -> its behaviours) and RABBIT_BEHAVIOURS / DIGIT_BEHAVIOURS, read
    from the robot descriptions (`RobotSpec.behaviours`; kept for older callers)."""
    from lmpc_jax.robots import ROBOTS

    if name == "TABLE":
        return {r: t for r in ROBOTS if (t := _table(r))}
    if name.endswith("_BEHAVIOURS") and name[: -len("_BEHAVIOURS")].lower() in ROBOTS:
        return _table(name[: -len("_BEHAVIOURS")].lower())
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def _lookup(table, robot_name: str, name: str) -> Behaviour:
    if name not in BEHAVIOURS:
        raise UnknownBehaviourError(
            f"unknown behaviour {name!r}; choose one of: {', '.join(BEHAVIOURS)}"
        )
    if name == "forward":
        return Behaviour(description="the robot's own seed")
    if name not in table:
        from lmpc_jax.robots import ROBOTS

        have = [r for r in ROBOTS if name in _table(r)]
        raise UnknownBehaviourError(
            f"behaviour {name!r} has no settings for robot {robot_name!r} "
            f"(available: {', '.join(have) or 'none'})"
        )
    return table[name]


def behaviour(robot_name: str, name: str) -> Behaviour:
    """The Behaviour `name` of robot `robot_name`; raises UnknownBehaviourError."""
    return _lookup(_table(robot_name), robot_name, name)


def apply(robot, name: str):
    """The robot description `robot` (RobotSpec) set up for behaviour `name`."""
    b = _lookup(robot.behaviours, robot.name, name)
    changes = {}
    if b.nominal_action is not None:
        a0 = np.asarray(b.nominal_action, np.float64)
        if a0.shape != (robot.n_act,):
            raise ValueError(f"{name}: nominal_action has shape {a0.shape}, need ({robot.n_act},)")
        changes["nominal_action"] = a0
    if b.seed_gains is not None:
        K = np.asarray(b.seed_gains, np.float64)
        if K.shape != (robot.n_act, robot.n_obs):
            raise ValueError(
                f"{name}: seed_gains has shape {K.shape}, need ({robot.n_act}, {robot.n_obs})"
            )
        changes["seed_gains"] = K
    reward = {}
    if b.nominal_velocity is not None:
        reward["nominal_velocity"] = float(b.nominal_velocity)
    if b.progress is not None:
        reward["progress"] = float(b.progress)
    if reward:
        changes["reward"] = dataclasses.replace(robot.reward, **reward)
    return dataclasses.replace(robot, **changes) if changes else robot


def seed_params(robot, name: str):
    """The seed policy (numpy params) of behaviour `name` for `robot`."""
    from lmpc_jax import policy

    return policy.seed_params(apply(robot, name))


@dataclasses.dataclass(frozen=True)
class Criterion:
    """What a behaviour must achieve on flat ground without falling (m, s)."""

    seconds: float = 20.0
    """length of the walk (s)"""
    max_distance: float | None = None
    """the walk ends at most this far along +x (m): -2 = at least 2 m backwards"""
    max_excursion: float | None = None
    """|x - x_start| stays below this for the whole walk (m)"""

    def check(self, fell: bool, distance: float, excursion: float) -> bool:
        return not self.failures(fell, distance, excursion)

    def failures(self, fell: bool, distance: float, excursion: float, time_s=None) -> list[str]:
        """What the walk missed, each 'WHAT MEASURED, needs THRESHOLD' (empty: it passed;
        a NaN misses its threshold); time_s: when it fell (s), for the message."""
        out = []
        if fell:
            when = "" if time_s is None else f" after {time_s:g} s"
            out.append(f"fell{when}, needs no fall")
        if self.max_distance is not None and not distance <= self.max_distance:
            out.append(f"distance {distance:g} m, needs <= {self.max_distance:g} m")
        if self.max_excursion is not None and not excursion <= self.max_excursion:
            out.append(f"excursion {excursion:g} m, needs <= {self.max_excursion:g} m")
        return out


CRITERIA = {
    "backward": Criterion(seconds=20.0, max_distance=-2.0),
    "in_place": Criterion(seconds=20.0, max_excursion=0.3),
}
