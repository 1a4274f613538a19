"""C99 code generation of the whole controller for a robot's computer (no heap, only libm).

`generate(robot, params)` writes the control step of `lmpc_jax.control.control_step` as
one header and one source file: the policy matrix and observation normalisation, the
semi-elliptical foot trajectory, the pitch rotation and closed-form 2R inverse kinematics,
the support-plane estimate from foot contacts, the phase clock, and the joint PD law. Every
number is taken from the robot's description (`lmpc_jax.robots.*`), its MuJoCo model
(control period, PD gains, torque limits) and the policy's parameters, never copied by
hand, so a regenerated file always matches the numpy runtime.

Robots plug in through `_ROBOT_PARTS`: a function that returns the robot-specific C (sensor
layout, state, observation, support update, joint targets) and its constants; the shared
pieces (policy, phase clock, PD law) are generated here for every robot.

`CController` loads a compiled library through ctypes and offers it with the signature of
`control.control_step`, so `deploy.Runner.run(..., controller=CController(...))` runs a
MuJoCo episode on the generated C.
"""

from __future__ import annotations

import ctypes
import inspect
import math
import os
import re
import shutil
import subprocess
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

HEADER_NAME = "lmpc_controller.h"
SOURCE_NAME = "lmpc_controller.c"
#: C99, warnings as errors: the generated file must be clean under a strict compiler.
#: No -ffast-math, no fused multiply-adds: the arithmetic mirrors numpy's operation by
#: operation (clang contracts a * b + c into an FMA by default where the CPU has one).
CFLAGS = ("-std=c99", "-O2", "-ffp-contract=off", "-Wall", "-Wextra", "-pedantic", "-Werror")


@dataclass(frozen=True)
class CSource:
    """The generated files: header and source text."""

    header: str
    source: str


@dataclass(frozen=True)
class RobotParts:
    """What a robot contributes to the generated C.

    sensors: the flat sensor vector's layout, (key of robot.sensors(...), size, unit, doc)
    per block, in order; state_fields: C declarations added to `lmpc_state`; defines:
    extra #define lines (name, value, comment); code: C functions `lmpc_init`,
    `lmpc_joint_targets`, the static `robot_support_update` and `robot_observe`.
    """

    sensors: tuple[tuple[str, int, str, str], ...]
    state_fields: tuple[str, ...]
    defines: tuple[tuple[str, str, str], ...]
    code: str
    doc: str  #: robot-specific paragraph of the header's comment


def lit(x: float) -> str:
    """A C literal that parses to exactly the double `x` (Python's repr round-trips)."""
    x = float(x)
    if not math.isfinite(x):
        raise ValueError(f"cannot generate C for the non-finite constant {x!r}")
    s = repr(x)
    if "e" not in s and "." not in s:
        s += ".0"
    return f"LMPC_R({s})"


def _vec(values) -> str:
    return "{" + ", ".join(lit(v) for v in np.asarray(values, np.float64).ravel()) + "}"


def _mat(values) -> str:
    a = np.asarray(values, np.float64)
    return "{\n" + ",\n".join("    " + _vec(row) for row in a) + "\n}"


def _fill(template: str, **values) -> str:
    """Replace @KEY@ placeholders; every placeholder must be given."""
    out = template
    for key, val in values.items():
        out = out.replace(f"@{key}@", str(val))
    left = re.findall(r"@[A-Z0-9_]+@", out)
    if left:
        raise KeyError(f"unfilled placeholders in C template: {sorted(set(left))}")
    return out


# ---------------------------------------------------------------------------------------
# Rabbit
# ---------------------------------------------------------------------------------------

