"""The paper's semi-elliptical foot trajectory and the action's transform of it (Sec. III-C).

All functions are array-API generic: pass numpy or jax arrays.
Units: metres, radians; phase zeta in [0, 1), stance for zeta < 0.5.
"""

from __future__ import annotations

import math

from lmpc_jax._xp import namespace

TWO_PI = 2.0 * math.pi


def ellipse(phase, step_length, hip_height, swing_height):
    """Foot position (x, z) on the semi-ellipse, in the leg frame centred at the hip.

    x = l/2 cos(2 pi (1 - zeta)); z = -h_d in stance (zeta < 0.5) and
    -h_d + h_sf sin(2 pi (1 - zeta)) in swing. Shapes broadcast.
    """
    xp = namespace(phase, step_length)
    angle = TWO_PI * (1.0 - phase)
    x = 0.5 * step_length * xp.cos(angle)
    swing_lift = swing_height * xp.sin(angle)
    z = xp.where(phase < 0.5, -hip_height + 0.0 * swing_lift, -hip_height + swing_lift)
    return x, z


def transform(x, z, steering=0.0, x_shift=0.0, y_shift=0.0, z_shift=0.0):
    """The action's transform of the ellipse: (x_bar, y_bar, z_bar) in the leg frame.

    x_bar = x' + x cos(phi), y_bar = y' + x sin(phi), z_bar = z' + z.
    """
    xp = namespace(x, z, steering)
    return x_shift + x * xp.cos(steering), y_shift + x * xp.sin(steering), z_shift + z


def leg_phases(phase, n_legs: int = 2):
    """Phases of the legs, half a cycle apart: (..., n_legs)."""
    xp = namespace(phase)
    offsets = xp.asarray([i / n_legs for i in range(n_legs)])
    return (xp.asarray(phase)[..., None] + offsets) % 1.0


def advance(phase, frequency: float, dt: float):
    """The phase clock: zeta <- (zeta + f dt) mod 1."""
    return (phase + frequency * dt) % 1.0


def touchdowns(phase, frequency: float, dt: float, n_legs: int = 2):
    """Which legs started stance within the last control step: bool (..., n_legs).

    A leg touches down when its phase wrapped from near 1 to near 0 in the step that
    ended at `phase`.
    """
    return leg_phases(phase, n_legs) < frequency * dt
