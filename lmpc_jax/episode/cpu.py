"""The MuJoCo C episode over a batch: `mujoco.batch` driving the numpy controller.

The fastest path on a machine without an accelerator, and (as a batch of one) the
single-robot runtime of `lmpc_jax.deploy`, the renderer and the viewer. It runs exactly
the episode of `lmpc_jax.episode.mjx` (same world, same control step, same per-episode
sums), vectorised over the batch in numpy, and steps only the simulations that have not
fallen. Results match MJX up to float32-vs-float64 and solver differences. No JAX.

Worlds are as in `episode.mjx`, batched: track (R, K+1), joint_noise (R, nu), optional
pushes (R, P, 4).
"""

from __future__ import annotations

import mujoco
import numpy as np
from mujoco import batch as mjbatch

from lmpc_jax import control, faults, terrain
from lmpc_jax.episode import metrics as em
from lmpc_jax.reward import reward_and_done
from lmpc_jax.world import actuators, randomize, sensors, start, terrain_window
from lmpc_jax.world.contact import HeightTable, PatchTable
from lmpc_jax.world.pushes import push_rows_force
from lmpc_jax.world.terrain_window import WINDOW_BOXES, WindowTable, check_terrain, has_window


def body_id(model, name: str) -> int:
    return mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, name)