_RABBIT_CODE = r"""
/* ---- Rabbit: planar 2R legs (thigh @L1@ m, shin @L2@ m) -------------------------- */
#define L1 @L1_LIT@
#define L2 @L2_LIT@
#define L1_SQ @L1SQ_LIT@
#define L2_SQ @L2SQ_LIT@
#define TWO_L1_L2 @TWOL1L2_LIT@
#define IK_R_MIN @RMIN_LIT@ /* m: reach annulus minus the IK margin */
#define IK_R_MAX @RMAX_LIT@
#define HIP_HEIGHT @HIP_LIT@ /* h_d (m) */
#define SWING_HEIGHT @SWING_LIT@ /* h_sf (m) */
#define LEVEL_FRACTION_NEG @LEVEL_NEG_LIT@ /* -LEVEL_FRACTION */
#define SLOPE_FOLLOW @SLOPE_FOLLOW_LIT@ /* share of the support slope the ellipse follows */
#define MIN_CONTACT_SPACING @SPACING_LIT@ /* m */
#define MAX_SUPPORT_PITCH @MAXSP_LIT@ /* rad */

static const lmpc_real LEG_PHASE_OFFSET[LMPC_N_LEGS] = @OFFSETS@;

/* Closed-form 2R inverse kinematics: hip and knee angles (rad, knee flexed >= 0) that put
 * the foot at (x, z) m from the hip in the torso frame; targets out of reach are pulled
 * onto the reachable annulus. */
static void ik_2r(lmpc_real x, lmpc_real z, lmpc_real *q_hip, lmpc_real *q_knee)
{
    const lmpc_real r = clip(sqrt(x * x + z * z + LMPC_R(1e-12)), IK_R_MIN, IK_R_MAX);
    const lmpc_real cos_knee = clip((r * r - L1_SQ - L2_SQ) / TWO_L1_L2, LMPC_R(-1.0),
                                    LMPC_R(1.0));
    const lmpc_real knee = acos(cos_knee);
    /* direction of the foot from straight down, positive behind the hip */
    const lmpc_real beta = atan2(-x, -z);
    const lmpc_real gamma = atan2(L2 * sin(knee), L1 + L2 * cos(knee));
    *q_hip = beta - gamma;
    *q_knee = knee;
}

void lmpc_joint_targets(const lmpc_real action[LMPC_N_ACT], lmpc_real phase, lmpc_real pitch,
                        lmpc_real support_pitch, lmpc_real q_target[LMPC_N_JOINTS])
{
    /* the ellipse frame is kept level by LEVEL_FRACTION of the torso pitch */
    const lmpc_real rot = LEVEL_FRACTION_NEG * pitch;
    const lmpc_real c = cos(rot), s = sin(rot);
    /* and sheared to follow SLOPE_FOLLOW of the estimated support slope */
    const lmpc_real shear = tan(support_pitch);
    int leg;
    for (leg = 0; leg < LMPC_N_LEGS; ++leg) {
        const lmpc_real ph = wrap_phase(phase + LEG_PHASE_OFFSET[leg]);
        const lmpc_real angle = TWO_PI * (LMPC_R(1.0) - ph);
        /* semi-ellipse: flat stance for ph < 0.5, lifted swing after */
        const lmpc_real x = LMPC_R(0.5) * action[0] * cos(angle);
        const lmpc_real z = ph < LMPC_R(0.5) ? -HIP_HEIGHT
                                             : -HIP_HEIGHT + SWING_HEIGHT * sin(angle);
        /* the action shifts the ellipse: x' = action[1], z' = action[2] */
        const lmpc_real xb = action[1] + x;
        const lmpc_real zb = action[2] + z + SLOPE_FOLLOW * xb * shear;
        const lmpc_real xt = xb * c + zb * s;
        const lmpc_real zt = -xb * s + zb * c;
        ik_2r(xt, zt, &q_target[2 * leg], &q_target[2 * leg + 1]);
    }
}

/* Support-plane pitch from the forward kinematics of both feet at the start of double
 * support (a foot lands while the other is down): the slope of the line through the two
 * contacts in the gravity frame, positive uphill. Kept otherwise. */
static void robot_support_update(lmpc_state *st, const lmpc_real sensors[LMPC_N_SENSORS],
                                 const int contact[LMPC_N_LEGS])
{
    const int both = contact[0] != 0 && contact[1] != 0;
    const int touchdown = both && !(st->contact[0] && st->contact[1]);
    const lmpc_real pitch = sensors[LMPC_S_PITCH];
    const lmpc_real c = cos(pitch), s = sin(pitch);
    lmpc_real x[LMPC_N_LEGS], z[LMPC_N_LEGS];
    int leg;
    for (leg = 0; leg < LMPC_N_LEGS; ++leg) {
        const lmpc_real q1 = sensors[LMPC_S_Q + 2 * leg];
        const lmpc_real q2 = sensors[LMPC_S_Q + 2 * leg + 1];
        const lmpc_real fx = -(L1 * sin(q1) + L2 * sin(q1 + q2));
        const lmpc_real fz = -(L1 * cos(q1) + L2 * cos(q1 + q2));
        x[leg] = fx * c + fz * s;
        z[leg] = -fx * s + fz * c;
    }
    {
        const lmpc_real dx = x[0] - x[1];
        const lmpc_real dz = z[0] - z[1];
        if (touchdown && fabs(dx) > MIN_CONTACT_SPACING) {
            st->support_pitch = clip(atan(dz / dx), -MAX_SUPPORT_PITCH, MAX_SUPPORT_PITCH);
        }
    }
    for (leg = 0; leg < LMPC_N_LEGS; ++leg) {
        st->contact[leg] = contact[leg] != 0;
    }
}

static void robot_observe(const lmpc_state *st, const lmpc_real sensors[LMPC_N_SENSORS],
                          lmpc_real obs[LMPC_N_OBS])
{
    obs[0] = sensors[LMPC_S_PITCH];
    obs[1] = sensors[LMPC_S_PITCH_RATE];
    obs[2] = st->support_pitch;
}

void lmpc_init(lmpc_state *st)
{
    int leg;
    st->phase = LMPC_R(0.0);
    st->support_pitch = LMPC_R(0.0);
    for (leg = 0; leg < LMPC_N_LEGS; ++leg) {
        st->contact[leg] = 1; /* the episode starts standing on both feet */
    }
}
"""

