"""CPU runtime: an exported policy in plain MuJoCo (C physics), numpy only, no JAX.

This is what a robot's computer runs: `control.control_step` (the same code that is jitted
in training) on numpy arrays, the phase clock, the support-plane estimate, and the joint
PD law (applied by the model's actuators every physics substep). The episode is the
MuJoCo C batch episode (`lmpc_jax.episode.cpu`) with a batch of one.

    from lmpc_jax import deploy
    runner = deploy.Runner.from_file("policies/rabbit_nominal.json")
    result = runner.run(track="0:1,13:3,0:2,-13:3,0:3", seconds=20)
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import mujoco
import numpy as np

from lmpc_jax import terrain
from lmpc_jax.episode.cpu import Episodes
from lmpc_jax.policy_file import load_policy, robot_of
from lmpc_jax.world.pushes import Push, push_rows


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


TRACE_KEYS = ("t", "x", "z", "pitch", "roll", "yaw", "ground", "support_pitch", "action", "obs")


def _batch_of_one(controller):
    """A single-robot controller (e.g. the compiled C one) as a batched one (R = 1)."""

    def step(robot, params, ctrl_state, s, dt):
        one = {k: np.asarray(v)[0] for k, v in params.items()}
        c1 = {k: np.asarray(v)[0] for k, v in ctrl_state.items()}
        s1 = {k: np.asarray(v)[0] for k, v in s.items()}
        targets, c1, obs, action = controller(robot, one, c1, s1, dt)
        c = {k: np.asarray(v)[None] for k, v in c1.items()}
        return np.asarray(targets)[None], c, np.asarray(obs)[None], np.asarray(action)[None]

    return step


class Runner:
    """Runs a policy (numpy params) on a robot in MuJoCo C: a batch of one episode."""

    def __init__(self, robot, params, model: mujoco.MjModel | None = None):
        self.robot = robot
        self.params = {k: np.asarray(v, np.float64) for k, v in params.items()}
        self.episodes = Episodes(robot, model)
        self.dt = self.episodes.dt

    @property
    def model(self) -> mujoco.MjModel:
        """The episodes' model (a geometry model of their own grows to the tracks)."""
        return self.episodes.model

    @classmethod
    def from_file(cls, path: str):
        pol = load_policy(path)
        return cls(robot_of(pol), pol.params)

    def run(
        self,
        track,
        seconds: float,
        pushes: tuple[Push, ...] = (),
        record: bool = False,
        joint_noise=None,
        controller=None,
        watch=None,
    ) -> Result:
        """Simulate `seconds` of walking on `track` (Track or spec string), stopping at a
        fall. joint_noise: initial joint offsets (nu,) (None: none).

        controller: replaces `control.control_step` for one robot (same signature and
        return value); a batched one (`batched` attribute, e.g. the compiled C controller
        `lmpc_jax.codegen.runtime.CController`) is passed to the episode as it is;
        None = numpy. watch(batch): called before every physics substep (rendering).
        """
        if isinstance(track, str):
            track = terrain.parse_track(track)
        bp = terrain.breakpoints(track)
        robot, nu = self.robot, self.model.nu
        world = {
            "track": {k: v[None] for k, v in bp.items()},
            "joint_noise": np.zeros((1, nu))
            if joint_noise is None
            else np.reshape(np.asarray(joint_noise, np.float64), (1, nu)),
        }
        if pushes:
            world["pushes"] = push_rows(pushes)[None]
        trace = {k: [] for k in TRACE_KEYS} if record else {}

        def on_step(k, r):
            trace["t"].append(r["t"])
            for key in ("x", "z", "pitch", "roll", "yaw"):
                trace[key].append(float(r["pose"][key][0]))
            trace["ground"].append(float(r["ground"][0]))
            trace["support_pitch"].append(float(r["ctrl"]["support_pitch"][0]))
            trace["action"].append(np.asarray(r["action"][0]).tolist())
            trace["obs"].append(np.asarray(r["obs"][0]).tolist())

        params = {k: v[None] for k, v in self.params.items()}
        out = self.episodes.run(
            params,
            world,
            max(1, int(round(seconds / self.dt))),
            controller=controller
            if controller is None or getattr(controller, "batched", False)
            else _batch_of_one(controller),
            watch=watch,
            on_step=on_step if record else None,
        )
        t_end = float(out["steps"][0]) * self.dt
        dist = float(out["distance"][0])
        return Result(
            robot=robot.name,
            backend="mujoco",
            fell=bool(out["fell"][0]),
            time_s=t_end,
            distance_m=dist,
            mean_speed_mps=dist / t_end if t_end > 0 else 0.0,
            max_abs_pitch_deg=math.degrees(float(out["max_abs_pitch"][0])),
            max_abs_roll_deg=math.degrees(float(out["max_abs_roll"][0])),
            max_abs_y_m=float(out["max_abs_y"][0]),
            trace=trace,
        )