class Episodes:
    """Batched episodes of linear policies on one robot model, in MuJoCo C."""

    def __init__(
        self,
        robot,
        model: mujoco.MjModel | None = None,
        nthread: int = 0,
        terrain: str | None = None,
    ):
        self.robot = robot
        if terrain is None:  # the model's own: geometry if it carries a terrain window
            terrain = "geometry" if model is not None and has_window(model) else "patches"
        self.terrain = check_terrain(terrain)
        #: the model is this object's own (built here): geometry grows its window to the
        #: tracks it is given (`run`)
        self._own_model = model is None
        if model is None:
            model = (
                robot.load_model() if terrain == "patches" else terrain_window.geometry_model(robot)
            )
        #: geometry models of this object's own, by window slots (`_fit_window`)
        self._windows = {}
        if self._own_model and self.terrain == "geometry":
            self._windows[terrain_window.slot_count(model)] = model
        if self.terrain == "geometry" and terrain_window.is_per_geom(model):
            raise ValueError(
                "this geometry model has MJX's per-geom box layout; MuJoCo C episodes take the "
                "window layout (world.terrain_window.geometry_model(robot), per_geom=0)"
            )
        self.nthread = nthread
        self._c = None  # the compiled C controller (controller="c"), built on first use
        self._bind(model)

    def _bind(self, model) -> None:
        """Use `model`: its ids and nominal fields; a new batch on the next run."""
        robot, m = self.robot, model
        self.model = model
        self.dt = robot.control_dt(self.model)
        self.foot_sites = np.array(
            [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, n) for n in robot.foot_sites]
        )
        self.patch_mocap = np.array([m.body_mocapid[body_id(m, n)] for n in robot.patch_bodies])
        self.torso = body_id(m, robot.torso_body)
        self._batch = None
        self._views = {}  # live arrays of the batch's fields (`batch`)
        self._expanded = {}  # model fields made per-simulation: their nominal values
        self.nominal = randomize.nominal_arrays(self.model, robot)
        self._patch_slice = _as_slice(self.patch_mocap)
        self._foot_slice = _as_slice(self.foot_sites)
        self.box_mocap = self.box_geoms = None  # the window's slots (terrain="geometry")
        if self.terrain == "geometry":
            self.box_mocap, self.box_geoms = terrain_window.slot_ids(m)

    def _fit_window(self, track_bp) -> None:
        """Geometry: the window slots the tracks need (`terrain_window.window_boxes`): a
        model of this object's own is made with exactly as many (each size made once and
        kept: more slots would walk the same, only slower); a given one that has too few
        is refused with one line (more are fine)."""
        if self.terrain != "geometry":
            return
        need = terrain_window.window_boxes(terrain_window.solid_pieces(track_bp))
        have = len(self.box_mocap)
        if need == have or (need < have and not self._own_model):
            return
        if not self._own_model:
            raise ValueError(
                f"these tracks' pieces need a terrain window of {need} boxes, the model has "
                f"{have} (terrain_window.geometry_model(robot, k={need}))"
            )
        if need not in self._windows:
            self._windows[need] = terrain_window.geometry_model(self.robot, need)
        self._bind(self._windows[need])

    @property
    def nu(self) -> int:
        return int(self.model.nu)

    def batch(self, n: int):
        """The mujoco.batch.Batch of n simulations (kept between calls of the same size)."""
        if self._batch is None or self._batch.nsim != n:
            b = self._batch = mjbatch.Batch(self.model, nsim=n, nthread=self.nthread)
            self._expanded = {}
            # the fields read or written every step: live arrays of the batch, kept (each
            # attribute access would bind them again)
            names = ("qpos", "qvel", "ctrl", "mocap_pos", "mocap_quat", "site_xpos")
            self._views = {name: getattr(b, name) for name in names}
            self._views["qpos_qvel"] = _joint_view(b.state, b.qpos, b.qvel)
        return self._batch

    def _expand(self, b, name):
        """The per-simulation view of a model field (its nominal value kept to restore)."""
        if name not in self._expanded:
            self._expanded[name] = getattr(self.model, name).copy()
        return b.expand(name)

    def _nominal_model(self, b):
        """Undo the per-simulation model fields of an earlier episode batch."""
        for name, value in self._expanded.items():
            b.expand(name)[:] = value

    # -- the world, every physics substep -------------------------------------------
    def _place_patches(self, b, table, ids, foot_x=None, foot_j=None):
        """Each foot's support patch on the track's plane under it (sims `ids`, or all);
        with terrain="geometry" the window of terrain boxes around each torso instead.
        foot_x: the feet's x of those simulations (n, legs), if already read; foot_j: their
        rows of the plane tables (`PatchTable.index`), if already computed (all
        simulations': nothing is written where the patches already stand there,
        `PatchTable.in_place`)."""
        if self.terrain != "patches":
            if self.terrain == "geometry":
                self._place_window(b, table, ids)
            return
        v = self._views
        if foot_x is None:
            site = v["site_xpos"]
            foot_x = (
                site[:, self.foot_sites, 0]
                if ids is None
                else site[ids[:, None], self.foot_sites[None, :], 0]
            )
        if ids is None and foot_j is not None and table.in_place(foot_j):
            return  # (the patches stand where these poses would put them)
        pos, quat = table.poses(foot_x, ids, foot_j)
        if ids is None and self._patch_slice is not None:
            v["mocap_pos"][:, self._patch_slice] = pos
            v["mocap_quat"][:, self._patch_slice] = quat
        else:
            rows = table.rows if ids is None else ids[:, None]
            v["mocap_pos"][rows, self.patch_mocap[None, :]] = pos
            v["mocap_quat"][rows, self.patch_mocap[None, :]] = quat
        table.placed(foot_j if ids is None else None)

    def _place_window(self, b, table, ids):
        """The terrain boxes around each torso (sims `ids`, or all): poses and sizes,
        written only where a window's first piece changed (`WindowTable.moved`)."""
        torso_x = b.xpos[:, self.torso, 0] if ids is None else b.xpos[ids, self.torso, 0]
        moved, i0 = table.moved(torso_x, ids)
        if not moved.any():
            return
        sel = np.flatnonzero(moved) if ids is None else ids[moved]
        rows = sel[:, None]
        pos, quat, size = table.boxes(torso_x[moved], sel)
        table.written(sel, i0[moved])
        b.mocap_pos[rows, self.box_mocap[None, :]] = pos
        b.mocap_quat[rows, self.box_mocap[None, :]] = quat
        rbound, aabb = terrain_window.box_rbound_aabb(size)
        g = self.box_geoms[None, :]
        self._expand(b, "geom_size")[rows, g] = size
        self._expand(b, "geom_rbound")[rows, g] = rbound
        self._expand(b, "geom_aabb")[rows, g] = aabb

    def _substeps(self, b, table, ids, R, pushes, t0, watch, foot_x=None, foot_j=None):
        """The physics substeps of one control step for the simulations `ids`.

        A foot's patch changes only while its sole is over a kink of the track. Simulations
        that cannot reach one within the step run their substeps in one call (patches
        placed once); the others, and those a push acts on (the force changes within the
        step), go substep by substep. The physics is the same either way. Push forces
        are taken at each simulation's own time. `watch(b)`, if given, is called before
        every substep (all simulations then go substep by substep). foot_x: every
        simulation's feet's x (R, legs) now, if already read; foot_j: their rows of the
        patch table (`PatchTable.index`, (R, legs)), if already computed.
        """
        n_sub = self.robot.n_substeps
        if foot_x is None:
            foot_x, foot_j = self._views["site_xpos"][:, self.foot_sites, 0], None
        step_ids = [] if watch is None else [ids]
        if watch is None and pushes is not None:
            t1 = t0 + n_sub * self.model.opt.timestep
            p = pushes[ids]
            hit = np.any((p[..., 0] < t1 + 1e-9) & (p[..., 0] + p[..., 3] > t0 - 1e-9), axis=-1)
            step_ids.append(ids[hit])
            ids = ids[~hit]
            b.xfrc_applied[ids, self.torso, :2] = 0.0
        if watch is None and ids.size:
            every = ids.size == R  # (ids are sorted and unique)
            which = None if every and self.terrain == "patches" else ids  # None: all R
            near = table.near_kink(foot_x if every else foot_x[ids], which)
            far = ids
            if near.any():
                step_ids.append(ids[near])
                far = ids[~near]
            if far.size:
                far_ids = None if far.size == R else far
                if far_ids is None:
                    self._place_patches(b, table, None, foot_x, foot_j)
                else:
                    self._place_patches(b, table, far_ids)
                b.step(far_ids, nstep=n_sub)
        for sub in step_ids:
            if sub.size == 0:
                continue
            sub_ids = None if sub.size == R else sub
            for _ in range(n_sub):
                if pushes is not None:
                    b.xfrc_applied[sub, self.torso, :2] = push_rows_force(
                        pushes[sub], b.time[sub][:, None]
                    )
                self._place_patches(b, table, sub_ids)
                if watch is not None:
                    watch(b)
                b.step(sub_ids)

    def _sense(self, b, track, heights, contact_heights: bool, detect_offset=0.0):
        """(qpos (R, nq), qvel (R, nv), finite (R,) bool, foot positions (R, legs, 3) (m),
        foot_j, pose, ground (R,) (m), sensors): a copy of the state, whether it is all
        finite, and what the robot reads from it; foot_j: the feet's rows of the plane
        tables (`HeightTable.index`, (R, legs)) where computed and the terrain is patches
        (the rows `_place_patches` takes), else None; pose:
        robot.torso_pose; ground: the terrain's height under the torso (at its y on
        cross-slopes, `terrain.ground_height`).
        heights: the track's `HeightTable` (terrain.height, bit for bit); contact_heights:
        the contact switches' ground is terrain.height too (point feet on tracks without
        cross-slopes: `_contact_heights`), then taken from it in the same lookup;
        detect_offset: the terrain detections' range error (m, (R,) or 0), a randomised
        world's (`sensors.terrain_reading`)."""
        robot, v = self.robot, self._views
        if v["qpos_qvel"] is not None:  # one copy of both (consecutive in the state rows)
            qv = v["qpos_qvel"].copy()
            nq = self.model.nq
            qpos, qvel = qv[:, :nq], qv[:, nq:]
            finite = np.isfinite(qv).all(axis=1)
        else:
            qpos, qvel = v["qpos"].copy(), v["qvel"].copy()
            finite = np.isfinite(qpos).all(axis=1) & np.isfinite(qvel).all(axis=1)
        site = v["site_xpos"]
        fs = self._foot_slice
        foot = site[:, self.foot_sites] if fs is None else site[:, fs].copy()
        pose = robot.torso_pose(qpos, qvel)
        if not contact_heights:
            s = sensors.read_sensors(robot, track, qpos, qvel, foot, detect_offset)
            ground = terrain.ground_height(track, pose["x"], pose["y"], heights.height(pose["x"]))
            return qpos, qvel, finite, foot, None, pose, ground, s
        # the feet's and the torso's ground in one lookup: x (R, legs + 1)
        x = np.concatenate([foot[..., 0], pose["x"][:, None]], axis=1)
        j = heights.index(x)
        z = heights.height(x, j)
        n = foot.shape[1]
        contact = sensors.foot_contacts(robot, track, foot, z[:, :n])
        s = robot.sensors(qpos, qvel, contact)
        foot_j = j[:, :n] if self.terrain == "patches" else None  # (the patch table's rows)
        return qpos, qvel, finite, foot, foot_j, pose, z[:, n], s

    def _contact_heights(self, track) -> bool:
        """Whether read_sensors' ground is terrain.height (point feet, no terrain sensing,
        no cross-slopes): `_sense` then takes it from a `HeightTable`."""
        r = self.robot
        return not r.terrain_sensing and not r.foot_half_length > 0 and "roll" not in track

    # -- the episode ------------------------------------------------------------------
    def controller_fn(self, controller):
        """The control step function for `run`'s `controller` argument."""
        if controller is None or controller == "numpy":
            return control.control_step
        if controller in ("c", "auto"):
            from lmpc_jax.codegen import runtime

            if controller == "auto" and runtime.find_compiler() is None:
                return control.control_step
            if self._c is None:
                try:
                    self._c = runtime.build_for_robot(self.robot, self.model)
                except runtime.NoCompilerError:  # a compiler that fails: "auto" is numpy
                    if controller == "c":
                        raise
                    return control.control_step
            return self._c
        if isinstance(controller, str):
            raise ValueError(f"controller {controller!r} is unknown; choose numpy, c or auto")
        return controller

    def run(
        self,
        params,
        worlds,
        n_steps: int,
        metrics=em.ALL,
        settle_steps: int = 0,
        controller=None,
        watch=None,
        on_step=None,
    ) -> dict:
        """Episodes of R policies (params: dict of (R, ...)) in R worlds; returns the
        requested per-episode sums (`lmpc_jax.episode.metrics`) and `fell`, numpy (R, ...).

        controller: None or "numpy" (`control.control_step`), "c" (the generated C
        controller, compiled once per robot: `lmpc_jax.codegen`; NoCompilerError without
        a C compiler), "auto" ("c" when a compiler is found and works, else "numpy": the same
        results to rounding), or a callable with control_step's signature and return
        value, batched over R (one with `step_with_gains` also gives the gain scale);
        watch(batch): called before every physics substep; on_step(k, record): called
        after every control step with the metrics record plus "ctrl", "action", "ground"
        (m under the torso), "t" (s).
        """
        robot = self.robot
        step_fn = self.controller_fn(controller)
        with_gains = getattr(step_fn, "step_with_gains", None)
        p = {k: np.asarray(v, np.float64) for k, v in params.items()}
        tr = {k: np.asarray(v, np.float64) for k, v in worlds["track"].items()}
        noise = np.asarray(worlds["joint_noise"], np.float64)
        R = noise.shape[0]
        pushes = worlds.get("pushes")
        if pushes is not None:
            pushes = np.asarray(pushes, np.float64)
            if pushes.ndim != 3 or pushes.shape[0] != R or pushes.shape[2] != 4:
                raise ValueError(f"pushes must be (R={R}, P, 4), got shape {pushes.shape}")
        self._fit_window(tr)
        b = self.batch(R)
        self._nominal_model(b)
        rand = worlds.get("rand")
        if rand is not None:
            rand = {k: np.asarray(v) for k, v in rand.items()}
            for name, value in randomize.model_fields(self.nominal, rand, np).items():
                self._expand(b, name)[:] = value
        # (no forward in the reset: the one below computes everything from the state written
        # next; a forward writes no state)
        b.reset(stage=mujoco.mjtStage.mjSTAGE_NONE)
        b.xfrc_applied[:] = 0.0
        b.qpos[:] = start.initial_qpos(robot, tr, noise, self.model.nq, self.nu)
        b.forward()
        table = (
            PatchTable(robot, tr)
            if self.terrain == "patches"
            else WindowTable(tr, terrain_window.slot_count(self.model) or WINDOW_BOXES)
        )
        self._place_patches(b, table, None)
        b.forward()
        # the controller's state, with the fault fallback's memory (lmpc_jax.faults)
        state0 = {**control.initial_state(robot.n_legs, xp=np), **faults.initial_state(self.nu)}
        ctrl = {
            k: np.broadcast_to(np.asarray(v), (R,) + np.shape(v)).copy() for k, v in state0.items()
        }
        scaled = robot.actuator_gain_scale is not None or rand is not None
        if scaled:
            gain = self._expand(b, "actuator_gainprm")
            bias = self._expand(b, "actuator_biasprm")
            kp0, bias0 = (a.copy() for a in actuators.nominal_gains(self.model))
        if rand is not None:
            n_lat, n_con = rand["latency"].shape[-1] - 1, rand["contact_delay"].shape[-1] - 1
            line_c = sensors.delay_line(np.ones((R, robot.n_legs)), n_con, np)
            line_t = sensors.delay_line(b.qpos[:, self.model.nq - self.nu :], n_lat, np)
        heights = HeightTable(tr)  # terrain.height, bit for bit
        contact_heights = self._contact_heights(tr)
        offset = sensors.detect_offset(rand)  # the terrain detections' range error (m)
        sensed = self._sense(b, tr, heights, contact_heights, offset)
        qpos, qvel, _, foot, foot_j, pose, _, s = sensed
        if rand is not None:
            line_c, s = sensors.measure(s, rand, 0, line_c)
        x_start = pose["x"].copy()
        n_obs = robot.n_obs
        acc = em.init(metrics, (R,), n_obs, np)
        alive = np.ones(R, bool)
        # the C controller's own episode loop (its state kept in the library's struct)
        stepper = getattr(step_fn, "episode_stepper", None)
        c_ep = None if stepper is None else stepper(p, ctrl, self.dt)
        all_ids = np.arange(R)
        for k in range(n_steps):
            every = bool(alive.all())  # (the usual case: the fast paths below)
            ids = all_ids if every else np.flatnonzero(alive)
            if ids.size == 0:
                break
            if c_ep is not None:
                targets, obs, action, scale = c_ep.step(s, None if every else alive)
                if on_step is not None:  # (views of the library's outputs: the next step's)
                    obs, action = obs.copy(), action.copy()
            elif with_gains is not None:  # the C controller: targets and gains in one call
                targets, ctrl_next, obs, action, scale = with_gains(robot, p, ctrl, s, self.dt)
            else:
                scale = control.gain_scale(robot, ctrl, s, self.dt) if scaled else None
                targets, ctrl_next, obs, action = step_fn(robot, p, ctrl, s, self.dt)
            if scaled:
                scale = np.ones((R, self.nu)) if scale is None else scale
                scale = np.broadcast_to(scale, (R, self.nu))
                if rand is not None:
                    scale = scale * rand["motor_scale"][:, None]
                gain[:, :, 0], bias[:, :, 1:3] = actuators.scaled_gains(kp0, bias0, scale)
            pose0 = pose
            if rand is not None:  # control latency: the targets of `latency` steps ago act
                line_t, targets = sensors.delayed(line_t, targets, rand["latency"])
            if every:
                self._views["ctrl"][:] = targets
            else:
                self._views["ctrl"][ids] = targets[ids]
            self._substeps(b, table, ids, R, pushes, k * self.dt, watch, foot[..., 0], foot_j)
            sensed = self._sense(b, tr, heights, contact_heights, offset)
            qpos, qvel, finite, foot, foot_j, pose, ground, s = sensed
            if rand is not None:
                line_c, s = sensors.measure(s, rand, k + 1, line_c)
            reward, done = reward_and_done(robot, pose0, pose, tr, ground)
            record = {
                "alive": alive,
                "live": alive & finite,
                "obs": obs,
                "reward": np.where(finite, reward, 0.0),
                "pose": pose,
                "x_start": x_start,
                "center": p["mu"],
                "peak_angles": k + 1 >= settle_steps,
            }
            acc = em.update(acc, record, all_alive=every)
            if on_step is not None:
                if c_ep is not None:
                    ctrl_next = c_ep.ctrl_state()
                on_step(
                    k,
                    {
                        **record,
                        "ctrl": ctrl_next,
                        "action": action,
                        "ground": ground,
                        "t": (k + 1) * self.dt,
                    },
                )
            if c_ep is not None:
                c_ep.advance()
            else:
                ctrl = _keep_fallen(ctrl, ctrl_next, alive, every)
            alive = record["live"] & ~done  # (alive & ~(done | ~finite))
        return em.finish(acc, alive)