_RABBIT_DOC = """\
 * Robot: Rabbit, planar five-link biped. Joint order (targets, torques, sensors):
 *   0 left_hip, 1 left_knee, 2 right_hip, 3 right_knee (rad; hinges about +y; 0 = leg
 *   straight down from the torso, positive swings the distal link backwards, a flexed
 *   knee is positive). Leg 0 = left, leg 1 = right, half a gait cycle apart.
 * Torso pitch: rotation about +y of the torso from upright, positive leaning forward
 *   (x forward, z up). Pitch rate: its time derivative (rad/s).
 * Contacts: nonzero while the foot touches the ground (a switch, or the foot's
 *   clearance above the terrain below @CLEARANCE_MM@ mm).
 * Observation: (torso pitch rad, pitch rate rad/s, support-plane pitch rad)."""


def _rabbit_parts(robot, model) -> RobotParts:
    from lmpc_jax import control, kinematics
    from lmpc_jax.robots import rabbit

    l1, l2 = float(robot.kinematics["thigh"]), float(robot.kinematics["shin"])
    # the same margin and expressions as kinematics.ik_2r, evaluated in Python doubles
    margin = float(inspect.signature(kinematics.ik_2r).parameters["margin"].default)
    code = _fill(
        _RABBIT_CODE,
        L1=f"{l1:g}",
        L2=f"{l2:g}",
        L1_LIT=lit(l1),
        L2_LIT=lit(l2),
        L1SQ_LIT=lit(l1 * l1),
        L2SQ_LIT=lit(l2 * l2),
        TWOL1L2_LIT=lit(2.0 * l1 * l2),
        RMIN_LIT=lit(abs(l1 - l2) + margin),
        RMAX_LIT=lit(l1 + l2 - margin),
        HIP_LIT=lit(robot.gait.hip_height),
        SWING_LIT=lit(robot.gait.swing_height),
        LEVEL_NEG_LIT=lit(-rabbit.LEVEL_FRACTION),
        # 0 in versions of the gait without the slope shear
        SLOPE_FOLLOW_LIT=lit(getattr(rabbit, "SLOPE_FOLLOW", 0.0)),
        SPACING_LIT=lit(rabbit.MIN_CONTACT_SPACING),
        MAXSP_LIT=lit(rabbit.MAX_SUPPORT_PITCH),
        OFFSETS=_vec([i / robot.n_legs for i in range(robot.n_legs)]),
    )
    return RobotParts(
        sensors=(
            ("pitch", 1, "rad", "torso pitch, positive leaning forward"),
            ("pitch_rate", 1, "rad/s", "torso pitch rate"),
            ("q", 4, "rad", "joint angles in joint order"),
        ),
        state_fields=(),
        defines=(),
        code=code,
        doc=_fill(_RABBIT_DOC, CLEARANCE_MM=f"{control.CONTACT_CLEARANCE * 1000:g}"),
    )


#: robot name -> function (robot, model) -> RobotParts. A new robot adds its entry here.
_ROBOT_PARTS: dict[str, Callable] = {"rabbit": _rabbit_parts}


# ---------------------------------------------------------------------------------------
# Shared pieces
# ---------------------------------------------------------------------------------------

