"""Rabbit: the planar five-link biped. Policy 3x3: (pitch, pitch rate, support pitch) ->
(step length, x-shift, z-shift); one ellipse, the legs half a cycle apart. The tuned
constants of its controller are `RabbitController`'s fields (RABBIT.controller)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from lmpc_jax import gait, kinematics
from lmpc_jax._xp import namespace
from lmpc_jax.robots import imu_calibration
from lmpc_jax.robots.base import (
    Behaviour,
    Controller,
    ExperimentDefaults,
    Gait,
    RewardWeights,
    RobotSpec,
    Termination,
)

THIGH = 0.40  # m
SHIN = 0.40  # m
GAIT = Gait(frequency=2.0, hip_height=0.72, swing_height=0.08)
#: the start pose's distance between the feet along x (m): left foot ahead, at phase 0
START_STEP = 0.1


def sensors(qpos, qvel, contact):
    """What the robot measures: torso pitch and rate (IMU), joint angles (encoders), foot
    contact switches (bool, (..., 2))."""
    return {
        "pitch": qpos[..., 2],
        "pitch_rate": qvel[..., 2],
        "q": qpos[..., 3:7],
        "contact": contact,
    }


def observe(s, ctrl_state):
    """s = (torso pitch (rad), pitch rate (rad/s), support-plane pitch (rad))."""
    xp = namespace(s["pitch"], ctrl_state["support_pitch"])
    return xp.stack([s["pitch"], s["pitch_rate"], ctrl_state["support_pitch"]], axis=-1)


def foot_targets(action, phase, swing_height: float = GAIT.swing_height):
    """Foot targets (x, z) of both legs in the gravity-aligned hip frame, (..., 2) each.
    swing_height: the ellipse's peak swing-foot lift h_sf (m)."""
    xp = namespace(action, phase)
    phases = gait.leg_phases(phase, 2)
    step_length = action[..., 0:1]
    x, z = gait.ellipse(phases, step_length, GAIT.hip_height, swing_height)
    xb, _, zb = gait.transform(x, z, xp.zeros_like(x), action[..., 1:2], 0.0, action[..., 2:3])
    return xb, zb


def feet_in_gravity_frame(s):
    """Both feet (x, z) relative to the hip in the gravity-aligned frame, (..., 2) each."""
    q = s["q"]
    x, z = kinematics.fk_2r(q[..., 0::2], q[..., 1::2], THIGH, SHIN)
    return kinematics.rotate_pitch(x, z, s["pitch"][..., None])


