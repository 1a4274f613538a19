"""The Digit-like biped's controller (`DigitController`: tuned constants and control laws)
and gait. The policy's action per leg: step length, steering angle, x-, y-, z-shift; each
leg has its own ellipse, the legs half a cycle apart."""

from __future__ import annotations

import dataclasses
import math

from lmpc_jax import gait, kinematics
from lmpc_jax._xp import namespace
from lmpc_jax.robots import imu_calibration
from lmpc_jax.robots.base import Controller, Gait
from lmpc_jax.robots.digit_kinematics import (
    ANKLE_HEIGHT,
    HIP_Y,
    ankle_targets,
    ankles_from_encoders,
    leg_fk,
    leg_ik,
    level_to_pelvis,
    pelvis_to_level,
    stance_velocity,
)

GAIT = Gait(frequency=2.4177, hip_height=0.9297, swing_height=0.055)
N_PER_LEG = 5  #: step length, steering, x-, y-, z-shift


#: the start pose (`digit.initial_qpos`): the ankles 10 cm apart along x, left ahead, under
#: the hips, the soles flat (m)
START_STEP = 0.1


def stand_joints(fx, fz, plane_pitch):
    """Joint angles, a list of 12 arrays (...,) in joint order: the torso upright, the
    ankles at (fx, 0, fz) from the hips (pelvis frame, m, (..., 2) each: left, right) and
    the soles flat on a plane of pitch plane_pitch (rad, (..., 2))."""
    xp = namespace(fx, fz)
    hip_roll, q_hip, q_knee = leg_ik(fx, xp.zeros_like(fx), fz)
    zero = xp.zeros_like(hip_roll)
    a_pitch, a_roll = ankle_targets(hip_roll, q_hip, q_knee, zero, zero, plane_pitch, zero)
    joints = []
    for leg in (0, 1):
        joints += [hip_roll[..., leg], zero[..., leg], q_hip[..., leg], q_knee[..., leg]]
        joints += [a_pitch[..., leg], a_roll[..., leg]]
    return joints


def _per_leg(action, i):
    xp = namespace(action)
    return xp.stack([action[..., i], action[..., N_PER_LEG + i]], axis=-1)