_HEADER = r"""/* @HEADER_NAME@: the lmpc-jax walking controller as plain C99 (no heap, only libm).
 *
 * GENERATED by lmpc-jax @VERSION@ (lmpc_jax.codegen_c) from policy "@POLICY_NAME@"
 * for robot "@ROBOT@". Do not edit: regenerate with
 *     lmpc export POLICY.json --format c --out DIR
 *
 * Build: cc -std=c99 -O2 -ffp-contract=off -c @SOURCE_NAME@ (link with -lm). Do not use
 * -ffast-math or FMA contraction if the numbers must match the numpy runtime bit for bit
 * (they change the last bits only). Define LMPC_REAL=float before including this header
 * (and when compiling the source) for single precision.
 *
 * Use, at LMPC_CONTROL_HZ (every LMPC_CONTROL_DT seconds, the training's control period):
 *
 *     lmpc_state st;
 *     lmpc_init(&st);                        // standing on both feet, phase 0
 *     for (;;) {                             // every LMPC_CONTROL_DT s
 *         lmpc_real sensors[LMPC_N_SENSORS]; // fill per the layout below
 *         int contact[LMPC_N_LEGS];          // 1 = foot on the ground
 *         lmpc_real q_target[LMPC_N_JOINTS];
 *         lmpc_control(&st, sensors, contact, q_target);
 *         // then, at the servo rate (the training used LMPC_PD_HZ), either hand q_target
 *         // to the drives' position loops with the gains below, or compute torques:
 *         //   lmpc_pd_torque(q_target, q, qdot, tau);
 *     }
 *
 * One control step (identical to lmpc_jax.control.control_step):
 *   1. support-plane estimate: refreshed from the joint angles (forward kinematics) when
 *      both feet are down and were not both down at the previous step;
 *   2. observation s, normalised (s - mean) / std, policy
 *      a = clip(a0 + scale * (M (s - mean) / std), low, high);
 *   3. foot targets on the semi-ellipse at each leg's phase, shifted by the action,
 *      sheared to follow the support slope, rotated by the torso pitch, then 2R inverse
 *      kinematics -> joint targets q* (rad);
 *   4. the phase clock advances: phase <- (phase + LMPC_GAIT_HZ * LMPC_CONTROL_DT) mod 1.
 * lmpc_state holds everything that persists between steps; there are no mutable globals,
 * so one lmpc_state per robot makes the code reentrant.
 *
@ROBOT_DOC@
 *
 * Sensor vector layout (lmpc_real sensors[LMPC_N_SENSORS]):
@SENSOR_DOC@
 */
#ifndef LMPC_CONTROLLER_H
#define LMPC_CONTROLLER_H

#ifdef __cplusplus
extern "C" {
#endif

#ifndef LMPC_REAL
#define LMPC_REAL double
#endif
typedef LMPC_REAL lmpc_real;

#define LMPC_ROBOT "@ROBOT@"
#define LMPC_POLICY_NAME "@POLICY_NAME_C@"
#define LMPC_N_OBS @N_OBS@
#define LMPC_N_ACT @N_ACT@
#define LMPC_N_JOINTS @N_JOINTS@
#define LMPC_N_LEGS @N_LEGS@
#define LMPC_N_SENSORS @N_SENSORS@
#define LMPC_CONTROL_DT @CONTROL_DT@ /* s, period of lmpc_control */
#define LMPC_CONTROL_HZ @CONTROL_HZ@
#define LMPC_PD_HZ @PD_HZ@ /* the PD law's rate in training (physics steps per second) */
#define LMPC_GAIT_HZ @GAIT_HZ@ /* gait cycles per second */
@SENSOR_DEFINES@
@ROBOT_DEFINES@
/* Controller state: everything that persists from one control step to the next. */
typedef struct {
    lmpc_real phase;         /* gait clock in [0, 1); leg i is at phase + i / LMPC_N_LEGS */
    lmpc_real support_pitch; /* support-plane pitch estimate (rad, positive uphill) */
    int contact[LMPC_N_LEGS]; /* contacts at the previous step (1 = down) */
@STATE_FIELDS@} lmpc_state;

/* Reset: phase 0 (leg 0 starts stance), flat support, both feet down. */
void lmpc_init(lmpc_state *st);

/* One control step: updates *st, writes the joint targets q* (rad, joint order). */
void lmpc_control(lmpc_state *st, const lmpc_real sensors[LMPC_N_SENSORS],
                  const int contact[LMPC_N_LEGS], lmpc_real q_target[LMPC_N_JOINTS]);

/* lmpc_control that also reports the observation (LMPC_N_OBS) and action (LMPC_N_ACT);
 * either pointer may be NULL. */
void lmpc_control_ex(lmpc_state *st, const lmpc_real sensors[LMPC_N_SENSORS],
                     const int contact[LMPC_N_LEGS], lmpc_real q_target[LMPC_N_JOINTS],
                     lmpc_real obs[], lmpc_real action[]);

/* The policy alone: action (units of the action names) from an observation. */
void lmpc_policy(const lmpc_real obs[LMPC_N_OBS], lmpc_real action[LMPC_N_ACT]);

/* Foot trajectory + inverse kinematics alone: joint targets for an action at a phase,
 * torso pitch (rad) and support-plane pitch estimate (rad). */
void lmpc_joint_targets(const lmpc_real action[LMPC_N_ACT], lmpc_real phase, lmpc_real pitch,
                        lmpc_real support_pitch, lmpc_real q_target[LMPC_N_JOINTS]);

/* Joint PD law (N m): tau = clip(kp (q* - q) - kd qdot, tau_low, tau_high), per joint,
 * with the gains and limits of the model the policy was trained on:
 * kp = @KP_DOC@ N m/rad, kd = @KD_DOC@ N m s/rad, |tau| <= @TAU_DOC@ N m. */
void lmpc_pd_torque(const lmpc_real q_target[LMPC_N_JOINTS], const lmpc_real q[LMPC_N_JOINTS],
                    const lmpc_real qdot[LMPC_N_JOINTS], lmpc_real tau[LMPC_N_JOINTS]);

#ifdef __cplusplus
}
#endif

#endif /* LMPC_CONTROLLER_H */
"""