@dataclasses.dataclass(frozen=True)
class RabbitController(Controller):
    """Rabbit's controller: its tuned constants (fields) and laws (methods)."""

    #: fraction of the torso pitch by which the ellipse frame is kept level: 1 =
    #: gravity-aligned hip frame, 0 = torso frame. Below 1 the stance hips also push the
    #: torso upright.
    level_fraction: float = 0.9
    #: share of the estimated support slope by which the ellipse is sheared to follow it
    #: (z += slope_follow * x * tan(alpha)): the swing foot clears an incline's rise and the
    #: stance keeps its height above a slope. 0 = the paper's flat ellipse (shifts only).
    slope_follow: float = 0.5
    #: largest slope estimate accepted from foot contacts (rad)
    max_support_pitch: float = math.radians(30.0)
    #: the two contacts must be this far apart along x for a slope estimate (m)
    min_contact_spacing: float = 0.04
    #: online IMU pitch calibration (`calibrate`): rate of the pitch-offset estimate per
    #: m/s by which the kinematic speed falls short of speed_reference ((rad/s)/(m/s)).
    #: 0 = no speed integrator
    pitch_bias_gain: float = 0.0
    #: the speed the policy walks at on level ground with a true IMU (m/s)
    speed_reference: float = 0.65
    #: share of the way the speed estimate moves to the stance foot's kinematic speed per
    #: control step: a first-order filter (0.01 at 100 Hz: time constant about 1 s)
    speed_filter: float = 0.01
    #: 1 = read the offset at the first control step from the start pose, both feet on the
    #: level ground the robot starts on (the support-plane estimate assumes it too); 0 =
    #: no such reading. With pitch_bias_gain also 0 the calibration is off and the IMU's
    #: pitch is taken as it is (the paper's controller)
    level_start: float = 0.0
    #: with level_start = 1: the share of the level start's reading taken as the IMU
    #: bias. The reading is the IMU's bias plus the feet's apparent height difference
    #: from any encoder zero errors over their 0.1 m spacing (+-1 deg encoder errors make
    #: it 1.5 deg off, std, in the start pose), so less than 1 trades some IMU bias left
    #: (which the speed integrator takes off later) for less encoder error (a shrunk
    #: estimate); 1 = the whole reading
    level_weight: float = 1.0
    #: the speed integrator starts after the gait has sped up from standing (s)
    pitch_bias_delay: float = 2.0
    #: the speed integrator runs only while the support-plane estimate is within +-this
    #: (rad): a gait slows down on an incline without any bias
    pitch_bias_max_slope: float = math.radians(90.0)
    #: largest pitch offset estimated (rad)
    max_pitch_bias: float = math.radians(4.0)
    #: the kinematic speed is clipped to +-this before the filter (m/s)
    max_speed: float = 2.0
    #: with level_start = 1 (without it there is no stand): stand this long (s) in the
    #: start pose (the gait's phase held at 0, both feet down) before walking, and read
    #: the offset as the mean apparent slope of the feet's line over the second half of
    #: it, when the start's joint offsets have settled (a robot zeroing its IMU before it
    #: walks). 0 = no standing: one reading at the first step
    stand_time: float = 0.0
    #: while standing, the feet are held this far ahead of the start pose's (m): the whole
    #: robot's centre of mass is 3.4 cm ahead of the hip in the start pose, near the
    #: front foot (5 cm), and a stand with the feet under the hip tips forward over it
    #: within a second; with the feet 3.4 cm ahead it stands (measured)
    stand_shift: float = 0.0
    #: added to the gait's peak swing-foot lift h_sf (GAIT.swing_height, 0.08 m) (m): more
    #: clearance where an incline starts after a decline or a flat, where the swing foot
    #: otherwise strikes the rising ground early (falls cluster there). 0 = the paper's
    #: ellipse
    swing_lift: float = 0.0
    #: 1 = the support-plane estimate is also refreshed when a foot lands at the control
    #: step at which the other lifts (it was down at the step before: its encoders still
    #: give where it stood), not only when double support begins. A fast gait, and one
    #: climbing stairs, has too few double supports, and an estimate read across a riser
    #: (the feet on two treads) was then kept for the rest of the walk. 0 = only at double
    #: support (the paper's estimate)
    handover_update: float = 0.0
    #: share of the way the support-plane estimate moves to each new reading (1 = it is
    #: the reading). Below 1 it averages the alternating readings of stairs (a riser
    #: between the feet or not), at the cost of a lag where a slope starts
    support_filter: float = 1.0
    #: 1 = a landing updates the support-plane estimate only once confirmed: the reading
    #: (the kinematics at the landing) is taken at the next control step if the feet that
    #: landed still read down. One wrong contact reading (a bounce, a spurious closing in
    #: swing) is then not a landing; a true one is seen one step (10 ms) later. With
    #: foothold_memory = 1: a foot becomes planted only once its switch has read down at
    #: two steps in a row. 0 = every landing counts at once (the paper's estimate)
    landing_check: float = 0.0
    #: 1 = the support-plane estimate reads the chord from a landing foot to the other
    #: foot's remembered foothold (`foothold_update`): where that foot stood when it was
    #: last planted, carried along by leg odometry since. A landing then updates the
    #: estimate whether or not the other foot still reads down (a flight phase down a
    #: steep decline), and a foot becomes planted only when its switch reads down while
    #: the gait schedules its stance (or the last landing_window of its swing), so a
    #: spurious contact in mid-swing is no landing; it stays planted while the switch
    #: reads down. 0 = the chord through both feet now, at double support (the paper's
    #: estimate; handover_update, landing_check)
    foothold_memory: float = 0.0
    #: with foothold_memory = 1: the end share of a leg's swing (leg phase) in which a
    #: contact counts as a landing (an early landing on an incline); after it the foot
    #: is expected down
    landing_window: float = 0.15
    #: with foothold_memory = 1: a foothold is used for this many control steps after its
    #: foot was last planted (a flight phase down a steep decline lasts 3-7)
    foothold_steps: float = 8.0
    #: weight of the gyro-propagated estimate in a complementary filter of the IMU pitch
    #: (state pitch_filtered): pitch <- a (last + rate dt) + (1 - a) reading, rate the mean
    #: of this step's and the last step's pitch_rate (state pitch_rate_last), taken
    #: before every other use of the pitch. Noise on the IMU's angle goes into the
    #: policy's input and into the ellipse frame's levelling; the gyro's rate is the
    #: cleaner channel. 0 = the reading as it is (the paper's input)
    imu_filter: float = 0.0
    #: step length added per m/s by which the fast speed estimate exceeds
    #: overspeed_threshold (s): a forward push speeds the robot up faster than the
    #: policy's pitch feedback lengthens the step (the step length saturates, the torso
    #: pitches on), so the step grows with the excess speed itself; a Raibert-like
    #: capture step, added after the policy's action limits. 0 = off (the paper's gait)
    overspeed_step: float = 0.0
    #: the speed (m/s) above which overspeed_step acts: above the gait's own pace, so
    #: that an unpushed walk is not changed by it
    overspeed_threshold: float = 0.9
    #: share of the way the fast speed estimate (state `speed_fast`) moves to the
    #: planted feet's kinematic speed per control step (0.2 at 100 Hz: a time constant
    #: of about 0.05 s; the calibration's speed_filter is 1 s, too slow for a push)
    fast_speed_filter: float = 0.2

    def joint_targets(self, action, phase, s):
        """Joint targets q* (rad), (..., 4) ordered left hip, left knee, right hip, right
        knee.

        The ellipse lives in a gravity-aligned frame at the hip, sheared by slope_follow of
        the estimated support slope (s["ctrl"]["support_pitch"], when given); it is rotated
        into the torso frame by level_fraction of the measured pitch before the 2R inverse
        kinematics.
        """
        xp = namespace(action, phase, s["pitch"])
        if self.overspeed_step != 0.0 and "ctrl" in s:  # a constant: off, bit for bit
            over = xp.maximum(s["ctrl"]["speed_fast"] - self.overspeed_threshold, 0.0)
            step = action[..., 0:1] + self.overspeed_step * over[..., None]
            action = xp.concatenate([step, action[..., 1:]], axis=-1)
        xb, zb = foot_targets(action, phase, GAIT.swing_height + self.swing_lift)
        if "ctrl" in s:
            zb = zb + self.slope_follow * xb * xp.tan(s["ctrl"]["support_pitch"])[..., None]
        lean = self.level_fraction * s["pitch"][..., None]
        if "standing" in s:
            # standing before the walk (`calibrate`): the start pose, held in the torso
            # frame whatever the policy says, so that the hips keep the torso upright on
            # the two planted legs
            stand = s["standing"][..., None]
            half = 0.5 * START_STEP
            xb = xp.where(stand, xp.asarray([half, -half]) + self.stand_shift + 0.0 * xb, xb)
            zb = xp.where(stand, -GAIT.hip_height + 0.0 * zb, zb)
            lean = xp.where(stand, 0.0 * lean, lean)
        xt, zt = kinematics.rotate_pitch(xb, zb, -lean)
        q_hip, q_knee = kinematics.ik_2r(xt, zt, THIGH, SHIN)
        return xp.stack([q_hip[..., 0], q_knee[..., 0], q_hip[..., 1], q_knee[..., 1]], axis=-1)

    def check(self) -> None:
        """Every constant in range (ValueError, one line, otherwise)."""
        ranges = {
            "level_fraction": (0.0, 1.0, "in [0, 1]"),
            "slope_follow": (0.0, 1.0, "in [0, 1]"),
            "max_support_pitch": (0.0, 0.5 * math.pi, "in [0, pi/2] rad"),
            "min_contact_spacing": (0.0, 0.5, "in [0, 0.5] m"),
            "speed_reference": (-5.0, 5.0, "in [-5, 5] m/s"),
            "level_start": (0.0, 1.0, self.SWITCH),
            "level_weight": (0.0, 1.0, "in [0, 1]"),
            "pitch_bias_gain": (0.0, 1.0, "in [0, 1] (rad/s)/(m/s)"),
            "speed_filter": (0.0, 1.0, "in [0, 1]"),
            "pitch_bias_delay": (0.0, 60.0, "in [0, 60] s"),
            "pitch_bias_max_slope": (0.0, 0.5 * math.pi, "in [0, pi/2] rad"),
            "max_pitch_bias": (0.0, math.radians(20.0), "in [0, 0.349] rad (20 deg)"),
            "max_speed": (0.0, 20.0, "in [0, 20] m/s"),
            "stand_time": (0.0, 10.0, "in [0, 10] s"),
            "stand_shift": (-0.2, 0.2, "in [-0.2, 0.2] m"),
            "swing_lift": (-0.05, 0.1, "in [-0.05, 0.1] m"),
            "handover_update": (0.0, 1.0, self.SWITCH),
            "landing_check": (0.0, 1.0, self.SWITCH),
            "imu_filter": (0.0, 0.99, "in [0, 0.99]"),
            "support_filter": (0.01, 1.0, "in [0.01, 1]"),
            "overspeed_step": (0.0, 1.0, "in [0, 1] s"),
            "overspeed_threshold": (0.0, 5.0, "in [0, 5] m/s"),
            "fast_speed_filter": (0.01, 1.0, "in [0.01, 1]"),
            "contact_debounce": self.DEBOUNCE,
            "foothold_memory": (0.0, 1.0, self.SWITCH),
            "landing_window": (0.0, 0.5, "in [0, 0.5] (leg phase)"),
            "foothold_steps": (0.0, 100.0, "in [0, 100] control steps"),
        }
        self.check_ranges(ranges)
        if self.foothold_memory and self.handover_update:
            raise ValueError(
                "controller constant foothold_memory=1.0 replaces handover_update: set "
                "handover_update to 0"
            )

    @property
    def calibrates(self) -> bool:
        hooks = (self.pitch_bias_gain, self.level_start, self.overspeed_step, self.imu_filter)
        return any(v != 0.0 for v in hooks)

    def calibrate(self, ctrl_state, s, dt: float):
        """The IMU pitch with the estimated offset removed, and the estimates updated.

        A constant IMU pitch bias acts like a lean: the gait walks faster or slower than
        on a true IMU (about 0.17 m/s per degree), and falls on inclines. The estimate:

        - level start (level_start = 1): the robot starts on level ground, both feet
          down, so the line joining the feet is level, and its apparent slope in the IMU's
          gravity frame is the bias. Read at the first step; with stand_time > 0 the robot
          first stands (phase held at 0) and the reading is the mean over the second half
          of the stand, after the start pose has settled; level_weight of it is taken
          (encoder zero errors spoil the reading too). (Later touchdowns are not used:
          a lifting foot that the contact switch still reports spoils them, measured.)
        - walking (pitch_bias_delay s after the stand): an integrator on the speed error.
          Speed from the kinematics of the feet in contact now and at the last step
          (encoders and the corrected pitch; no velocity sensor), low-pass filtered; the
          offset moves by pitch_bias_gain x (speed_reference - speed) per second.

        The offset stays within +-max_pitch_bias. With overspeed_step > 0 the same
        kinematic speed also feeds a fast estimate (state speed_fast, fast_speed_filter of
        the way per step), read by `joint_targets`. With imu_filter > 0 the pitch read is
        first the complementary filter's (state pitch_filtered), for every use after it.
        Off (no change) when level_start, pitch_bias_gain, overspeed_step and imu_filter
        are all 0. dt: control period (s).
        """
        if not self.calibrates:
            return ctrl_state, s
        xp = namespace(s["pitch"], ctrl_state["pitch_offset"], s["q"])
        # the stand belongs to the level start's reading: without level_start, no stand
        stand_time = self.stand_time if self.level_start != 0.0 else 0.0
        clock = ctrl_state["clock"]
        if self.imu_filter != 0.0:  # the complementary filter, from the first reading
            a = self.imu_filter
            # the gyro's rate over the last control period: the trapezoid of its two
            # samples (the last step's alone lags an impact's jump by a whole step)
            rate = 0.5 * (ctrl_state["pitch_rate_last"] + s["pitch_rate"])
            last = ctrl_state["pitch_filtered"] + rate * dt
            pitch = xp.where(clock > 0.0, a * last + (1.0 - a) * s["pitch"], s["pitch"])
            s = {**s, "pitch": pitch}
        offset = ctrl_state["pitch_offset"]
        # level start: in the start pose (both feet down) the apparent slope of the line
        # through both feet, with the raw IMU pitch, is the bias
        q = s["q"]
        fx, fz = kinematics.fk_2r(q[..., 0::2], q[..., 1::2], THIGH, SHIN)  # torso frame
        x, z = kinematics.rotate_pitch(fx, fz, s["pitch"][..., None])
        dx = x[..., 0] - x[..., 1]
        level = (
            (self.level_start > 0.0)
            & xp.all(s["contact"], axis=-1)
            & (xp.abs(dx) > self.min_contact_spacing)
        )
        slope = xp.arctan((z[..., 0] - z[..., 1]) / xp.where(level, dx, 1.0))
        reading = -self.level_weight * slope  # (exactly -slope at the default 1)
        offset = imu_calibration.stand_mean(offset, reading, level, clock, stand_time, dt)
        standing = clock < stand_time
        s = {**s, "pitch": s["pitch"] - offset, "standing": standing}
        x, _ = kinematics.rotate_pitch(fx, fz, s["pitch"][..., None])
        # walking: a foot counts when it was in contact at the last step and still is
        planted = xp.where(s["contact"] & ctrl_state["contact"], 1.0, 0.0)
        n_planted = xp.sum(planted, axis=-1)
        started = clock > stand_time
        speed = -xp.sum((x - ctrl_state["feet_x"]) * planted, axis=-1) / xp.maximum(n_planted, 1.0)
        speed = xp.clip(speed / dt, -self.max_speed, self.max_speed)
        v = ctrl_state["velocity"][..., 0]
        moving = xp.where(started & (n_planted > 0.0), 1.0, 0.0)  # (both filters' gate)
        v = v + self.speed_filter * moving * (speed - v)
        walking = xp.where(
            (clock < stand_time + self.pitch_bias_delay)
            | (xp.abs(ctrl_state["support_pitch"]) > self.pitch_bias_max_slope),
            0.0,
            1.0,
        )
        offset = offset + walking * (dt * self.pitch_bias_gain) * (self.speed_reference - v)
        state = {
            **ctrl_state,
            # standing: the gait's phase is held at 0 (both feet down) until stand_time
            "phase": imu_calibration.hold_phase(ctrl_state["phase"], standing),
            "velocity": xp.stack([v, xp.zeros_like(v)], axis=-1),
            "pitch_offset": xp.clip(offset, -self.max_pitch_bias, self.max_pitch_bias),
            "feet_x": x,
            "clock": xp.minimum(clock + dt, stand_time + self.pitch_bias_delay + dt),
        }
        if self.imu_filter != 0.0:
            state["pitch_filtered"] = pitch
            state["pitch_rate_last"] = s["pitch_rate"]
        if self.overspeed_step != 0.0:  # a constant: off, every walk is bit for bit without it
            fast = ctrl_state["speed_fast"]
            state["speed_fast"] = fast + self.fast_speed_filter * moving * (speed - fast)
        return state, s

    def support_update(self, ctrl_state, s, touchdown):
        """Support-plane pitch from forward kinematics of the last two foot contacts.

        When double support begins (a foot lands while the other is still on the ground),
        the slope of the line joining the two contact points, in the gravity frame, is the
        support-plane pitch (positive uphill); with handover_update = 1 also when a foot
        lands at the step at which the other lifts. The estimate moves support_filter of
        the way to that reading. Kept when the feet are too close along x to tell
        (stepping in place) and between updates. With landing_check = 1 the new estimate
        (state support_next, from the kinematics at the landing) is taken at the next
        step, and only if the feet that landed (state landing) still read down.
        """
        if self.foothold_memory > 0.0:
            return self.foothold_update(ctrl_state, s)
        xp = namespace(s["q"], ctrl_state["support_pitch"])
        was = ctrl_state["contact"]  # the contact switches at the step before
        old = ctrl_state["support_pitch"]
        if self.landing_check > 0.0:  # the last step's landing, confirmed or not
            landing = ctrl_state["landing"]
            held = xp.any(landing, axis=-1) & ~xp.any(landing & ~s["contact"], axis=-1)
            old = xp.where(held, ctrl_state["support_next"], old)
        landed = s["contact"] & ~was
        touchdown = xp.all(s["contact"], axis=-1) & ~xp.all(was, axis=-1)
        if self.handover_update > 0.0:
            other_was = xp.stack([was[..., 1], was[..., 0]], axis=-1)
            touchdown = touchdown | xp.any(landed & other_was, axis=-1)
        x, z = feet_in_gravity_frame(s)
        dx = x[..., 0] - x[..., 1]
        dz = z[..., 0] - z[..., 1]
        ok = xp.abs(dx) > self.min_contact_spacing
        estimate = xp.arctan(dz / xp.where(ok, dx, 1.0))
        estimate = xp.clip(estimate, -self.max_support_pitch, self.max_support_pitch)
        update = touchdown & ok
        if self.support_filter != 1.0:  # (1: the reading itself, bit for bit)
            estimate = old + self.support_filter * (estimate - old)
        new = xp.where(update, estimate, old)
        if self.landing_check == 0.0:
            return {**ctrl_state, "support_pitch": new, "contact": s["contact"]}
        return {
            **ctrl_state,
            "support_pitch": old,
            "support_next": new,
            "landing": landed & update[..., None],
            "contact": s["contact"],
        }

    def foothold_update(self, ctrl_state, s):
        """Support-plane pitch from a landing foot and the other's remembered foothold.

        A foot becomes planted when its switch reads down while the gait schedules its
        stance (leg phase < 0.5) or the last landing_window of its swing (with
        landing_check = 1: reads down at two steps in a row, so one wrong reading is no
        landing; a true one is seen a step later), and stays planted while the switch
        reads down. Each foot's foothold
        (state foothold, (n_legs, 2): x, z in the gravity frame at the hip, m) is where
        it is while planted; once it lifts, the foothold is carried along by the hip's
        motion as the planted feet see it (their move since the last step; with none
        planted the last such move, state foot_motion). When exactly one foot lands
        (planted now, not at the last step: state planted) and the other was planted at
        most foothold_steps control steps ago (state foothold_age; odometry drifts, and
        a foot that reads open for long has not simply flown), the chord from the
        other's foothold to it gives the reading, which moves the estimate support_filter
        of the way, as at double support; kept when the feet are closer than
        min_contact_spacing along x. Shapes: feet and footholds (..., 2 legs, 2 (x, z)).
        """
        xp = namespace(s["q"], ctrl_state["support_pitch"])
        ph = gait.leg_phases(ctrl_state["phase"], 2)
        scheduled = (ph < 0.5) | (ph >= 1.0 - self.landing_window)
        was = ctrl_state["planted"]
        if self.landing_check > 0.0:  # a landing is confirmed by a second reading
            scheduled = scheduled & ctrl_state["contact"]
        planted = s["contact"] & (was | scheduled)
        x, z = feet_in_gravity_frame(s)
        feet = xp.stack([x, z], axis=-1)  # (..., 2 legs, 2)
        both = (planted & was)[..., None]
        n_both = xp.sum(xp.where(both, 1.0, 0.0), axis=-2)  # (..., 1)
        seen = xp.sum(xp.where(both, feet - ctrl_state["feet_last"], 0.0), axis=-2)
        motion = xp.where(n_both > 0.0, seen / xp.maximum(n_both, 1.0), ctrl_state["foot_motion"])
        carried = ctrl_state["foothold"] + motion[..., None, :]
        foothold = xp.where(planted[..., None], feet, carried)
        landed = planted & ~was
        # control steps since each foot was last planted (a foot never planted: 1e9)
        age = xp.where(planted, 0.0, ctrl_state["foothold_age"] + 1.0)
        # exactly one foot landed, and the other's foothold is recent enough
        recent = xp.all(age <= self.foothold_steps, axis=-1)
        one = (landed[..., 0] != landed[..., 1]) & recent
        # the landing foot now, the other at its foothold
        ends = xp.where(landed[..., None], feet, foothold)
        dx = ends[..., 0, 0] - ends[..., 1, 0]
        dz = ends[..., 0, 1] - ends[..., 1, 1]
        ok = xp.abs(dx) > self.min_contact_spacing
        estimate = xp.arctan(dz / xp.where(ok, dx, 1.0))
        estimate = xp.clip(estimate, -self.max_support_pitch, self.max_support_pitch)
        old = ctrl_state["support_pitch"]
        if self.support_filter != 1.0:
            estimate = old + self.support_filter * (estimate - old)
        return {
            **ctrl_state,
            "support_pitch": xp.where(one & ok, estimate, old),
            "contact": s["contact"],
            "planted": planted,
            "foothold_age": age,
            "foothold": foothold,
            "feet_last": feet,
            "foot_motion": motion,
        }


