"""CPU runtime: an exported policy in plain MuJoCo (C physics), numpy only, no JAX.

This is what a robot's computer runs: `control.control_step` (the same code that is jitted
in training) on numpy arrays, the phase clock, the support-plane estimate, and the joint
PD law (applied by the model's actuators every physics substep).

    from lmpc_jax import deploy
    runner = deploy.Runner.from_file("policies/rabbit_slopes.json")
    result = runner.run(track="0:1,13:3,0:2,-13:3,0:3", seconds=20)
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import mujoco
import numpy as np

from lmpc_jax import control, terrain
from lmpc_jax.policy_file import load_policy
from lmpc_jax.robots import get_robot
from lmpc_jax.scenario import Push, push_force


@dataclass
class Result:
    robot: str
    backend: str
    fell: bool
    time_s: float
    distance_m: float
    mean_speed_mps: float
    max_abs_pitch_deg: float
    max_abs_roll_deg: float
    max_abs_y_m: float = 0.0
    trace: dict = field(default_factory=dict, repr=False)

    def summary(self) -> dict:
        return {
            "robot": self.robot,
            "backend": self.backend,
            "fell": bool(self.fell),
            "time_s": round(float(self.time_s), 4),
            "distance_m": round(float(self.distance_m), 4),
            "mean_speed_mps": round(float(self.mean_speed_mps), 4),
            "max_abs_pitch_deg": round(float(self.max_abs_pitch_deg), 3),
            "max_abs_roll_deg": round(float(self.max_abs_roll_deg), 3),
        }


def fallen(robot, pose, ground_z) -> bool:
    term = robot.termination
    h = pose["z"] - ground_z
    return bool(
        abs(pose["pitch"]) > term.max_abs_pitch
        or abs(pose["roll"]) > term.max_abs_roll
        or h < term.min_height
        or h > term.max_height
    )


class Runner:
    """Runs a policy (numpy params) on a robot in MuJoCo C."""

    def __init__(self, robot, params, model: mujoco.MjModel | None = None):
        self.robot = robot
        self.params = {k: np.asarray(v, np.float64) for k, v in params.items()}
        self.model = robot.load_model() if model is None else model
        self.dt = robot.control_dt(self.model)
        m = self.model
        self.foot_sites = [
            mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, n) for n in robot.foot_sites
        ]
        self.patch_mocap = [
            m.body_mocapid[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, n)]
            for n in robot.patch_bodies
        ]
        self.torso = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "torso")
        self._kp = m.actuator_gainprm[:, 0].copy()
        self._bias = m.actuator_biasprm[:, 1:3].copy()

    def set_gain_scale(self, scale):
        """Multiply the actuators' kp and kd by `scale` (nu,) (None: nominal gains)."""
        m = self.model
        if scale is None:
            m.actuator_gainprm[:, 0] = self._kp
            m.actuator_biasprm[:, 1:3] = self._bias
            return
        scale = np.asarray(scale, np.float64)
        m.actuator_gainprm[:, 0] = self._kp * scale
        m.actuator_biasprm[:, 1:3] = self._bias * scale[:, None]

    @classmethod
    def from_file(cls, path: str):
        pol = load_policy(path)
        return cls(get_robot(pol.robot), pol.params)

    def reset(self, data, track_bp, joint_noise=None):
        mujoco.mj_resetData(self.model, data)
        z0 = float(terrain.height(track_bp, np.asarray(0.0)))
        slope0 = float(terrain.slope_at(track_bp, np.asarray(0.0)))
        data.qpos[:] = self.robot.initial_qpos(np.asarray(0.0), np.asarray(z0), np.asarray(slope0))
        if joint_noise is not None:
            data.qpos[self.model.nq - self.model.nu :] += np.asarray(joint_noise)
        self.place_patches(data, track_bp)
        mujoco.mj_forward(self.model, data)
        self.place_patches(data, track_bp)

    def place_patches(self, data, track_bp, planes=None):
        """Put each foot's support patch on the track's plane under it (the plane its sole
        rests on where it spans a kink, `terrain.support_plane`)."""
        foot_x = data.site_xpos[self.foot_sites, 0]
        h = self.robot.foot_half_length
        if planes is None or (
            h > 0 and np.min(np.abs(foot_x[:, None] - track_bp["x"][None, :])) < h
        ):
            pos, quat, _ = terrain.support_plane(track_bp, foot_x, h)
        else:  # the same planes, from the track's table (cheaper per substep)
            idx = terrain.segment_index(track_bp, foot_x)
            pos, quat = planes[0][idx], planes[1][idx]
        data.mocap_pos[self.patch_mocap] = pos
        data.mocap_quat[self.patch_mocap] = quat

    def run(
        self,
        track,
        seconds: float,
        pushes: tuple[Push, ...] = (),
        record: bool = False,
        stop_on_fall: bool = True,
        joint_noise=None,
        controller=None,
    ) -> Result:
        """Simulate `seconds` of walking on `track` (Track or spec string).

        controller: replaces `control.control_step` (same signature and return value),
        e.g. a compiled C controller (`lmpc_jax.codegen_c.CController`); None = numpy.
        """
        step = control.control_step if controller is None else controller
        if isinstance(track, str):
            track = terrain.parse_track(track)
        bp = terrain.breakpoints(track)
        planes = terrain.segment_planes(bp)
        m, robot = self.model, self.robot
        data = mujoco.MjData(m)
        self.reset(data, bp, joint_noise)
        cstate = control.initial_state(robot.n_legs, xp=np)
        n_ctrl = int(round(seconds / self.dt))
        x_start = float(robot.torso_pose(data.qpos, data.qvel)["x"])
        max_pitch = max_roll = max_y = 0.0
        fell, t_end = False, 0.0
        trace = (
            {
                k: []
                for k in (
                    "t",
                    "x",
                    "z",
                    "pitch",
                    "roll",
                    "yaw",
                    "ground",
                    "support_pitch",
                    "action",
                    "obs",
                )
            }
            if record
            else {}
        )
        for k in range(n_ctrl):
            s = control.read_sensors(
                robot, bp, data.qpos, data.qvel, data.site_xpos[self.foot_sites]
            )
            if robot.actuator_gain_scale is not None:
                self.set_gain_scale(control.gain_scale(robot, cstate, s))
            targets, cstate, obs, action = step(robot, self.params, cstate, s, self.dt)
            data.ctrl[:] = targets
            for _ in range(robot.n_substeps):
                self.place_patches(data, bp, planes)
                if pushes:
                    data.xfrc_applied[self.torso, :3] = push_force(pushes, data.time)
                mujoco.mj_step(m, data)
            pose = robot.torso_pose(data.qpos, data.qvel)
            ground = float(terrain.height(bp, np.asarray(pose["x"])))
            t_end = (k + 1) * self.dt
            finite = bool(np.all(np.isfinite(data.qpos)) and np.all(np.isfinite(data.qvel)))
            if finite:
                max_pitch = max(max_pitch, abs(float(pose["pitch"])))
                max_roll = max(max_roll, abs(float(pose["roll"])))
                max_y = max(max_y, abs(float(pose["y"])))
            if record:
                trace["t"].append(t_end)
                for key in ("x", "z", "pitch", "roll", "yaw"):
                    trace[key].append(float(pose[key]))
                trace["ground"].append(ground)
                trace["support_pitch"].append(float(cstate["support_pitch"]))
                trace["action"].append(np.asarray(action).tolist())
                trace["obs"].append(np.asarray(obs).tolist())
            if not finite or fallen(robot, pose, ground):
                fell = True
                if stop_on_fall:
                    break
        if robot.actuator_gain_scale is not None:
            self.set_gain_scale(None)
        pose = robot.torso_pose(data.qpos, data.qvel)
        x_end = float(pose["x"]) if math.isfinite(float(pose["x"])) else x_start
        dist = x_end - x_start
        return Result(
            robot=robot.name,
            backend="mujoco",
            fell=fell,
            time_s=t_end,
            distance_m=dist,
            mean_speed_mps=dist / t_end if t_end > 0 else 0.0,
            max_abs_pitch_deg=math.degrees(max_pitch),
            max_abs_roll_deg=math.degrees(max_roll),
            max_abs_y_m=max_y,
            trace=trace,
        )