_SOURCE_HEAD = r"""/* @SOURCE_NAME@: GENERATED by lmpc-jax @VERSION@ from policy "@POLICY_NAME@"
 * (robot "@ROBOT@"). Do not edit; see @HEADER_NAME@ for the interface. */
#include "@HEADER_NAME@"

#include <stddef.h>
#include <tgmath.h> /* cos, sin, ... dispatch on lmpc_real (double or float) */

#define LMPC_R(x) ((lmpc_real)(x))
#define TWO_PI @TWO_PI@

/* ---- policy (rows: actions @ACT_NAMES@; columns: observations @OBS_NAMES@) ---- */
static const lmpc_real POLICY_M[LMPC_N_ACT][LMPC_N_OBS] = @M@;
static const lmpc_real OBS_MEAN[LMPC_N_OBS] = @MU@;
static const lmpc_real OBS_STD[LMPC_N_OBS] = @SIGMA@;
static const lmpc_real ACT_NOMINAL[LMPC_N_ACT] = @A0@;
static const lmpc_real ACT_SCALE[LMPC_N_ACT] = @SCALE@;
static const lmpc_real ACT_LOW[LMPC_N_ACT] = @LOW@;
static const lmpc_real ACT_HIGH[LMPC_N_ACT] = @HIGH@;

/* ---- joint PD law (from the MuJoCo model's actuators) ---- */
static const lmpc_real PD_KP[LMPC_N_JOINTS] = @KP@;
static const lmpc_real PD_KD[LMPC_N_JOINTS] = @KD@;
static const lmpc_real TAU_LOW[LMPC_N_JOINTS] = @TAU_LOW@;
static const lmpc_real TAU_HIGH[LMPC_N_JOINTS] = @TAU_HIGH@;

/* phase advance per control step: gait frequency (Hz) * control period (s) */
#define PHASE_STEP @PHASE_STEP@

static lmpc_real clip(lmpc_real x, lmpc_real lo, lmpc_real hi)
{
    return x < lo ? lo : (x > hi ? hi : x);
}

/* x mod 1 in [0, 1), as numpy's % (fmod, shifted up for negative x) */
static lmpc_real wrap_phase(lmpc_real x)
{
    lmpc_real m = fmod(x, LMPC_R(1.0));
    return m < LMPC_R(0.0) ? m + LMPC_R(1.0) : m;
}

void lmpc_policy(const lmpc_real obs[LMPC_N_OBS], lmpc_real action[LMPC_N_ACT])
{
    lmpc_real s[LMPC_N_OBS];
    int i, j;
    for (j = 0; j < LMPC_N_OBS; ++j) {
        s[j] = (obs[j] - OBS_MEAN[j]) / OBS_STD[j];
    }
    for (i = 0; i < LMPC_N_ACT; ++i) {
        lmpc_real acc = LMPC_R(0.0);
        for (j = 0; j < LMPC_N_OBS; ++j) {
            acc += POLICY_M[i][j] * s[j];
        }
        action[i] = clip(ACT_NOMINAL[i] + ACT_SCALE[i] * acc, ACT_LOW[i], ACT_HIGH[i]);
    }
}

void lmpc_pd_torque(const lmpc_real q_target[LMPC_N_JOINTS], const lmpc_real q[LMPC_N_JOINTS],
                    const lmpc_real qdot[LMPC_N_JOINTS], lmpc_real tau[LMPC_N_JOINTS])
{
    int j;
    for (j = 0; j < LMPC_N_JOINTS; ++j) {
        tau[j] = clip(PD_KP[j] * (q_target[j] - q[j]) - PD_KD[j] * qdot[j], TAU_LOW[j],
                      TAU_HIGH[j]);
    }
}
"""

