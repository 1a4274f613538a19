"""Actuator parameters set per control step: the PD gains kp and kd, scaled per joint.

The controller may ask for a factor on each actuator's gains for the coming control step
(`control.gain_scale`, e.g. nearly passive ankles at touchdown). MuJoCo's position
actuators hold kp in gainprm[0] and (-kp, -kd) in biasprm[1:3]. Array API.
"""

from __future__ import annotations


def nominal_gains(model):
    """(gainprm[:, 0], biasprm[:, 1:3]) of a model (MjModel or mjx.Model): kp (nu,) and
    (-kp, -kd) (nu, 2)."""
    return model.actuator_gainprm[:, 0], model.actuator_biasprm[:, 1:3]


def scaled_gains(kp, bias, scale):
    """kp * scale and bias * scale: the gains of the coming control step (shapes of kp
    (..., nu) and bias (..., nu, 2), scale broadcast to (..., nu))."""
    return kp * scale, bias * scale[..., None]
