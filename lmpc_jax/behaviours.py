"""Behaviours: the same robot and controller with another nominal action (and seed gains).

A behaviour is forward walking (the robot as described), walking backwards (a negative
nominal step length) or stepping in place (a zero nominal step length). It changes only
data of the `RobotSpec`, through `dataclasses.replace`: the nominal action a0, the seed
gains K (physical units, a = a0 + K s) and the reward's nominal velocity v_nx (m/s) and
progress weight W (per metre along +x), so that the seed policy (`policy.seed_params`) and
a training (`TrainConfig.behaviour`) both follow it.

Rabbit's figures come from a grid search of the seed in the CPU runtime
(`python -m lmpc_jax.experiments.behaviours` checks them in both backends). The policy
observes no velocity and no position: the walking speed is set by the x-shift of the
ellipse (about 0.02 m/s per mm of x-shift near zero speed for Rabbit), so stepping in
place is an open-loop balance of the speed, not a position regulator.
"""

from __future__ import annotations

import dataclasses

import numpy as np

BEHAVIOURS = ("forward", "backward", "in_place")


class UnknownBehaviourError(ValueError):
    pass


@dataclasses.dataclass(frozen=True)
class Behaviour:
    """What a behaviour changes in a robot description (None: keep the robot's own)."""

    nominal_action: tuple[float, ...] | None = None
    """a0 (robot's action units: m for Rabbit's step length and shifts)"""
    seed_gains: tuple[tuple[float, ...], ...] | None = None
    """K (m, n), physical units (m/rad, m s/rad, m/rad for Rabbit)"""
    nominal_velocity: float | None = None
    """v_nx of the reward's velocity kernel (m/s)"""
    progress: float | None = None
    """W, reward per metre of torso travel along +x (negative rewards going backwards)"""
    description: str = ""


#: Rabbit: columns (pitch, pitch rate, support pitch), rows (step length, x-shift, z-shift).
RABBIT_BEHAVIOURS = {
    "forward": Behaviour(description="the robot's own seed (nominal step 0.10 m)"),
    "backward": Behaviour(
        nominal_action=(-0.10, 0.080, 0.0),
        seed_gains=((1.6, 0.08, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)),
        nominal_velocity=-0.3,
        progress=-100.0,
        description="nominal step -0.10 m, ellipse 8 cm ahead of the hip: about -0.33 m/s",
    ),
    "in_place": Behaviour(
        nominal_action=(0.0, 0.0549, 0.0),
        seed_gains=((2.0, 0.10, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)),
        nominal_velocity=0.0,
        progress=0.0,
        description="nominal step 0 m, ellipse 5.49 cm ahead of the hip: zero mean speed",
    ),
}


def _digit_nominal(step, x_shift, y_out):
    """Digit's a0: per leg (step length, steering, x-, y-, z-shift), the feet y_out outside."""
    return (step, 0.0, x_shift, y_out, 0.0, step, 0.0, x_shift, -y_out, 0.0)


#: Digit: the robot's own feedback gains; the speed follows the ellipses' x-shift (about
#: -0.045 m/s per cm: the swing foot is placed by the level-frame ellipse plus the velocity
#: term, and a foot put down ahead of the hip brakes), found by a grid over (step length,
#: x-shift) on flat ground in the CPU runtime.
DIGIT_BEHAVIOURS = {
    "forward": Behaviour(description="the robot's own seed (step 0.7 cm, x-shift -4.2 cm)"),
    "backward": Behaviour(
        nominal_action=_digit_nominal(-0.10, 0.040, 0.0452),
        nominal_velocity=-0.2,
        progress=-100.0,
        description="nominal step -0.10 m, ellipses 4 cm ahead of the hips: about -0.19 m/s",
    ),
    "in_place": Behaviour(
        nominal_action=_digit_nominal(0.0, 0.005, 0.0452),
        nominal_velocity=0.0,
        progress=0.0,
        description="nominal step 0 m, ellipses 0.5 cm ahead of the hips: zero mean speed",
    ),
}

TABLE = {"rabbit": RABBIT_BEHAVIOURS, "digit": DIGIT_BEHAVIOURS}


def behaviour(robot_name: str, name: str) -> Behaviour:
    """The Behaviour `name` of robot `robot_name`; raises UnknownBehaviourError."""
    if name not in BEHAVIOURS:
        raise UnknownBehaviourError(
            f"unknown behaviour {name!r}; choose one of: {', '.join(BEHAVIOURS)}"
        )
    if name == "forward":
        return Behaviour(description="the robot's own seed")
    table = TABLE.get(robot_name, {})
    if name not in table:
        raise UnknownBehaviourError(
            f"behaviour {name!r} has no settings for robot {robot_name!r} "
            f"(available: {', '.join(k for k, v in TABLE.items() if name in v) or 'none'})"
        )
    return table[name]


def apply(robot, name: str):
    """The robot description `robot` (RobotSpec) set up for behaviour `name`."""
    b = behaviour(robot.name, name)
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
        ok = not fell
        if self.max_distance is not None:
            ok = ok and distance <= self.max_distance
        if self.max_excursion is not None:
            ok = ok and excursion <= self.max_excursion
        return bool(ok)


CRITERIA = {
    "backward": Criterion(seconds=20.0, max_distance=-2.0),
    "in_place": Criterion(seconds=20.0, max_excursion=0.3),
}
