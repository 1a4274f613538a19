"""What every robot description provides: a frozen dataclass of constants and callables."""

from __future__ import annotations

import dataclasses
import importlib
from collections.abc import Callable, Mapping
from importlib import resources

import numpy as np

from lmpc_jax._xp import namespace


def load_attr(target: str):
    """The object named by "package.module:ATTR" (imported on first use)."""
    module, _, attr = target.partition(":")
    return getattr(importlib.import_module(module), attr)


@dataclasses.dataclass(frozen=True)
class Controller:
    """Base of a robot's controller: a frozen dataclass whose fields are its tuned constants
    (floats) and whose methods are the control laws that read them. The constants are data
    of the description: `dataclasses.replace(robot, controller=dataclasses.replace(
    robot.controller, name=value))` is a working robot (numpy and JAX), and a policy file
    records them (`policy_file`).

    Methods (array-API generic: numpy on a robot, jax in training):

    - joint_targets(action, phase, sensors) -> q* (..., nu)
    - support_update(ctrl_state, sensors, touchdown) -> ctrl_state
    - actuator_gain_scale(phase, sensors) -> (..., nu) factor on the actuators' kp and kd
      for the coming control step (e.g. nearly passive ankles at touchdown); None (this
      class attribute) for fixed gains.
    - calibrate(ctrl_state, sensors, dt) -> (ctrl_state, sensors): online correction of
      the sensor readings (e.g. an IMU bias estimate) before the rest of the step sees
      them; the default changes nothing.
    """

    actuator_gain_scale = None

    #: the contact debounce (`debounce_contacts`): a switch's change of reading is taken
    #: only once it has held this many consecutive control steps (N readings: a true
    #: landing or lift-off is seen N - 1 steps late, a wrong reading shorter than N steps
    #: is not seen). 0 or 1 = every reading as it is (the paper's controller)
    contact_debounce: float = 0.0

    #: what contact_debounce allows (`check_ranges`)
    DEBOUNCE = (0.0, 10.0, "a whole number of steps in [0, 10]", tuple(map(float, range(11))))

    def debounce_contacts(self, ctrl_state, s):
        """(ctrl_state, s) with s["contact"] the debounced switches: each leg's contact is
        the previous step's (ctrl_state["contact"]) until the raw switch has read
        otherwise contact_debounce steps in a row (state contact_count, the run so far).
        A bouncing or spurious switch (a missed landing, a closing in swing) then neither
        starts a support-plane update nor drops a planted foot. Off (no change) below 2."""
        if self.contact_debounce < 2.0:
            return ctrl_state, s
        xp = namespace(s["pitch"], ctrl_state["contact_count"])
        raw = s["contact"]
        was = ctrl_state["contact"]
        differs = raw != was
        count = xp.where(differs, ctrl_state["contact_count"] + 1.0, 0.0)
        flip = count >= self.contact_debounce
        contact = xp.where(flip, raw, was)
        state = {**ctrl_state, "contact_count": xp.where(flip, 0.0, count)}
        return state, {**s, "contact": contact}

    @property
    def calibrates(self) -> bool:
        """Whether `calibrate` changes anything (an online calibration is on)."""
        return False

    def calibrate(self, ctrl_state, s, dt: float):
        """(ctrl_state, s) with the sensors corrected by the controller's own estimates;
        the base class corrects nothing. dt: control period (s)."""
        return ctrl_state, s

    def check(self) -> None:
        """Raise ValueError (one line naming the constant, its value and what is allowed)
        for constants outside their meaningful range; the base class checks nothing."""

    #: what a 0/1 switch allows (`check_ranges`)
    SWITCH = "0 (off) or 1 (on)"

    def check_ranges(self, ranges: dict) -> None:
        """ValueError (one line) for the first constant outside its range: ranges maps a
        field name to (low, high, what is allowed) or (low, high, what is allowed, the
        only values allowed); a switch (allowed == SWITCH) must be exactly 0 or 1."""
        for name, (lo, hi, allowed, *values) in ranges.items():
            v = getattr(self, name)
            exact = values[0] if values else (0.0, 1.0) if allowed == self.SWITCH else None
            if not lo <= v <= hi or (exact is not None and v not in exact):
                raise ValueError(f"controller constant {name}={v!r} is out of range: {allowed}")

    def joint_targets(self, action, phase, s):
        raise NotImplementedError

    def support_update(self, ctrl_state, s, touchdown):
        raise NotImplementedError

    def constants(self) -> dict[str, float]:
        """The tuned constants, field name -> value, in field order."""
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}


