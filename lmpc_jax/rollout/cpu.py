"""ARS rollouts in MuJoCo C on all CPU cores: `mujoco.batch` driving the numpy controller.

The fastest path on a machine without an accelerator. It runs exactly the episode of
`lmpc_jax.ars.rollout` (same reset, same control step, same support patches every
substep, same reward, termination and per-rollout sums), vectorised over the batch in
numpy, and steps only the simulations that have not fallen. Results match the MJX
backend up to float32-vs-float64 and solver differences.
"""

from __future__ import annotations

import mujoco
import numpy as np
from mujoco import batch as mjbatch

from lmpc_jax import control, policy, terrain
from lmpc_jax.reward import reward_and_done
from lmpc_jax.scenario import push_rows_force

#: a foot this far (m) from every kink of the track cannot reach one within a control
#: step (swing feet move a few cm per 10 ms)
KINK_MARGIN = 0.15


class CpuRollouts:
    """Batched episodes of linear policies on one robot model, in MuJoCo C."""

    def __init__(self, robot, model: mujoco.MjModel | None = None, nthread: int = 0):
        self.robot = robot
        self.model = robot.load_model() if model is None else model
        self.nthread = nthread
        self.dt = robot.control_dt(self.model)
        m = self.model
        self.foot_sites = np.array(
            [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, n) for n in robot.foot_sites]
        )
        self.patch_mocap = np.array(
            [
                m.body_mocapid[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, n)]
                for n in robot.patch_bodies
            ]
        )
        self.torso = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "torso")
        self._batch = None
        lo = int(self.patch_mocap.min())
        contiguous = np.array_equal(self.patch_mocap, np.arange(lo, lo + len(self.patch_mocap)))
        self._patch_slice = slice(lo, lo + len(self.patch_mocap)) if contiguous else None

    @property
    def nu(self) -> int:
        return int(self.model.nu)

    def _get_batch(self, n: int):
        if self._batch is None or self._batch.nsim != n:
            self._batch = mjbatch.Batch(self.model, nsim=n, nthread=self.nthread)
        return self._batch

    def _place_patches(self, b, track, planes, ids):
        """Put each foot's support patch on the track's plane under it (sims `ids`, or all).

        The plane under x is entry `count(breakpoints <= x)` of the track's plane table
        (terrain.segment_planes / segment_index), computed here with arrays prepared once
        per batch because it runs every physics substep. Flat soles over a kink get the
        plane they rest on instead (`terrain.support_plane`).
        """
        if ids is None:
            foot_x = b.site_xpos[:, self.foot_sites, 0]
            idx = np.count_nonzero(foot_x[..., None] >= self._xb, axis=-1)  # (R, legs)
            rows = self._rows
        else:
            foot_x = b.site_xpos[ids][:, self.foot_sites, 0]
            idx = np.count_nonzero(foot_x[..., None] >= self._xb[ids], axis=-1)
            rows = ids[:, None]
        pos, quat = planes[0][rows, idx], planes[1][rows, idx]
        h = self.robot.foot_half_length
        if h > 0:  # soles spanning a kink rest on the plane of terrain.support_plane
            xk = self._xk if ids is None else self._xk[ids]
            spans = np.any(np.abs(foot_x[..., None] - xk) < h, axis=-1)  # (R, legs)
            if spans.any():
                r, leg = np.nonzero(spans)
                sims = r if ids is None else ids[r]
                sub = {k: track[k][sims] for k in ("x", "z", "slope")}
                p_k, q_k, _ = terrain.support_plane(sub, foot_x[r, leg], h)
                pos[r, leg], quat[r, leg] = p_k, q_k
        if ids is None and self._patch_slice is not None:
            b.mocap_pos[:, self._patch_slice] = pos
            b.mocap_quat[:, self._patch_slice] = quat
        else:
            b.mocap_pos[rows, self.patch_mocap[None, :]] = pos
            b.mocap_quat[rows, self.patch_mocap[None, :]] = quat

    def _step_control(self, b, tr, planes, ids, R, pushes=None, t0=0.0):
        """The physics substeps of one control step for the simulations `ids`.

        A foot's patch changes only while its sole is over a kink of the track (within
        robot.foot_half_length; for point feet, when it crosses one). Simulations whose
        feet are all farther than KINK_MARGIN + foot_half_length from every kink cannot
        reach one within a control step, so their substeps run in one call (their patches
        placed once); the others get their patches re-placed before every substep. The physics
        is the same either way; the single call just saves the per-call overhead.
        """
        n_sub = self.robot.n_substeps
        if pushes is not None:
            # simulations with a push acting during this control step go substep by
            # substep (the force changes within it); the others take the path below
            h = self.model.opt.timestep
            t1 = t0 + n_sub * h
            p = pushes[ids]
            hit = np.any((p[..., 0] < t1) & (p[..., 0] + p[..., 3] > t0), axis=-1)
            pushed, ids = ids[hit], ids[~hit]
            b.xfrc_applied[ids, self.torso, :2] = 0.0
            if pushed.size:
                sub_ids = None if pushed.size == R else pushed
                rows = pushes[pushed]
                for k in range(n_sub):
                    b.xfrc_applied[pushed, self.torso, :2] = push_rows_force(rows, t0 + k * h)
                    self._place_patches(b, tr, planes, sub_ids)
                    b.step(sub_ids)
            if ids.size == 0:
                return
        foot_x = b.site_xpos[ids][:, self.foot_sites, 0]
        gap = np.min(np.abs(foot_x[..., None] - self._xk[ids]), axis=(-1, -2))
        margin = KINK_MARGIN + self.robot.foot_half_length
        near = ids[gap < margin]
        far = ids[gap >= margin]
        if far.size:
            far_ids = None if far.size == R else far
            self._place_patches(b, tr, planes, far_ids)
            b.step(far_ids, nstep=n_sub)
        if near.size:
            near_ids = None if near.size == R else near
            for _ in range(n_sub):
                self._place_patches(b, tr, planes, near_ids)
                b.step(near_ids)

    def run(self, params, track, joint_noise, n_steps: int, pushes=None, settle_s=1.0) -> dict:
        """Episodes of R policies: params (dict of (R, ...)), track breakpoints (R, K+1),
        joint_noise (R, nu), optional pushes (R, P, 4) (or track["pushes"]): rows (t0 s,
        fx N, fy N, dur s) of world-frame forces on the torso (as `env.LmpcEnv`; t0 = inf
        for none). Returns the per-rollout sums of `ars.rollout` as numpy, and the
        largest |lateral offset| (m), |torso roll| and |torso pitch| (rad) after
        `settle_s` while the episode lives."""
        robot = self.robot
        p = {k: np.asarray(v, np.float64) for k, v in params.items()}
        if pushes is None:
            pushes = track.get("pushes")
        tr = {k: np.asarray(v, np.float64) for k, v in track.items() if k != "pushes"}
        noise = np.asarray(joint_noise, np.float64)
        R = noise.shape[0]
        if pushes is not None:
            pushes = np.asarray(pushes, np.float64)
            if pushes.ndim != 3 or pushes.shape[0] != R or pushes.shape[2] != 4:
                raise ValueError(f"pushes must be (R={R}, P, 4), got shape {pushes.shape}")
        b = self._get_batch(R)
        b.xfrc_applied[:] = 0.0
        every = np.arange(R)
        b.reset()
        planes = terrain.segment_planes(tr)
        z0 = terrain.height(tr, np.zeros(R))
        s0 = terrain.slope_at(tr, np.zeros(R))
        qpos = robot.initial_qpos(np.zeros(R), z0, s0)
        qpos[:, self.model.nq - self.model.nu :] += noise
        b.qpos[:] = qpos
        b.forward()
        self._rows = every[:, None]
        self._xb = tr["x"][:, None, :]  # (R, 1, K+1) breakpoints, for the patch lookup
        self._xk = terrain.kinks(tr)[:, None, :]  # the same, inf where the slope is unchanged
        self._place_patches(b, tr, planes, None)
        b.forward()
        ctrl = {
            k: np.broadcast_to(np.asarray(v), (R,) + np.shape(v)).copy()
            for k, v in control.initial_state(robot.n_legs, xp=np).items()
        }

        def sense():
            return control.read_sensors(
                robot, tr, b.qpos.copy(), b.qvel.copy(), b.site_xpos[:, self.foot_sites]
            )

        if robot.actuator_gain_scale is not None:
            gain, bias = b.expand("actuator_gainprm"), b.expand("actuator_biasprm")
            kp0 = self.model.actuator_gainprm[:, 0].copy()
            bias0 = self.model.actuator_biasprm[:, 1:3].copy()

        s = sense()
        ctrl, obs = control.perceive(robot, ctrl, s, self.dt)
        pose = robot.torso_pose(b.qpos.copy(), b.qvel.copy())
        x_start = pose["x"].copy()
        n_obs = obs.shape[-1]
        ret = np.zeros(R)
        alive = np.ones(R, bool)
        steps = np.zeros(R, np.int64)
        s1 = np.zeros((R, n_obs))
        s2 = np.zeros((R, n_obs))
        distance = np.zeros(R)
        peak = {k: np.zeros(R) for k in ("y", "roll", "pitch")}
        settle_steps = int(round(settle_s / self.dt))
        for k_step in range(n_steps):
            ids = np.flatnonzero(alive)
            if ids.size == 0:
                break
            action = policy.act(p, obs)
            pose0 = pose  # the sensors s and the pose are those at the end of the last step
            if robot.actuator_gain_scale is not None:
                scale = np.broadcast_to(control.gain_scale(robot, ctrl, s), (R, self.nu))
                gain[:, :, 0] = kp0 * scale
                bias[:, :, 1:3] = bias0 * scale[..., None]
            targets, ctrl_next = control.actuate(robot, action, ctrl, s, self.dt)
            b.ctrl[ids] = targets[ids]
            self._step_control(b, tr, planes, ids, R, pushes, k_step * self.dt)
            s = sense()
            ctrl_next, obs_next = control.perceive(robot, ctrl_next, s, self.dt)
            pose = robot.torso_pose(b.qpos.copy(), b.qvel.copy())
            reward, done = reward_and_done(robot, pose0, pose, tr)
            finite = np.all(np.isfinite(b.qpos), axis=1) & np.all(np.isfinite(b.qvel), axis=1)
            done = done | ~finite
            reward = np.where(finite, reward, 0.0)
            dev = np.where(alive[:, None], obs - p["mu"], 0.0)
            ret += np.where(alive, reward, 0.0)
            s1 += dev
            s2 += dev * dev
            steps += alive
            distance = np.where(alive & finite, pose["x"] - x_start, distance)
            live = alive & finite
            # the drift counts from the start, the torso angles after settle_s
            for key in peak if k_step + 1 >= settle_steps else ("y",):
                peak[key] = np.where(live, np.maximum(peak[key], np.abs(pose[key])), peak[key])
            ctrl = {
                k: np.where(alive.reshape((R,) + (1,) * (v.ndim - 1)), v, ctrl[k])
                for k, v in ctrl_next.items()
            }
            obs = np.where(alive[:, None], obs_next, obs)
            alive = alive & ~done
        return {
            "ret": np.where(np.isfinite(ret), ret, 0.0),
            "fell": ~alive,
            "distance": np.where(np.isfinite(distance), distance, 0.0),
            "steps": steps,
            "s1": np.where(np.isfinite(s1), s1, 0.0),
            "s2": np.where(np.isfinite(s2), s2, 0.0),
            "max_abs_y": peak["y"],
            "max_abs_roll": peak["roll"],
            "max_abs_pitch": peak["pitch"],
        }