_SOURCE_TAIL = r"""
void lmpc_control_ex(lmpc_state *st, const lmpc_real sensors[LMPC_N_SENSORS],
                     const int contact[LMPC_N_LEGS], lmpc_real q_target[LMPC_N_JOINTS],
                     lmpc_real obs[], lmpc_real action[])
{
    lmpc_real o[LMPC_N_OBS], a[LMPC_N_ACT];
    int i;
    robot_support_update(st, sensors, contact);
    robot_observe(st, sensors, o);
    lmpc_policy(o, a);
    lmpc_joint_targets(a, st->phase, sensors[LMPC_S_PITCH], st->support_pitch, q_target);
    st->phase = wrap_phase(st->phase + PHASE_STEP);
    if (obs != NULL) {
        for (i = 0; i < LMPC_N_OBS; ++i) obs[i] = o[i];
    }
    if (action != NULL) {
        for (i = 0; i < LMPC_N_ACT; ++i) action[i] = a[i];
    }
}

void lmpc_control(lmpc_state *st, const lmpc_real sensors[LMPC_N_SENSORS],
                  const int contact[LMPC_N_LEGS], lmpc_real q_target[LMPC_N_JOINTS])
{
    lmpc_control_ex(st, sensors, contact, q_target, NULL, NULL);
}
"""


def _c_string(s: str) -> str:
    """`s` safe inside a C string literal and a C comment."""
    return re.sub(r"[^A-Za-z0-9 _.,:+=-]", "_", s)


def pd_constants(model) -> dict[str, np.ndarray]:
    """Per-actuator PD gains and torque limits of a MuJoCo model's general actuators.

    MuJoCo's affine actuator: tau = gain * ctrl + b0 + b1 q + b2 qdot with gain = kp,
    b1 = -kp, b2 = -kd, clamped to forcerange, i.e. kp (q* - q) - kd qdot.
    """
    kp = np.asarray(model.actuator_gainprm[:, 0], np.float64)
    if not np.allclose(-model.actuator_biasprm[:, 1], kp) or np.any(model.actuator_biasprm[:, 0]):
        raise ValueError("the model's actuators are not the PD law kp (q* - q) - kd qdot")
    return {
        "kp": kp,
        "kd": np.asarray(-model.actuator_biasprm[:, 2], np.float64),
        "tau_low": np.asarray(model.actuator_forcerange[:, 0], np.float64),
        "tau_high": np.asarray(model.actuator_forcerange[:, 1], np.float64),
    }


def sensor_layout(robot) -> tuple[tuple[str, int, str, str], ...]:
    """The flat sensor vector's blocks (key, size, unit, doc) for `robot`."""
    if robot.name not in _ROBOT_PARTS:
        raise ValueError(f"no C code generator for robot {robot.name!r}")
    return _ROBOT_PARTS[robot.name](robot, None).sensors


def generate(robot, params, name: str = "policy", model=None) -> CSource:
    """Header and source of the controller for `robot` with policy `params` (numpy arrays:
    M, mu, sigma, a0, scale, low, high), constants from the robot's MuJoCo `model`."""
    from lmpc_jax import __version__

    if robot.name not in _ROBOT_PARTS:
        raise ValueError(
            f"no C code generator for robot {robot.name!r}; have: {', '.join(_ROBOT_PARTS)}"
        )
    model = robot.load_model() if model is None else model
    parts = _ROBOT_PARTS[robot.name](robot, model)
    p = {k: np.asarray(params[k], np.float64) for k in ("M", "mu", "sigma", "a0", "scale")}
    p["low"] = np.asarray(params["low"], np.float64)
    p["high"] = np.asarray(params["high"], np.float64)
    if p["M"].shape != (robot.n_act, robot.n_obs):
        raise ValueError(
            f"policy M has shape {p['M'].shape}, expected {(robot.n_act, robot.n_obs)}"
        )
    pd = pd_constants(model)
    if pd["kp"].shape[0] != len(robot.joint_names):
        raise ValueError("the model's actuators do not match the robot's joints")
    dt = robot.control_dt(model)
    n_sensors = sum(size for _, size, _, _ in parts.sensors)

    sensor_defines, sensor_doc, offset = [], [], 0
    for key, size, unit, doc in parts.sensors:
        sensor_defines.append(f"#define LMPC_S_{key.upper()} {offset} /* {unit}: {doc} */")
        last = f"..{offset + size - 1}" if size > 1 else ""
        sensor_doc.append(f" *   [{offset}{last}] {key} ({unit}): {doc}")
        offset += size

    def uniform(values) -> str:
        v = np.unique(values)
        return f"{v[0]:g}" if v.size == 1 else ", ".join(f"{x:g}" for x in values)

    common = {
        "HEADER_NAME": HEADER_NAME,
        "SOURCE_NAME": SOURCE_NAME,
        "VERSION": __version__,
        "POLICY_NAME": _c_string(name),
        "ROBOT": robot.name,
    }
    header = _fill(
        _HEADER,
        **common,
        POLICY_NAME_C=_c_string(name),
        ROBOT_DOC=parts.doc,
        SENSOR_DOC="\n".join(sensor_doc),
        N_OBS=robot.n_obs,
        N_ACT=robot.n_act,
        N_JOINTS=len(robot.joint_names),
        N_LEGS=robot.n_legs,
        N_SENSORS=n_sensors,
        CONTROL_DT=repr(dt),
        CONTROL_HZ=f"{1.0 / dt:g}",
        PD_HZ=f"{1.0 / float(model.opt.timestep):g}",
        GAIT_HZ=repr(float(robot.gait.frequency)),
        SENSOR_DEFINES="\n".join(sensor_defines),
        ROBOT_DEFINES="\n".join(f"#define {k} {v} /* {c} */" for k, v, c in parts.defines),
        STATE_FIELDS="".join(f"    {f}\n" for f in parts.state_fields),
        KP_DOC=uniform(pd["kp"]),
        KD_DOC=uniform(pd["kd"]),
        TAU_DOC=uniform(pd["tau_high"]),
    )
    source = (
        _fill(
            _SOURCE_HEAD,
            **common,
            TWO_PI=lit(2.0 * math.pi),
            ACT_NAMES=", ".join(robot.act_names),
            OBS_NAMES=", ".join(robot.obs_names),
            M=_mat(p["M"]),
            MU=_vec(p["mu"]),
            SIGMA=_vec(p["sigma"]),
            A0=_vec(p["a0"]),
            SCALE=_vec(p["scale"]),
            LOW=_vec(p["low"]),
            HIGH=_vec(p["high"]),
            KP=_vec(pd["kp"]),
            KD=_vec(pd["kd"]),
            TAU_LOW=_vec(pd["tau_low"]),
            TAU_HIGH=_vec(pd["tau_high"]),
            # the same product gait.advance evaluates: frequency * dt in doubles
            PHASE_STEP=lit(robot.gait.frequency * dt),
        )
        + parts.code
        + _SOURCE_TAIL
    )
    return CSource(header=header, source=source)