@dataclasses.dataclass(frozen=True)
class Behaviour:
    """What a behaviour (`lmpc_jax.behaviours`) changes in a robot description (None: keep
    the robot's own)."""

    nominal_action: tuple[float, ...] | None = None
    """a0 (robot's action units: m for Rabbit's step length and shifts)"""
    seed_gains: tuple[tuple[float, ...], ...] | None = None
    """K (m, n), physical units (m/rad, m s/rad, m/rad for Rabbit)"""
    nominal_velocity: float | None = None
    """v_nx of the reward's velocity kernel (m/s)"""
    progress: float | None = None
    """W, reward per metre of torso travel along +x (negative rewards going backwards)"""
    description: str = ""


@dataclasses.dataclass(frozen=True)
class Gait:
    """Constants of the semi-elliptical gait (Sec. III-C)."""

    frequency: float  #: gait cycles per second (Hz)
    hip_height: float  #: h_d, desired hip height above the support (m)
    swing_height: float  #: h_sf, peak swing-foot lift (m)


@dataclasses.dataclass(frozen=True)
class RewardWeights:
    """The paper's reward: Gaussian kernels exp(-w x^2) plus W * forward progress."""

    roll: float
    pitch: float
    yaw: float
    height: float
    velocity: float
    progress: float  #: W, per metre of torso travel along +x
    nominal_velocity: float  #: v_nx (m/s)
    #: optional kernel exp(-w y^2) on the lateral drift y (m) of a 3D robot; 0: no term
    lateral: float = 0.0


@dataclasses.dataclass(frozen=True)
class Termination:
    max_abs_pitch: float  #: rad
    max_abs_roll: float  #: rad
    min_height: float  #: hip height above the terrain (m)
    max_height: float  #: m