def _keep_fallen(ctrl, ctrl_next, alive, all_alive: bool):
    """The controller state after a step: ctrl_next's, the old one where not alive (a
    fallen simulation's state stays). With every simulation alive that is ctrl_next's own
    arrays (np.where would copy them unchanged; its dtype is theirs when they match)."""
    out = {}
    for key, v in ctrl_next.items():
        old = ctrl[key]
        if all_alive and v.shape == old.shape and v.dtype == old.dtype:
            out[key] = v
        else:
            out[key] = np.where(alive.reshape(alive.shape + (1,) * (v.ndim - 1)), v, old)
    return out


def _as_slice(idx):
    """The slice of the sorted consecutive indices idx (1-D int), else None."""
    lo = int(idx.min())
    return slice(lo, lo + len(idx)) if np.array_equal(idx, np.arange(lo, lo + len(idx))) else None


def _joint_view(state, qpos, qvel):
    """The (nsim, nq + nv) view of the batch's state rows `state` holding qpos then qvel
    (their live views (nsim, nq) and (nsim, nv)), or None where they are not consecutive."""
    size = state.itemsize
    lo = qpos.__array_interface__["data"][0] - state.__array_interface__["data"][0]
    if lo % size or qpos.strides != state.strides or qvel.strides != state.strides:
        return None
    nq, nv = qpos.shape[1], qvel.shape[1]
    if qvel.__array_interface__["data"][0] != qpos.__array_interface__["data"][0] + nq * size:
        return None
    view = state[:, lo // size : lo // size + nq + nv]
    return view if view.shape[1] == nq + nv else None