def write(out_dir: str, robot, params, name: str = "policy", model=None) -> tuple[str, str]:
    """Generate and write DIR/lmpc_controller.h and DIR/lmpc_controller.c; returns the paths."""
    src = generate(robot, params, name=name, model=model)
    if os.path.exists(out_dir) and not os.path.isdir(out_dir):
        raise FileExistsError(f"--out {out_dir!r} exists and is not a folder")
    os.makedirs(out_dir, exist_ok=True)
    paths = os.path.join(out_dir, HEADER_NAME), os.path.join(out_dir, SOURCE_NAME)
    for path, text in zip(paths, (src.header, src.source), strict=True):
        with open(path + ".tmp", "w") as f:
            f.write(text)
        os.replace(path + ".tmp", path)
    return paths


def find_compiler() -> str | None:
    """The system C compiler ($CC, cc, gcc or clang), or None."""
    for cand in (os.environ.get("CC"), "cc", "gcc", "clang"):
        if cand and shutil.which(cand):
            return shutil.which(cand)
    return None


def compile_shared(src_dir: str, out_path: str, real: str = "double", extra=()) -> str:
    """Compile DIR/lmpc_controller.c into a shared library (for ctypes); returns its path.

    real: "double" or "float", the lmpc_real type.
    """
    cc = find_compiler()
    if cc is None:
        raise RuntimeError("no C compiler found: install one (Debian: apt-get install gcc)")
    if real not in ("double", "float"):
        raise ValueError(f"real must be 'double' or 'float', got {real!r}")
    cmd = [
        cc,
        *CFLAGS,
        f"-DLMPC_REAL={real}",
        "-fPIC",
        "-shared",
        "-o",
        out_path,
        os.path.join(src_dir, SOURCE_NAME),
        *extra,
        "-lm",
    ]
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0:
        raise RuntimeError(f"compiling the generated C failed: {' '.join(cmd)}\n{r.stderr}")
    return out_path


def _state_type(n_legs: int, real):
    """The ctypes twin of `lmpc_state` (robots with extra state fields need their own)."""
    return type(
        "lmpc_state",
        (ctypes.Structure,),
        {
            "_fields_": [
                ("phase", real),
                ("support_pitch", real),
                ("contact", ctypes.c_int * n_legs),
            ]
        },
    )