@dataclasses.dataclass(frozen=True)
class ExperimentDefaults:
    """A robot's settings of the experiments (`lmpc_jax.experiments`) and of `lmpc train
    ROBOT`: what a command uses when its flag is not given. Plain values only (this module
    must not import the training code, nor JAX)."""

    #: `lmpc train ROBOT`: overrides of `train.TrainConfig`'s defaults (robot= is the robot's
    #: name); a dict value sets fields of that nested config, e.g. {"ars": {"n_directions": 8}}
    train: dict = dataclasses.field(default_factory=dict)
    #: push-recovery sweep: increasing force magnitudes tried in each cell (N)
    push_forces_n: tuple[float, ...] = (20.0, 40.0, 60.0, 80.0, 100.0, 150.0, 200.0, 300.0)
    #: push-recovery sweep: push durations (s)
    push_durations_s: tuple[float, ...] = (0.1, 0.2, 0.3)
    #: push-recovery sweep: push start phases, equally spaced over one gait cycle
    push_phases: int = 4
    #: the paper's push tests: dicts of `push_recovery.PushTest`'s fields (name, track, t,
    #: fx, fy, dur, seconds, claim)
    push_tests: tuple[dict, ...] = ()
    #: slope sweep: lowest, highest slope and step between slopes (deg)
    slope_range_deg: tuple[float, float, float] = (-20.0, 20.0, 1.0)
    #: slope sweep: flat run-up lengths before the slope, one walk each (m)
    slope_run_ups_m: tuple[float, ...] = (0.5, 1.5, 3.0)
    #: slope sweep: length of the sloped segment (m, along the slope)
    slope_length_m: float = 5.0
    #: slope sweep: length of each walk (s)
    slope_sweep_seconds: float = 20.0
    #: acceptance: distance a 20 s walk must cover to pass (m)
    acceptance_min_distance_m: float = 4.0
    #: report, Fig. 3: the slope walks, (label, track)
    report_slope_walks: tuple[tuple[str, str], ...] = (("10 deg incline", "0:1,10:4,0:10"),)
    #: report, Fig. 3: the paper's claim of each slope walk ("{label}": the walk's label)
    report_slope_claim: str = "Fig. 3: on {label}: torso regulated"
    #: report, Fig. 4 right: also find the forward push whose peak torso pitch deviation
    #: reaches this many degrees (deg); None: no such push
    report_matched_push_deg: float | None = None
    #: report: the paper's number of policy parameters, e.g. "9 (3x3)"; "": not in the paper
    paper_n_params: str = ""
    #: behaviours experiment: behaviour name -> the shipped policy whose controller
    #: constants that behaviour's policy carries (e.g. the robust controller of a robot's
    #: trained policy); a behaviour not named: the description's own constants
    behaviour_controller: dict = dataclasses.field(default_factory=dict)
    #: behaviours experiment: constants changed from behaviour_controller's (name -> value),
    #: e.g. its level-start calibrations off: a behaviour may start on a slope (a backward
    #: walker does), which a level-start calibration reads as sensor bias
    behaviour_controller_changes: dict = dataclasses.field(default_factory=dict)
    #: robustness experiment: factor name -> values, replacing the generic grid of
    #: `lmpc_jax.experiments.robustness.FACTORS` for this robot; {}: the generic grids
    robustness_grids: dict = dataclasses.field(default_factory=dict)


