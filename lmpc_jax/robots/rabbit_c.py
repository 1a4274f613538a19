"""Rabbit's part of the generated C controller (`lmpc_jax.codegen_c`): sensor layout,
planar 2R inverse kinematics, the support-plane estimate from both feet and the
observation. Every number comes from the description (RABBIT) and its controller."""

from __future__ import annotations

import inspect

from lmpc_jax.codegen_c import RobotParts, fill, lit, vec

CODE = r"""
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
#define LEVEL_FRACTION_NEG @LEVEL_NEG_LIT@ /* -level_fraction */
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

DOC = """\
 * Robot: Rabbit, planar five-link biped. Joint order (targets, torques, sensors):
 *   0 left_hip, 1 left_knee, 2 right_hip, 3 right_knee (rad; hinges about +y; 0 = leg
 *   straight down from the torso, positive swings the distal link backwards, a flexed
 *   knee is positive). Leg 0 = left, leg 1 = right, half a gait cycle apart.
 * Torso pitch: rotation about +y of the torso from upright, positive leaning forward
 *   (x forward, z up). Pitch rate: its time derivative (rad/s).
 * Contacts: nonzero while the foot touches the ground (a switch, or the foot's
 *   clearance above the terrain below @CLEARANCE_MM@ mm).
 * Observation: (torso pitch rad, pitch rate rad/s, support-plane pitch rad)."""


def c_parts(robot, model) -> RobotParts:
    """Rabbit's part of the generated C (`RobotSpec.c_generator`): its constants from the
    description, the controller's from robot.controller (`RabbitController`)."""
    from lmpc_jax import kinematics
    from lmpc_jax.world import sensors

    c = robot.controller
    l1, l2 = float(robot.kinematics["thigh"]), float(robot.kinematics["shin"])
    # the same margin and expressions as kinematics.ik_2r, evaluated in Python doubles
    margin = float(inspect.signature(kinematics.ik_2r).parameters["margin"].default)
    code = fill(
        CODE,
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
        LEVEL_NEG_LIT=lit(-c.level_fraction),
        SLOPE_FOLLOW_LIT=lit(c.slope_follow),
        SPACING_LIT=lit(c.min_contact_spacing),
        MAXSP_LIT=lit(c.max_support_pitch),
        OFFSETS=vec([i / robot.n_legs for i in range(robot.n_legs)]),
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
        doc=fill(DOC, CLEARANCE_MM=f"{sensors.CONTACT_CLEARANCE * 1000:g}"),
    )