class CController:
    """A compiled controller library, callable like `control.control_step`.

    `ctrl(robot, params, ctrl_state, s, dt) -> (q_target, ctrl_state, obs, action)`: the
    C state is loaded from and written back to the `ctrl_state` dict at every call, so the
    call is a pure function of its arguments, like the numpy one. `params` is ignored: the
    policy is compiled in.
    """

    def __init__(self, lib_path: str, robot, dt: float, real: str = "double"):
        self.robot = robot
        self.dt = float(dt)
        self.lib = ctypes.CDLL(os.path.abspath(lib_path))
        self._real = ctypes.c_double if real == "double" else ctypes.c_float
        self._np_real = np.float64 if real == "double" else np.float32
        self.layout = sensor_layout(robot)
        self.n_sensors = sum(size for _, size, _, _ in self.layout)
        nj, nl = len(robot.joint_names), robot.n_legs
        R = self._real
        self._State = _state_type(nl, R)
        self._st = self._State()
        self._sensors = (R * self.n_sensors)()
        self._contact = (ctypes.c_int * nl)()
        self._q = (R * nj)()
        self._obs = (R * robot.n_obs)()
        self._act = (R * robot.n_act)()
        ptr = ctypes.POINTER
        L = self.lib
        L.lmpc_control_ex.argtypes = [
            ptr(self._State),
            ptr(R),
            ptr(ctypes.c_int),
            ptr(R),
            ptr(R),
            ptr(R),
        ]
        L.lmpc_control_ex.restype = None
        L.lmpc_init.argtypes = [ptr(self._State)]
        L.lmpc_policy.argtypes = [ptr(R), ptr(R)]
        L.lmpc_joint_targets.argtypes = [ptr(R), R, R, R, ptr(R)]
        L.lmpc_pd_torque.argtypes = [ptr(R), ptr(R), ptr(R), ptr(R)]

    def _arr(self, values, n):
        a = (self._real * n)()
        a[:] = [float(v) for v in np.asarray(values, np.float64).ravel()]
        return a

    def flatten_sensors(self, s) -> np.ndarray:
        """robot.sensors(...) dict -> the flat sensor vector of the generated header."""
        return np.concatenate(
            [np.asarray(s[key], np.float64).reshape(size) for key, size, _, _ in self.layout]
        )

    def __call__(self, robot, params, ctrl_state, s, dt):
        if abs(float(dt) - self.dt) > 1e-12:
            raise ValueError(f"the C controller was generated for dt={self.dt} s, got {dt}")
        st = self._st
        st.phase = float(ctrl_state["phase"])
        st.support_pitch = float(ctrl_state["support_pitch"])
        st.contact[:] = [int(bool(c)) for c in np.asarray(ctrl_state["contact"])]
        self._sensors[:] = self.flatten_sensors(s).tolist()
        self._contact[:] = [int(bool(c)) for c in np.asarray(s["contact"])]
        self.lib.lmpc_control_ex(
            ctypes.byref(st), self._sensors, self._contact, self._q, self._obs, self._act
        )
        new_state = {
            **ctrl_state,
            "phase": np.asarray(st.phase, np.float64),
            "support_pitch": np.asarray(st.support_pitch, np.float64),
            "contact": np.asarray(list(st.contact), bool),
        }
        return (
            np.asarray(self._q[:], np.float64),
            new_state,
            np.asarray(self._obs[:], np.float64),
            np.asarray(self._act[:], np.float64),
        )

    def policy(self, obs) -> np.ndarray:
        """a = lmpc_policy(obs), (m,)."""
        out = (self._real * self.robot.n_act)()
        self.lib.lmpc_policy(self._arr(obs, self.robot.n_obs), out)
        return np.asarray(out[:], np.float64)

    def joint_targets(
        self, action, phase: float, pitch: float, support_pitch: float = 0.0
    ) -> np.ndarray:
        """q* = lmpc_joint_targets(action, phase, pitch, support_pitch), (nu,)."""
        nj = len(self.robot.joint_names)
        out = (self._real * nj)()
        self.lib.lmpc_joint_targets(
            self._arr(action, self.robot.n_act),
            float(phase),
            float(pitch),
            float(support_pitch),
            out,
        )
        return np.asarray(out[:], np.float64)

    def pd_torque(self, q_target, q, qdot) -> np.ndarray:
        """tau = lmpc_pd_torque(q*, q, qdot) (N m), (nu,)."""
        nj = len(self.robot.joint_names)
        out = (self._real * nj)()
        self.lib.lmpc_pd_torque(self._arr(q_target, nj), self._arr(q, nj), self._arr(qdot, nj), out)
        return np.asarray(out[:], np.float64)


def build(out_dir: str, robot, params, name: str = "policy", real: str = "double", model=None):
    """Generate, compile and load: a `CController` for `robot` with `params`."""
    model = robot.load_model() if model is None else model
    write(out_dir, robot, params, name=name, model=model)
    lib = compile_shared(out_dir, os.path.join(out_dir, f"liblmpc_controller_{real}.so"), real)
    return CController(lib, robot, robot.control_dt(model), real=real)