def torso_pose(qpos, qvel):
    """Hip position (m), torso angles (rad) and forward velocity (m/s) from the root joints."""
    xp = namespace(qpos)
    zero = xp.zeros_like(qpos[..., 0])
    return {
        "x": qpos[..., 0],
        "y": zero,
        "z": qpos[..., 1],
        "roll": zero,
        "pitch": qpos[..., 2],
        "yaw": zero,
        "vx": qvel[..., 0],
        "vy": zero,
    }


def initial_qpos(x, z_ground, slope, step_length=START_STEP):
    """Standing at phase 0 (left foot ahead) with both feet on a plane of the given slope."""
    xp = namespace(x, z_ground, slope)
    h = GAIT.hip_height
    fx = xp.stack([0.5 * step_length * xp.ones_like(x), -0.5 * step_length * xp.ones_like(x)], -1)
    fz = -h + fx * xp.tan(slope)[..., None]
    q_hip, q_knee = kinematics.ik_2r(fx, fz, THIGH, SHIN)
    zero = xp.zeros_like(x)
    return xp.stack(
        [x, z_ground + h, zero, q_hip[..., 0], q_knee[..., 0], q_hip[..., 1], q_knee[..., 1]],
        axis=-1,
    )


#: behaviours other than forward walking (`lmpc_jax.behaviours`), from a grid search of
#: the seed in the CPU runtime. Columns of the seed gains: (pitch, pitch rate, support
#: pitch); rows: (step length, x-shift, z-shift).
BEHAVIOURS = {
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

RABBIT = RobotSpec(
    name="rabbit",
    model_file="rabbit.xml",
    obs_names=("torso_pitch", "torso_pitch_rate", "support_pitch"),
    obs_units=("rad", "rad/s", "rad"),
    act_names=("step_length", "x_shift", "z_shift"),
    act_units=("m", "m", "m"),
    joint_names=("left_hip", "left_knee", "right_hip", "right_knee"),
    foot_sites=("left_foot", "right_foot"),
    patch_bodies=("left_patch", "right_patch"),
    n_substeps=5,
    gait=GAIT,
    nominal_action=np.array([0.10, 0.0, 0.0]),
    # exploration is isotropic in these units: 4 cm of step length, 2 cm of shift
    action_scale=np.array([0.04, 0.02, 0.02]),
    action_low=np.array([-0.5, -0.2, -0.12]),
    action_high=np.array([0.5, 0.2, 0.12]),
    # eqs. 1 and 4: l = l0 + K_l theta + K_ldot theta_dot; x' = K_x (theta - alpha) + ...;
    # z' = K_z alpha. Columns: pitch, pitch rate, support pitch.
    seed_gains=np.array(
        [
            [1.20, 0.05, 0.0],
            [0.00, 0.00, 0.0],
            [0.00, 0.00, 0.0],
        ]
    ),
    obs_scale=np.array([0.1, 0.5, 0.15]),
    obs_std_floor=np.array([0.01, 0.05, 0.02]),
    reward=RewardWeights(
        roll=45.0,
        pitch=45.0,
        yaw=35.0,
        height=200.0,
        velocity=5.0,
        progress=100.0,
        nominal_velocity=0.6,
    ),
    termination=Termination(
        max_abs_pitch=math.radians(35.0),
        max_abs_roll=math.radians(30.0),
        min_height=0.45,
        max_height=1.0,
    ),
    initial_height=GAIT.hip_height,
    foot_radius=0.02,
    # MuJoCo C: at most 4 touching at once (each point foot on up to two pieces)
    mjx_terrain_contacts=8,
    sensors=sensors,
    observe=observe,
    controller=RabbitController(),
    torso_pose=torso_pose,
    initial_qpos=initial_qpos,
    kinematics={"thigh": THIGH, "shin": SHIN},
    behaviours=BEHAVIOURS,
    experiments=ExperimentDefaults(
        train={
            "iterations": 40,
            "run_dir": "runs/rabbit",
            "ars": {"n_directions": 16, "tracks_per_direction": 2, "episode_seconds": 10.0},
        },
        # a coarse grid up to about 10 body weights (32 kg) per second of push
        push_forces_n=(5.0, 10.0, 20.0, 30.0, 40.0, 60.0, 80.0, 100.0, 130.0, 160.0)
        + (200.0, 250.0, 300.0, 400.0, 500.0, 650.0, 800.0, 1000.0),
        push_durations_s=(0.05, 0.1, 0.25, 0.5),
        push_phases=8,
        push_tests=(
            *(
                dict(
                    name=f"{fx:+g}N_0.25s_7deg",
                    track="0:1,7:30",
                    t=4.0,
                    fx=fx,
                    fy=0.0,
                    dur=0.25,
                    seconds=10.0,
                    claim="recovers by taking back-steps (Fig. 4 left/centre)",
                )
                for fx in (5.0, -5.0)
            ),
            dict(
                name="10N_impulse_flat",
                track="0:1",
                t=4.0,
                fx=10.0,
                fy=0.0,
                dur=0.1,
                seconds=10.0,
                claim="recovers from ~12 deg of torso pitch (Fig. 4 right)",
            ),
            dict(
                name="-100N_0.25s_7deg",
                track="0:1,7:30",
                t=4.0,
                fx=-100.0,
                fy=0.0,
                dur=0.25,
                seconds=10.0,
                claim="(not the paper's: a backward push large enough for back-steps)",
            ),
        ),
        slope_sweep_seconds=20.0,
        acceptance_min_distance_m=4.0,
        report_slope_walks=(("11 deg incline, plateau, decline", "0:1,11:3,0:2,-11:3,0:3"),),
        report_slope_claim="Fig. 3 left: Rabbit on an 11 deg track (incline, plateau, decline) "
        "keeps its torso regulated; slower up-slope, faster down-slope",
        report_matched_push_deg=12.0,
        paper_n_params="9 (3x3)",
    ),
)
