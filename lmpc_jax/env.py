"""The JAX environment: pure `reset(key, track) -> State` and `step(State, action) -> State`.

MJX physics substeps under one control step: the support patches follow the feet, the
actuators apply the joint PD law, optional pushes act on the torso. `State` is brax's
`State` (pipeline_state = mjx.Data), so the environment also serves brax's trainers
(see `BraxEnv`).

The environment's action is the policy's action (step length, shifts...); the gait, IK
and PD live inside the step, as on the robot.
"""

from __future__ import annotations

from lmpc_jax._mjx import mjx, put_model  # isort: skip  (first: silences MJX's prints)

import dataclasses

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from brax.envs.base import State

from lmpc_jax import control, terrain
from lmpc_jax.reward import reward_and_done
from lmpc_jax.world import actuators, contact, randomize, sensors, start
from lmpc_jax.world.pushes import MAX_PUSHES, push_rows_force


@dataclasses.dataclass(frozen=True, eq=False)
class LmpcEnv:
    """A robot on a batch-able terrain track, simulated in MJX."""

    robot: object
    model: mujoco.MjModel
    mjx_model: object
    foot_sites: np.ndarray
    patch_mocap: np.ndarray
    torso_body: int
    dt: float  #: control period (s)
    nominal: dict = dataclasses.field(default_factory=dict)  #: world.randomize.nominal_arrays
    #: terrain as real geometry (`create_geometry`): the window's box slots, mocap ids and
    #: geom ids (k,); None: support patches
    box_mocap: np.ndarray | None = None
    box_geoms: np.ndarray | None = None
    #: the per-geom layout (`create_geometry`'s per_geom > 0): the robot geoms touching the
    #: terrain (G,), each with per_geom boxes of its own, and their half-extent along x
    #: (`terrain_window.geom_half_extent`: w (G, 3), c (G,)); None: the window layout
    terrain_geoms: np.ndarray | None = None
    extent_w: np.ndarray | None = None
    extent_c: np.ndarray | None = None
    #: the per-geom layout's boxes of each geom (G,) (`terrain_window.geom_boxes`' b)
    geom_box_counts: tuple | None = None

    @classmethod
    def create_geometry(
        cls,
        robot,
        k: int | None = None,
        per_geom=None,
        tracks=None,
        impl: str = "jax",
    ):
        """The environment with the terrain as real geometry (world.terrain_window): every
        body collides with the track's pieces as boxes.

        tracks: the tracks it will simulate (breakpoints, one track or stacked, or a list
        of terrain.Track): the boxes are sized to cover their shortest pieces. per_geom
        (default: as the tracks need, `terrain_window.per_geom_boxes`; without tracks
        terrain_window.GEOM_BOXES, which covers pieces of about 0.2 m and more): each robot
        geom touching the terrain gets boxes of its own, the pieces under it (MJX collides
        every pair of geoms it may, each substep, so pairs are what cost); 0: a window of k
        boxes around the torso that every geom collides with, as MuJoCo C does (default
        `terrain_window.window_boxes` of the tracks; WINDOW_BOXES without). Both give the
        contacts of the static model of the whole track (tests/test_terrain_geometry)."""
        from lmpc_jax.world import terrain_window as tw

        pieces = None
        if tracks is not None:
            if isinstance(tracks, (list, tuple)):
                tracks = terrain.stack_tracks(list(tracks))
            pieces = tw.solid_pieces({key: np.asarray(v) for key, v in tracks.items()})
        if per_geom is None:
            if pieces is None:
                per_geom = tw.GEOM_BOXES
            else:  # the geoms' extents, from a model with a box each
                probe = tw.geometry_model(robot, per_geom=1)
                per_geom = tw.per_geom_boxes(
                    pieces, *tw.geom_half_extent(probe, tw.terrain_geoms(probe))
                )
        if np.any(np.asarray(per_geom) > 0):
            model = tw.geometry_model(robot, per_geom=per_geom)
        else:
            if k is None:
                k = tw.WINDOW_BOXES if pieces is None else tw.window_boxes(pieces)
            model = tw.geometry_model(robot, k)
        env = cls.create(robot, model, impl=impl)
        mocap, geoms = tw.slot_ids(env.model)
        env = dataclasses.replace(env, box_mocap=mocap, box_geoms=geoms)
        if tw.is_per_geom(env.model):
            g = tw.terrain_geoms(env.model)
            w, c = tw.geom_half_extent(env.model, g)
            counts = np.broadcast_to(np.asarray(per_geom, np.int64), (len(g),))
            env = dataclasses.replace(
                env,
                terrain_geoms=g,
                extent_w=w,
                extent_c=c,
                geom_box_counts=tuple(map(int, counts)),
            )
        return env

    @classmethod
    def create(cls, robot, model: mujoco.MjModel | None = None, impl: str = "jax"):
        """impl: the MJX implementation (jax, or warp on a GPU: `lmpc_jax._mjx`)."""
        model = robot.load_model() if model is None else model
        foot_sites = np.array(
            [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, n) for n in robot.foot_sites]
        )
        patch = np.array(
            [
                model.body_mocapid[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, n)]
                for n in robot.patch_bodies
            ]
        )
        torso = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, robot.torso_body)
        return cls(
            robot=robot,
            model=model,
            mjx_model=put_model(model, impl),  # on this process's device
            foot_sites=foot_sites,
            patch_mocap=patch,
            torso_body=int(torso),
            dt=robot.control_dt(model),
            nominal=randomize.nominal_arrays(model, robot),
        )

    @property
    def nu(self) -> int:
        """Number of actuated joints."""
        return int(self.model.nu)

    # -- physics ------------------------------------------------------------------
    def _place_window(self, m, d, track):
        """(model, data) with the terrain boxes placed: poses and sizes (the window around
        the torso, or each geom's own boxes under it)."""
        from lmpc_jax.world import terrain_window

        k = len(self.box_mocap)
        pieces = terrain_window.solid_pieces(track)
        if self.terrain_geoms is None:
            x_ref = d.xpos[self.torso_body, 0]
            pos, quat, size, _ = terrain_window.window(pieces, x_ref, k)
            x_ref = jnp.broadcast_to(x_ref, (k,))
        else:  # each geom's own boxes, under its reach along x
            g = self.terrain_geoms
            half = terrain_window.geom_reach(d.geom_xmat[g], self.extent_w, self.extent_c)
            b = self.geom_box_counts
            pos, quat, size, _ = terrain_window.geom_boxes(pieces, d.geom_xpos[g, 0], half, b)
            owner = np.repeat(np.arange(len(g)), np.broadcast_to(np.asarray(b), (len(g),)))
            x_ref = d.geom_xpos[g, 0][owner]  # each slot's geom
        # float32: kilometre-long boxes (the far flats) cut to the part around the robot
        pos, size = terrain_window.clip_long_boxes(pos, quat, size, x_ref)
        rbound, aabb = terrain_window.box_rbound_aabb(size, jnp)
        g = self.box_geoms
        m = m.replace(
            geom_size=m.geom_size.at[g].set(size.astype(m.geom_size.dtype)),
            geom_rbound=m.geom_rbound.at[g].set(rbound.astype(m.geom_rbound.dtype)),
            geom_aabb=m.geom_aabb.at[g].set(aabb.astype(m.geom_aabb.dtype)),
        )
        d = d.replace(
            mocap_pos=d.mocap_pos.at[self.box_mocap].set(pos),
            mocap_quat=d.mocap_quat.at[self.box_mocap].set(quat),
        )
        return m, d

    def _place_patches(self, d, track):
        if self.box_mocap is not None:  # real geometry: placed once per control step
            return d
        pos, quat = contact.patch_poses(self.robot, track, d.site_xpos[self.foot_sites, 0])
        return d.replace(
            mocap_pos=d.mocap_pos.at[self.patch_mocap].set(pos),
            mocap_quat=d.mocap_quat.at[self.patch_mocap].set(quat),
        )

    def _push(self, d, pushes):
        f = push_rows_force(pushes, d.time)
        xfrc = d.xfrc_applied.at[self.torso_body, :2].set(f)
        return d.replace(xfrc_applied=xfrc)

    def _sensors(self, d, track, rand=None):
        feet = d.site_xpos[self.foot_sites]
        offset = sensors.detect_offset(rand)
        return sensors.read_sensors(self.robot, track, d.qpos, d.qvel, feet, offset)

    def _sense(self, d, info, step):
        """(info, sensors) of the state d: in a randomised world (info["rand"]) corrupted
        and delayed by the world's sensor model (the delay lines live in info)."""
        s = self._sensors(d, info["track"], info.get("rand"))
        if "rand" not in info:
            return info, s
        line, s = sensors.measure(s, info["rand"], step, info["lines"]["contact"])
        return {**info, "lines": {**info["lines"], "contact": line}, "s": s}, s

    def _calibrate(self, info, ctrl, s):
        """The controller's online calibration (`Controller.calibrate`), first in every
        control step as in `control.control_step`: (info with the corrected reading kept
        for the step's actuation, ctrl, corrected s); unchanged without one."""
        if not self.robot.controller.calibrates:
            return info, ctrl, s
        ctrl, s = self.robot.controller.calibrate(ctrl, s, self.dt)
        return {**info, "s": s}, ctrl, s

    def _model_of(self, rand, scale):
        """The MJX model of a control step: the episode's model parameters (randomised
        world) and the actuators' kp and kd scaled by `scale` (nu,) and motor strength."""
        m = self.mjx_model
        if rand is not None:
            fields = randomize.model_fields(self.nominal, rand, jnp)
            m = m.replace(**fields)
            motor = jnp.broadcast_to(rand["motor_scale"], (self.nu,))
            scale = motor if scale is None else scale * motor
        return self._model_with_gains(scale, m)

    def _model_with_gains(self, scale, m=None):
        """The MJX model with the actuators' kp and kd multiplied by `scale` (nu,)."""
        m = self.mjx_model if m is None else m
        if scale is None:
            return m
        kp, bias = actuators.scaled_gains(*actuators.nominal_gains(m), scale)
        return m.replace(
            actuator_gainprm=m.actuator_gainprm.at[:, 0].set(kp),
            actuator_biasprm=m.actuator_biasprm.at[:, 1:3].set(bias),
        )

    # -- API ----------------------------------------------------------------------
    def reset(self, key, track, pushes=None, joint_noise=None, rand=None) -> State:
        """Start of an episode on `track` (breakpoint dict of jax arrays).

        The robot stands at x = 0 at phase 0. `key` perturbs the joints slightly
        (uniform +-world.start.JOINT_NOISE rad) unless `joint_noise` (nu,) gives the
        offsets. `pushes`: (MAX_PUSHES, 4) rows of (t, fx, fy, dur), unused rows with t = inf.
        `rand`: the episode's draw of a randomised world (`world.randomize.sample`), or
        None for the nominal world. The state's physics holds the positions (the bodies',
        geoms' and sites' poses: MJX kinematics); the first step computes the dynamics.
        """
        robot = self.robot
        track = jax.tree_util.tree_map(jnp.asarray, track)
        nu = self.model.nu
        if joint_noise is None:
            joint_noise = start.sample_joint_noise(key, (nu,))
        qpos = start.initial_qpos(robot, track, jnp.asarray(joint_noise), self.model.nq, nu)
        d = mjx.make_data(self.mjx_model)
        d = d.replace(qpos=qpos)
        # poses only (kinematics, twice: before and after placing the patches / window):
        # the placement and the sensors read nothing else, and the first step's forward
        # computes everything from qpos and qvel (a whole forward here costs seconds of
        # tracing in every episode program and changes no result)
        d = mjx.kinematics(self.mjx_model, d)
        d = self._place_patches(d, track)
        m = self.mjx_model
        if self.box_mocap is not None:
            m, d = self._place_window(m, d, track)
        d = mjx.kinematics(m, d)
        if pushes is None:
            pushes = jnp.zeros((MAX_PUSHES, 4)).at[:, 0].set(jnp.inf)
        ctrl = control.initial_state(robot.n_legs, xp=jnp)
        pose = robot.torso_pose(d.qpos, d.qvel)
        info = {
            "ctrl": ctrl,
            "track": track,
            "pushes": pushes,
            "x_start": pose["x"],
            "ctrl_steps": jnp.zeros((), jnp.int32),
        }
        if rand is not None:
            n_lat = rand["latency"].shape[-1] - 1
            n_con = rand["contact_delay"].shape[-1] - 1
            info["rand"] = rand
            info["lines"] = {
                "contact": sensors.delay_line(jnp.ones(robot.n_legs), n_con, jnp),
                "targets": sensors.delay_line(qpos[self.model.nq - nu :], n_lat, jnp),
            }
        info, s = self._sense(d, info, 0)
        info, ctrl, s = self._calibrate(info, ctrl, s)
        ctrl, obs = control.perceive(robot, ctrl, s, self.dt)
        info["ctrl"] = ctrl
        zero = jnp.zeros(())
        return State(
            pipeline_state=d,
            obs=obs,
            reward=zero,
            done=zero,
            metrics={"distance": zero, "fell": zero},
            info=info,
        )

    def step(self, state: State, action) -> State:
        """One control step with the policy's action (m,)."""
        robot, info = self.robot, state.info
        d0 = state.pipeline_state
        track = info["track"]
        rand = info.get("rand")
        # the reading at the end of the last step (a randomised world keeps it: its noise
        # and delays belong to that instant, and so does a calibrating controller: its
        # corrected reading); the nominal world reads the same state again
        s = info["s"] if "s" in info else self._sensors(d0, track)
        # (info["ctrl"] is already calibrated: the gains of the phase this step actuates)
        model = self._model_of(rand, control.gain_scale(robot, info["ctrl"], s))
        targets, ctrl = control.actuate(robot, action, info["ctrl"], s, self.dt)
        if rand is not None:  # control latency: the targets of `latency` steps ago act
            line, targets = sensors.delayed(info["lines"]["targets"], targets, rand["latency"])
            info = {**info, "lines": {**info["lines"], "targets": line}}
        d = d0.replace(ctrl=targets)
        if self.box_mocap is not None:
            model, d = self._place_window(model, d, track)

        def substep(d, _):
            d = self._place_patches(d, track)
            d = self._push(d, info["pushes"])
            return mjx.step(model, d), None

        d, _ = jax.lax.scan(substep, d, None, length=robot.n_substeps)
        info, s = self._sense(d, info, info["ctrl_steps"] + 1)
        info, ctrl, s = self._calibrate(info, ctrl, s)
        ctrl, obs = control.perceive(robot, ctrl, s, self.dt)
        pose0 = robot.torso_pose(d0.qpos, d0.qvel)
        pose = robot.torso_pose(d.qpos, d.qvel)
        reward, done = reward_and_done(robot, pose0, pose, track)
        finite = jnp.all(jnp.isfinite(d.qpos)) & jnp.all(jnp.isfinite(d.qvel))
        done = done | ~finite
        reward = jnp.where(finite, reward, 0.0)
        distance = jnp.where(finite, pose["x"] - info["x_start"], state.metrics["distance"])
        metrics = {**state.metrics, "distance": distance, "fell": done.astype(jnp.float32)}
        info = {**info, "ctrl": ctrl, "ctrl_steps": info["ctrl_steps"] + 1}
        return state.replace(
            pipeline_state=d,
            obs=obs,
            reward=reward,
            done=done.astype(jnp.float32),
            metrics=metrics,
            info=info,
        )

    def pose(self, state: State) -> dict:
        """The torso pose (robot.torso_pose) of a state."""
        d = state.pipeline_state
        return self.robot.torso_pose(d.qpos, d.qvel)

    def finite(self, state: State):
        """bool: the physics state is finite."""
        d = state.pipeline_state
        return jnp.all(jnp.isfinite(d.qpos)) & jnp.all(jnp.isfinite(d.qvel))

    def policy_step(self, state: State, params) -> State:
        """One control step with the linear policy `params` acting on the observation."""
        from lmpc_jax import policy

        return self.step(state, policy.act(params, state.obs))