@dataclasses.dataclass(frozen=True, eq=False)
class RobotSpec:
    """A robot: model file, joint map, observation/action spaces, gait, seed, reward."""

    name: str
    model_file: str  #: file name in the package's mjcf data
    obs_names: tuple[str, ...]
    obs_units: tuple[str, ...]
    act_names: tuple[str, ...]
    act_units: tuple[str, ...]
    joint_names: tuple[str, ...]  #: actuated joints, in actuator order
    foot_sites: tuple[str, ...]
    patch_bodies: tuple[str, ...]  #: mocap support patches, one per foot site
    n_substeps: int  #: physics steps per control step
    gait: Gait
    nominal_action: np.ndarray  #: a0 (m,), added to M s
    action_scale: np.ndarray  #: unit of the policy's output per action (m,): a = a0 + scale * M s
    action_low: np.ndarray  #: (m,)
    action_high: np.ndarray  #: (m,)
    seed_gains: np.ndarray  #: K (m, n) in physical units: a = a0 + K s
    obs_scale: np.ndarray  #: prior std of each observation (n,)
    obs_std_floor: np.ndarray  #: smallest std used to normalise (n,)
    reward: RewardWeights
    termination: Termination
    initial_height: float  #: hip height above the terrain at reset (m)
    foot_radius: float  #: contact sphere radius of the feet (m)
    sensors: Callable  #: (qpos, qvel, contact[, terrain]) -> dict of sensor arrays
    observe: Callable  #: (sensors, ctrl_state) -> obs (n,)
    #: the controller: its constants and laws (`Controller`); `joint_targets`,
    #: `support_update` and `actuator_gain_scale` below are its methods
    controller: Controller
    torso_pose: Callable  #: (qpos, qvel) -> dict(x, y, z, roll, pitch, yaw, vx, vy)
    initial_qpos: Callable  #: (x, z_ground, slope) -> qpos (nq,)
    kinematics: dict = dataclasses.field(default_factory=dict)
    #: True: `sensors` also takes `terrain=` (world.sensors.terrain_reading: the track's slope
    #: under the torso and under each foot), for robots that read the support plane from
    #: the terrain (perception) instead of estimating it from foot contacts.
    terrain_sensing: bool = False
    #: half-length (m, along x) of a flat sole: where a sole spans a kink of the track its
    #: support patch and the terrain reading under it are the plane it rests on
    #: (`terrain.support_plane`); 0 for point or round feet (the segment's plane).
    foot_half_length: float = 0.0
    #: half-width (m, along x) of the stretch of track under the torso whose chord is the
    #: perceived support plane (`terrain.support_plane`); 0: the slope right under it
    terrain_window: float = 0.0
    #: stair detection of the terrain perception (m): a riser (a vertical step of the
    #: track) within this distance of the torso along x, ahead or behind, reads as
    #: sensor "stairs" = 1 (`terrain.risers_near`); 0: no stair detection (no such sensor)
    stair_window: float = 0.0
    #: uneven-ground detection of the terrain perception: a slope or cross-slope change
    #: of at least uneven_min_change (rad) at a point of the track within uneven_window
    #: (m) of the torso along x, or a cross-slope of that much there, reads as sensor
    #: "uneven" = 1 (`terrain.kinks_near`);
    #: 0: no such sensor
    uneven_window: float = 0.0
    uneven_min_change: float = 0.0
    #: contacts MJX keeps on the real-geometry terrain (its per-geom layout,
    #: `world.terrain_window.geometry_model`): MJX makes a contact, and its constraint
    #: rows, for every pair of geoms it collides, touching or not, and its solver's cost
    #: follows them; this many, the most penetrating (MJX's max_contact_points), are as
    #: many as can touch at once (MuJoCo C, which keeps only the touching ones, finds at
    #: most half this many along walks over stairs, rough ground, bumps and
    #: cross-slopes: tests/test_terrain_geometry.py). 0: every pair's
    mjx_terrain_contacts: int = 0
    #: optional left-right mirror of the policy's spaces: (obs signs (n,), action
    #: permutation (m,), action signs (m,)). Mirroring the robot maps observation i to
    #: obs_signs[i] * s[i] and action j to act_signs[j] * a[perm[j]]; a mirror-symmetric
    #: policy satisfies K = P_a K P_s (see `ars.ARSConfig.mirror_symmetric`).
    mirror: tuple | None = None
    #: the MuJoCo body that carries the IMU and takes the pushes
    torso_body: str = "torso"
    #: settings of the behaviours (`lmpc_jax.behaviours`) other than forward walking:
    #: name -> Behaviour
    behaviours: Mapping[str, Behaviour] = dataclasses.field(default_factory=dict)
    #: the robot's settings of the experiments and of `lmpc train ROBOT`
    experiments: ExperimentDefaults = dataclasses.field(default_factory=ExperimentDefaults)

    @property
    def joint_targets(self) -> Callable:
        """(action, phase, sensors) -> q* (nu,): the controller's law."""
        return self.controller.joint_targets

    @property
    def support_update(self) -> Callable:
        """(ctrl_state, sensors, touchdown) -> ctrl_state: the controller's estimate."""
        return self.controller.support_update

    @property
    def actuator_gain_scale(self) -> Callable | None:
        """Optional (phase, sensors) -> (nu,) factor on the actuators' PD gains kp and kd
        for the coming control step; None: fixed gains."""
        return self.controller.actuator_gain_scale

    @property
    def n_obs(self) -> int:
        return len(self.obs_names)

    @property
    def n_act(self) -> int:
        return len(self.act_names)

    @property
    def n_legs(self) -> int:
        return len(self.foot_sites)

    def model_path(self) -> str:
        return str(resources.files("lmpc_jax.mjcf").joinpath(self.model_file))

    def load_model(self):
        import mujoco

        return mujoco.MjModel.from_xml_path(self.model_path())

    def control_dt(self, model) -> float:
        return float(model.opt.timestep) * self.n_substeps


def is_planar_model(model) -> bool:
    """True for a model without a free joint: its robot moves in the x-z plane only."""
    import mujoco

    return int(mujoco.mjtJoint.mjJNT_FREE) not in {int(t) for t in model.jnt_type}