@dataclasses.dataclass(frozen=True)
class DigitController(Controller):
    """Digit's controller: its tuned constants (fields) and laws (methods).

    The ellipse frame of each leg is levelled by a fraction of the measured torso roll and
    pitch (1: gravity-aligned, 0: fixed to the pelvis). The swing leg's is fully levelled,
    so the policy places the swing foot in the world frame; the stance leg's is partly
    levelled and its horizontal target is mostly the foot's actual position (stance_servo),
    so the stance hip servoes the torso upright (stiffness about (1 - stance_level) kp)
    instead of sweeping the foot along the ellipse's stance line. The settings ramp from
    one to the other over `ramp` of leg phase after touchdown and before lift-off.
    """

    #: share of the torso roll and pitch levelled out of the swing leg's ellipse frame
    swing_level: float = 0.948
    #: the same for the stance leg
    stance_level: float = 0.3459
    #: stance hip roll feedforward (rad, abduction positive), ramped in with the stance: the
    #: hip roll PD sags by about this much under the weight of the body over one leg, which
    #: rolled the torso +-2 deg towards the swing side every step
    stance_hip_roll: float = 0.03
    #: share of the stance leg's horizontal target taken from the foot's actual position
    stance_servo: float = 0.8122
    #: swing foot placement ahead of the hip per m/s of estimated forward velocity (s), and
    #: sideways per m/s of lateral velocity (0: the paper's controller, no velocity feedback)
    velocity_placement: float = 0.1573
    lateral_placement: float = 0.0
    #: added to velocity_placement (s) where the terrain sensor sees stairs (s["stairs"]
    #: = 1): each step down a riser turns its drop into forward speed, which the flat
    #: ground's placement does not brake. 0 = off
    stair_placement: float = 0.0
    #: added to velocity_placement (s) where the terrain sensor sees uneven ground
    #: (s["uneven"] = 1: a slope change near the torso, `terrain.kinks_near`): a longer
    #: placement slows the walk over bumps, rough ground and slope junctions, which a
    #: pace set for smooth ground trips on. 0 = off
    uneven_placement: float = 0.0
    #: width (leg phase) of the ramps between the stance and swing settings
    ramp: float = 0.08
    #: share of the measured torso roll and pitch the ankle targets compensate (1: the feet
    #: stay parallel to the support plane whatever the torso does; 0: they are parallel to
    #: it when the torso is upright and tilt with it otherwise, so the stance ankle also acts
    #: against torso tilt)
    ankle_level: float = 0.0
    #: share of the way the support-plane estimate moves to the terrain reading per control
    #: step (100 Hz): a first-order filter, time constant about 0.1 s
    support_filter: float = 0.0984
    #: fraction of the support pitch by which the ellipse is tilted along the slope
    ellipse_tilt: float = 0.0
    #: fraction of the support slope the ellipse's stance line follows (z += x tan(alpha)):
    #: at 0.5 m/s the swing foot otherwise stubs its toe on 14 deg inclines (issue 14)
    ellipse_shear: float = 1.0
    #: hip yaw per rad of steering angle at touchdown (0: hip yaw held, as in the paper's IK)
    yaw_steering: float = 0.3823
    #: ankle PD gains around touchdown: 7.5 % of nominal (the paper's ankle regulation)
    passive_ankle_gain: float = 0.075
    #: the ankles are nearly passive for leg phases in [1 - before, 1) and [0, after)
    passive_before: float = 0.04
    passive_after: float = 0.08

    #: stance hip-pitch lead (s): the stance hip's target leads by this x its rate, taken
    #: as the estimated forward velocity over the leg length (hip height - ankle height);
    #: it offsets the hip PD's damping torque kd q_dot (kd / kp = 0.053 s for the hip
    #: pitch), which otherwise leans the torso forward by about kd v / (L k_torso): 3 deg at
    #: 0.55 m/s (issue 14). 0.053 and 0.04 leaned trained policies back by 1.5 and 1.2
    #: deg; 0.03 was picked on flat and +-14 deg tracks (not the 15 deg acceptance walks)
    stance_hip_lead: float = 0.03
    #: share of the way the base velocity estimate moves to the stance legs' kinematic
    #: velocity per control step (100 Hz): a first-order filter, time constant about
    #: 0.04 s (`estimate_velocity`)
    velocity_filter: float = 0.2
    #: the kinematic velocity is clipped to +-this (m/s) before the filter
    max_velocity: float = 2.0
    #: where the support plane comes from (`support_update`): 0, perceived terrain; 1, the
    #: chord through both ankles when a foot lands (`contact_slope`, as Rabbit does); 2,
    #: the loaded soles (`sole_slope`); 1 and 2 are forward kinematics of the encoders and
    #: the IMU, no perception
    terrain_from_contacts: float = 0.0
    #: the ankles must be this far apart along x for a contact slope estimate (m)
    min_contact_spacing: float = 0.08
    #: largest slope accepted from foot contacts (rad, about 25 deg)
    max_contact_slope: float = 0.44
    #: the level-start IMU calibration (`calibrate`): 1 = the robot starts standing on
    #: level ground and reads the IMU's roll and pitch bias from its soles; 0 = off (the
    #: IMU is taken as it is)
    level_start: float = 0.0
    #: with level_start = 1: stand this long (s) before walking (the gait's phase held at
    #: 0), reading the bias as the mean over the stand's second half; 0 = one reading at
    #: the first step, spoilt by the start's joint offsets
    stand_time: float = 0.0
    #: while standing, the ankles are held this far ahead of the start pose's (m)
    stand_shift: float = 0.0
    #: largest IMU roll or pitch bias estimated (rad); also the largest terrain-sensor
    #: bias (terrain_level_start)
    max_imu_bias: float = math.radians(4.0)
    #: with level_start = 1: 1 = also read the terrain sensor's roll and pitch bias while
    #: standing (the start is level, so whatever plane it perceives there is its error,
    #: the mean over the stand's second half) and take it off every terrain reading
    #: (under the torso and under each foot); 0 = off (the readings as they are)
    terrain_level_start: float = 0.0
    #: with level_start and terrain_level_start = 1: a start on a slope (rad; 0 = off).
    #: Standing, the IMU-vs-soles reading is (ground slope + IMU bias) and the terrain
    #: sensor's (ground slope + its bias): only their biases' difference is known. Where
    #: the ground slope both imply (their common part) exceeds this, more than two
    #: sensors' biases make (each at most max_imu_bias), the start is taken as a slope
    #: of that size and it is taken off both readings (each then holds the mean of the two
    #: biases); below it the start is level, as without it (readings within max_imu_bias)
    slope_start: float = 0.0
    #: added to the gait's peak swing-foot lift h_sf (GAIT.swing_height, 0.055 m) (m):
    #: clearance for the swing sole where an incline starts. 0 = the tuned gait's
    #: ellipse
    swing_lift: float = 0.0
    #: fraction of the support plane's roll (cross-slope) the ellipses follow: each
    #: foot's height moves by its lateral distance from the torso origin x tan(roll), so
    #: the uphill foot is not driven into the ground nor the downhill one left short of it
    #: (as ellipse_shear does along the slope). 0 = off
    roll_shear: float = 0.0
    #: swing-foot lift per rad of perceived cross-slope (m/rad): h_sf grows by roll_lift
    #: x |support roll| (the estimate roll_shear follows), so the swing sole clears the
    #: uphill side of a cross-slope and the steps where two cross-slopes meet (a roll
    #: change at a junction is a step of y x (tan r1 - tan r2) off the centreline); 0 =
    #: off, and on ground without cross-slope the walk is the same either way
    roll_lift: float = 0.0
    #: incline lead (m per rad): on an incline steeper than incline_from, both ellipses
    #: move ahead by incline_lead x (support pitch - incline_from), so the feet land
    #: further ahead against the torso's backward pitch on steep inclines, while gentler
    #: slopes, short bumps and declines are walked as without it (a dead band, which a
    #: linear policy's support-pitch column cannot give). 0 = off
    incline_lead: float = 0.0
    #: where the incline lead starts (rad of perceived support pitch)
    incline_from: float = 0.0

    def check(self) -> None:
        """Every constant in range (ValueError, one line, otherwise)."""
        share = "in [0, 1]"
        ranges = {
            "swing_level": (0.0, 1.0, share),
            "stance_level": (0.0, 1.0, share),
            "stance_hip_roll": (-0.3, 0.3, "in [-0.3, 0.3] rad"),
            "stance_servo": (0.0, 1.0, share),
            "velocity_placement": (0.0, 1.0, "in [0, 1] s"),
            "lateral_placement": (0.0, 1.0, "in [0, 1] s"),
            "ramp": (0.01, 0.5, "in [0.01, 0.5] (leg phase)"),
            "ankle_level": (0.0, 1.0, share),
            "support_filter": (0.01, 1.0, "in [0.01, 1]"),
            "ellipse_tilt": (0.0, 1.0, share),
            "ellipse_shear": (0.0, 1.0, share),
            "yaw_steering": (0.0, 2.0, "in [0, 2]"),
            "passive_ankle_gain": (0.0, 1.0, share),
            "passive_before": (0.0, 0.5, "in [0, 0.5] (leg phase)"),
            "passive_after": (0.0, 0.5, "in [0, 0.5] (leg phase)"),
            "stance_hip_lead": (0.0, 0.2, "in [0, 0.2] s"),
            "velocity_filter": (0.0, 1.0, share),
            "max_velocity": (0.0, 20.0, "in [0, 20] m/s"),
            "terrain_from_contacts": (0.0, 2.0, "0 (perceived terrain), 1 or 2", (0.0, 1.0, 2.0)),
            "min_contact_spacing": (0.0, 0.5, "in [0, 0.5] m"),
            "max_contact_slope": (0.0, 0.5 * math.pi, "in [0, pi/2] rad"),
            "level_start": (0.0, 1.0, self.SWITCH),
            "terrain_level_start": (0.0, 1.0, self.SWITCH),
            "stand_time": (0.0, 10.0, "in [0, 10] s"),
            "stand_shift": (-0.2, 0.2, "in [-0.2, 0.2] m"),
            "max_imu_bias": (0.0, 0.349, "in [0, 0.349] rad (20 deg)"),
            "contact_debounce": self.DEBOUNCE,
            "slope_start": (0.0, 0.349, "in [0, 0.349] rad (20 deg)"),
            "swing_lift": (-0.04, 0.1, "in [-0.04, 0.1] m"),
            "roll_shear": (0.0, 1.0, "in [0, 1]"),
            "roll_lift": (0.0, 0.3, "in [0, 0.3] m/rad"),
            "incline_lead": (0.0, 0.5, "in [0, 0.5] m/rad"),
            "incline_from": (0.0, 0.61, "in [0, 0.61] rad (35 deg)"),
            "stair_placement": (0.0, 0.3, "in [0, 0.3] s"),
            "uneven_placement": (0.0, 0.3, "in [0, 0.3] s"),
        }
        self.check_ranges(ranges)

    @property
    def calibrates(self) -> bool:
        return self.level_start != 0.0

    @property
    def calibrates_slope_starts(self) -> bool:
        """Whether a start on a slope beyond slope_start is calibrated as a slope (it needs
        both the IMU and the terrain sensor's level-start readings)."""
        return self.calibrates and self.slope_start != 0.0 and self.terrain_level_start != 0.0

    def calibrate(self, ctrl_state, s, dt: float):
        """The IMU roll and pitch with the estimated bias removed, and the estimates
        updated (level_start = 1; off, no change, otherwise).

        Standing on level ground, a loaded sole lies flat, so gravity in the pelvis frame
        is the soles' normal, Rx(hip roll) Ry(hip pitch + knee + ankle pitch) Rx(ankle
        roll) e_z (encoders; hip yaw 0 in the start pose). Its roll and pitch, against
        the IMU's, are the bias: read at the first step with both feet down and, while
        the robot stands (stand_time), averaged over the stand's second half
        (`imu_calibration.stand_mean`); within +-max_imu_bias. The estimates are
        ctrl_state["roll_offset"] / ["pitch_offset"] (rad). With terrain_level_start the
        terrain sensor's roll and pitch read while standing are its bias, estimated the
        same way (ctrl_state["terrain_offset"], (..., 2): roll, pitch) and taken off the
        terrain readings. dt: control period (s).
        """
        if not self.calibrates:
            return ctrl_state, s
        xp = namespace(s["pitch"], s["q"], ctrl_state["pitch_offset"])
        q = s["q"]
        hr, ar = q[..., [0, 6]], q[..., [5, 11]]
        p = q[..., [2, 8]] + q[..., [3, 9]] + q[..., [4, 10]]
        ca = xp.cos(ar)
        nx = ca * xp.sin(p)
        ny = -xp.cos(hr) * xp.sin(ar) - xp.sin(hr) * ca * xp.cos(p)
        nz = -xp.sin(hr) * xp.sin(ar) + xp.cos(hr) * ca * xp.cos(p)
        # the torso's roll and pitch that put each sole flat: n = (-sin p, cos p sin r,
        # cos p cos r); averaged over both feet
        true_pitch = xp.mean(-xp.arcsin(xp.clip(nx, -1.0, 1.0)), axis=-1)
        true_roll = xp.mean(xp.arctan2(ny, nz), axis=-1)
        clock = ctrl_state["clock"]
        both = xp.all(s["contact"], axis=-1)
        args = (both, clock, self.stand_time, dt)
        read_pitch, read_roll = s["pitch"] - true_pitch, s["roll"] - true_roll
        if self.terrain_level_start != 0.0:
            read_terrain = xp.stack([s["terrain_roll"], s["terrain_pitch"]], axis=-1)
        if self.calibrates_slope_starts:  # constants
            # the ground's pitch and roll both readings imply: on a slope g the IMU-vs-soles
            # pitch reads -g + bias and the terrain sensor +g + bias; both roll readings +g
            g_pitch = 0.5 * (s["terrain_pitch"] - read_pitch)
            g_roll = 0.5 * (s["terrain_roll"] + read_roll)
            g_pitch = xp.where(xp.abs(g_pitch) > self.slope_start, g_pitch, 0.0)
            g_roll = xp.where(xp.abs(g_roll) > self.slope_start, g_roll, 0.0)
            read_pitch = read_pitch + g_pitch
            read_roll = read_roll - g_roll
            read_terrain = read_terrain - xp.stack([g_roll, g_pitch], axis=-1)
        pitch_off = imu_calibration.stand_mean(ctrl_state["pitch_offset"], read_pitch, *args)
        roll_off = imu_calibration.stand_mean(ctrl_state["roll_offset"], read_roll, *args)
        pitch_off = xp.clip(pitch_off, -self.max_imu_bias, self.max_imu_bias)
        roll_off = xp.clip(roll_off, -self.max_imu_bias, self.max_imu_bias)
        standing = clock < self.stand_time
        state = {
            **ctrl_state,
            "phase": imu_calibration.hold_phase(ctrl_state["phase"], standing),
            "pitch_offset": pitch_off,
            "roll_offset": roll_off,
            "clock": xp.minimum(clock + dt, self.stand_time + dt),
        }
        s = {**s, "pitch": s["pitch"] - pitch_off, "roll": s["roll"] - roll_off}
        if self.terrain_level_start != 0.0:  # a constant: off, bit for bit without it
            off = ctrl_state["terrain_offset"]
            off = imu_calibration.stand_mean(
                off, read_terrain, both[..., None], clock[..., None], self.stand_time, dt
            )
            off = xp.clip(off, -self.max_imu_bias, self.max_imu_bias)
            state = {**state, "terrain_offset": off}
            s = {
                **s,
                "terrain_roll": s["terrain_roll"] - off[..., 0],
                "terrain_pitch": s["terrain_pitch"] - off[..., 1],
                "foot_roll": s["foot_roll"] - off[..., 0:1],
                "foot_pitch": s["foot_pitch"] - off[..., 1:2],
            }
        return state, {**s, "standing": standing}

    def stance_weight(self, phase):
        """Per leg (..., 2): 1 through the stance (leg phase < 0.5), ramping to 0 over
        `ramp` of leg phase after touchdown and before lift-off, 0 in the swing."""
        xp = namespace(phase)
        ph = gait.leg_phases(phase, 2)
        return xp.clip(xp.minimum(ph, 0.5 - ph) / self.ramp, 0.0, 1.0) * (ph < 0.5)

    def estimate_velocity(self, velocity, s):
        """The base velocity estimate (m/s, heading frame), (..., 2), after one control
        step: from the stance legs' kinematics (`digit_kinematics.stance_velocity`: joint
        encoders and rates, gyro, IMU roll and pitch), averaged over the legs whose contact
        switch is closed, clipped to +-max_velocity and low-pass filtered (velocity_filter
        of the way per step). Held while no foot is in contact. (Weighting the legs by
        their stance phase as well made it worse: 0.47 instead of 0.49 m/s at a true 0.55
        m/s; the ankle of a loaded foot is not quite at rest.)"""
        xp = namespace(s["q"], velocity)
        gyro = (s["roll_rate"], s["pitch_rate"], s["yaw_rate"])
        vx, vy, _ = stance_velocity(s["q"], s["qd"], gyro, s["roll"], s["pitch"])
        w = xp.asarray(s["contact"], dtype=vx.dtype)
        n = xp.sum(w, axis=-1)
        safe = xp.where(n > 0.0, n, 1.0)  # weights sum to n: a weighted mean
        meas = xp.stack([xp.sum(w * vx, axis=-1) / safe, xp.sum(w * vy, axis=-1) / safe], -1)
        meas = xp.clip(meas, -self.max_velocity, self.max_velocity)
        gain = self.velocity_filter * (n > 0.0)[..., None]
        return velocity + gain * (meas - velocity)

    def contact_slope(self, ctrl_state, s):
        """Support-plane pitch (rad) from foot contacts: when double support begins, the
        slope of the chord through both ankles in the level frame (encoders, FK, IMU roll
        and pitch); the previous estimate otherwise, and while the ankles are closer than
        min_contact_spacing along x."""
        xp = namespace(s["q"], ctrl_state["support_pitch"])
        both = xp.all(s["contact"], axis=-1)
        landing = both & ~xp.all(ctrl_state["contact"], axis=-1)
        x, y, z = ankles_from_encoders(s["q"])
        x, _, z = pelvis_to_level(x, y, z, s["roll"][..., None], s["pitch"][..., None])
        dx = x[..., 0] - x[..., 1]
        dz = z[..., 0] - z[..., 1]
        ok = xp.abs(dx) > self.min_contact_spacing
        slope = xp.arctan(dz / xp.where(ok, dx, 1.0))
        slope = xp.clip(slope, -self.max_contact_slope, self.max_contact_slope)
        return xp.where(landing & ok, slope, ctrl_state["support_pitch"])

    def sole_slope(self, ctrl_state, s):
        """Support-plane pitch (rad) from the soles of the feet in contact: a loaded sole
        lies flat on the ground, so its pitch in the level frame, -(hip pitch + knee +
        ankle pitch) - torso pitch (encoders and IMU; hip roll neglected), is the ground's;
        the mean over the feet in contact, low-pass filtered (support_filter of the way per
        step); held while no foot is down."""
        xp = namespace(s["q"], ctrl_state["support_pitch"])
        q = s["q"]
        sole = -(q[..., [2, 8]] + q[..., [3, 9]] + q[..., [4, 10]]) - s["pitch"][..., None]
        w = xp.asarray(s["contact"], dtype=sole.dtype)
        n = xp.sum(w, axis=-1)
        mean = xp.sum(w * sole, axis=-1) / xp.where(n > 0.0, n, 1.0)
        mean = xp.clip(mean, -self.max_contact_slope, self.max_contact_slope)
        old = ctrl_state["support_pitch"]
        return old + self.support_filter * (n > 0.0) * (mean - old)

    def support_update(self, ctrl_state, s, touchdown):
        """The controller's estimates after one control step: the base velocity
        (`estimate_velocity`) and the support plane. The plane is read from the terrain
        under the torso (perception) and low-pass filtered: each control step moves the
        estimate support_filter of the way to the reading (1: the raw reading, which jumps
        where the torso crosses a slope change); or, with terrain_from_contacts = 1, the
        support pitch is the last contact chord (`contact_slope`), with 2 the filtered
        pitch of the loaded soles (`sole_slope`), and the roll 0 (tracks run along x; the
        estimates do not tell roll)."""
        k = self.support_filter
        # 1: the contact chord; 2: the loaded soles (a constant, not an array value)
        w = min(self.terrain_from_contacts, 1.0)
        fk = self.sole_slope if self.terrain_from_contacts > 1.5 else self.contact_slope
        pitch = ctrl_state["support_pitch"]
        roll = ctrl_state["support_roll"]
        read_pitch = pitch + k * (s["terrain_pitch"] - pitch)
        read_roll = roll + k * (s["terrain_roll"] - roll)
        return {
            **ctrl_state,
            "support_pitch": (1.0 - w) * read_pitch + w * fk(ctrl_state, s),
            "support_roll": (1.0 - w) * read_roll + w * 0.0 * roll,
            "contact": s["contact"],
            "velocity": self.estimate_velocity(ctrl_state["velocity"], s),
        }

    def foot_planes(self, s):
        """The planes under the feet for the ankle targets (rad), (..., 2) each: the
        perceived ones (s["foot_pitch"], s["foot_roll"]) or, with terrain_from_contacts,
        the support-plane estimate (s["ctrl"]) under both feet."""
        xp = namespace(s["foot_pitch"])
        w = min(self.terrain_from_contacts, 1.0)
        ctrl = s["ctrl"]
        est_pitch = xp.asarray(ctrl["support_pitch"])[..., None] + 0.0 * s["foot_pitch"]
        est_roll = xp.asarray(ctrl["support_roll"])[..., None] + 0.0 * s["foot_roll"]
        return (
            (1.0 - w) * s["foot_pitch"] + w * est_pitch,
            (1.0 - w) * s["foot_roll"] + w * est_roll,
        )

    def foot_targets(self, action, phase, support_pitch=0.0, support_roll=0.0):
        """Ankle targets (x, y, z) of both legs, (..., 2) each, in the level hip frame
        (heading of the torso, z up), from the ellipses (tilted by ellipse_tilt * support
        pitch and sheared along its pitch by ellipse_shear, across its roll by
        roll_shear; moved ahead on steep inclines by incline_lead; the swing lifted
        further on cross-slopes by roll_lift)."""
        xp = namespace(action, phase)
        phases = gait.leg_phases(phase, 2)
        lift = GAIT.swing_height + self.swing_lift
        if self.roll_lift != 0.0:  # a constant: off, the walk is bit for bit without it
            lift = lift + self.roll_lift * xp.abs(xp.asarray(support_roll))[..., None]
        x, z = gait.ellipse(phases, _per_leg(action, 0), GAIT.hip_height - ANKLE_HEIGHT, lift)
        alpha = xp.asarray(support_pitch)[..., None]
        x_shift = _per_leg(action, 2)
        if self.incline_lead != 0.0:  # a constant: off, the walk is bit for bit without it
            steep = xp.maximum(alpha - self.incline_from, 0.0 * alpha)
            x_shift = x_shift + self.incline_lead * steep
        xb, yb, zb = gait.transform(
            x, z, _per_leg(action, 1), x_shift, _per_leg(action, 3), _per_leg(action, 4)
        )
        xb, zb = kinematics.rotate_pitch(xb, zb, -self.ellipse_tilt * alpha)
        zb = zb + self.ellipse_shear * xb * xp.tan(alpha)
        beta = xp.asarray(support_roll)[..., None]
        zb = zb + self.roll_shear * (yb + xp.asarray(HIP_Y)) * xp.tan(beta)
        return xb, yb, zb

    def joint_targets(self, action, phase, s):
        """Joint targets q* (rad), (..., 12): per leg (left, right) hip roll, hip yaw, hip
        pitch, knee, ankle pitch, ankle roll.

        The ellipses live in the level hip frame; the stance foot's horizontal target is
        blended with its actual position (stance_servo); each leg's target is rotated into
        the pelvis frame by its share (swing_level / stance_level) of the measured torso
        roll and pitch before the leg IK.
        """
        xp = namespace(action, phase, s["pitch"])
        ctrl = s["ctrl"]
        x, y, z = self.foot_targets(action, phase, ctrl["support_pitch"], ctrl["support_roll"])
        w_st = self.stance_weight(phase)
        f = self.swing_level + (self.stance_level - self.swing_level) * w_st
        # the feet's actual positions (joint encoders, FK) in the level frame
        q = s["q"]
        xa, ya, za = leg_fk(q[..., [0, 6]], q[..., [2, 8]], q[..., [3, 9]], q[..., [1, 7]])
        xa, ya, _ = pelvis_to_level(xa, ya, za, s["roll"][..., None], s["pitch"][..., None])
        servo = self.stance_servo * w_st
        x = x + servo * (xa - x)
        y = y + servo * (ya - y)
        # foot placement from the estimated velocity (Raibert; the controller's state
        # estimate s["ctrl"]["velocity"]): the swing foot lands ahead of the hip by
        # velocity_placement x velocity (plus stair_placement x velocity where stairs
        # are perceived), sideways by lateral_placement x velocity
        w_sw = 1.0 - w_st
        v = ctrl["velocity"]
        placement = self.velocity_placement
        if self.stair_placement != 0.0:  # a constant: off, the walk is bit for bit without it
            placement = placement + self.stair_placement * s["stairs"][..., None]
        if self.uneven_placement != 0.0:  # a constant: off, bit for bit without it
            placement = placement + self.uneven_placement * s["uneven"][..., None]
        x = x + w_sw * placement * v[..., 0:1]
        y = y + w_sw * self.lateral_placement * v[..., 1:2]
        roll = f * s["roll"][..., None]
        pitch = f * s["pitch"][..., None]
        xt, yt, zt = level_to_pelvis(x, y, z, roll, pitch)
        # hip yaw: the swing foot turns to yaw_steering x its steering angle by touchdown
        # and back to 0 over the stance, which turns the pelvis (a locked hip yaw cannot
        # steer)
        w = 0.5 * (1.0 + xp.cos(gait.TWO_PI * gait.leg_phases(phase, 2)))
        yaw = self.yaw_steering * _per_leg(action, 1) * w
        hip_roll, q_hip, q_knee = leg_ik(xt, yt, zt, yaw)
        a_pitch, a_roll = ankle_targets(
            hip_roll,
            q_hip,
            q_knee,
            self.ankle_level * s["roll"][..., None],
            self.ankle_level * s["pitch"][..., None],
            *self.foot_planes(s),
        )
        hip_roll = hip_roll + self.stance_hip_roll * w_st * xp.asarray([1.0, -1.0])
        leg = GAIT.hip_height - ANKLE_HEIGHT
        q_hip = q_hip + w_st * self.stance_hip_lead * v[..., 0:1] / leg
        cols = []
        for leg in (0, 1):
            cols += [hip_roll[..., leg], yaw[..., leg], q_hip[..., leg], q_knee[..., leg]]
            cols += [a_pitch[..., leg], a_roll[..., leg]]
        targets = xp.stack(cols, axis=-1)
        if "standing" in s:
            # standing before the walk (`calibrate`): the start pose in the pelvis frame,
            # whatever the policy says
            half = 0.5 * START_STEP
            fx = xp.asarray([half, -half]) + self.stand_shift
            fz = -(GAIT.hip_height - ANKLE_HEIGHT) + 0.0 * fx
            stand = xp.stack(stand_joints(fx, fz, 0.0 * fx), axis=-1)
            targets = xp.where(s["standing"][..., None], stand + 0.0 * targets, targets)
        return targets

    def actuator_gain_scale(self, phase, s):
        """Factor on kp, kd per actuator (..., 12): the ankles of a leg drop to
        passive_ankle_gain for leg phases around touchdown (swing -> stance at phase 0), 1
        elsewhere."""
        xp = namespace(phase, s["pitch"])
        ph = gait.leg_phases(phase, 2)
        passive = (ph >= 1.0 - self.passive_before) | (ph < self.passive_after)
        ankle = xp.where(passive, self.passive_ankle_gain, 1.0)
        one = xp.ones_like(ankle)
        cols = []
        for leg in (0, 1):
            cols += [one[..., leg]] * 4 + [ankle[..., leg]] * 2
        return xp.stack(cols, axis=-1)
