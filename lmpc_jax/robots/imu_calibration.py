"""The level-start IMU calibration shared by the robots' controllers (array-API generic).

A robot that starts standing on level ground knows where gravity is from its feet: the
apparent tilt of its feet, seen through the IMU, is the IMU's bias. The reading is taken
at the first control step and, with a stand before the walk (stand_time > 0 s), replaced
by its mean over the stand's second half, when the start pose has settled (the joint
offsets of a start spoil the first reading by up to about 1.5 deg, measured).
"""

from __future__ import annotations

from lmpc_jax._xp import namespace


def stand_mean(offset, reading, valid, clock, stand_time: float, dt: float):
    """The offset estimate (rad, (...,)) after one control step.

    offset: the estimate so far; reading: this step's reading of the bias (rad); valid:
    whether the reading holds (bool, e.g. both feet down); clock: time since the start
    (s) before this step; dt: control period (s). At the first step (clock 0) a valid
    reading is the estimate; over [stand_time / 2, stand_time) it is the running mean of
    the valid readings (the first of them has weight 1)."""
    xp = namespace(offset, reading, clock)
    offset = xp.where(valid & (clock == 0.0), reading, offset)
    t_mean = clock - 0.5 * stand_time
    in_mean = valid & (clock < stand_time) & (t_mean >= 0.0)
    weight = xp.where(t_mean < dt, 1.0, dt / xp.maximum(t_mean + dt, dt))
    return offset + xp.where(in_mean, weight * (reading - offset), 0.0)


def hold_phase(phase, standing):
    """The gait's phase, held at 0 while standing (before the walk)."""
    xp = namespace(phase, standing)
    return xp.where(standing, 0.0 * phase, phase)
