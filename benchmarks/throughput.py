"""Env-steps/s of a training rollout (physics + controller), side by side with the peers.

    python benchmarks/throughput.py --robot rabbit --json [--batch 16 64 256] [--seconds 2]

Measured in one run, on the same episodes (the seed policy on flat ground, so nothing
falls and every backend does the same work):
  default                  the default training backend on this machine (auto)
  mujoco_loop              one MuJoCo C simulation at a time with the numpy controller
                           (the paper's gym-style setup)
  mujoco_batch_controller  mujoco.batch on all cores, closed loop with the vectorised
                           numpy controller (our CPU backend)
  mujoco_batch_c_controller the same with the generated C controller stepping the whole
                           batch in one call per control step (lmpc_jax.codegen; None
                           without a C compiler)
  mujoco_batch_physics     mujoco.batch physics alone (the ceiling): the same walk's
                           physics replayed in one call, its recorded controls and
                           patch poses set before every substep (`WalkReplay`)
  mujoco_batch_controller_geometry  mujoco_batch_controller with the terrain as real
                           geometry (world.terrain_window: a window of boxes, every body
                           colliding) instead of the support patches
  mjx                      MJX, vmapped and scanned, jitted (timed after compilation)
  mjx_geometry             MJX with the real-geometry terrain (its default layout: each
                           robot geom against its own boxes, the pieces under it; the
                           robot's mjx_terrain_contacts most penetrating contacts kept)
  mjx_geometry_every_contact  the same keeping every pair's contacts (one per pair and
                           box corner, touching or not: mjx_terrain_contacts = 0), for the
                           ratio
  mjx_geometry_window      MJX with the window layout (every geom against the 16 boxes
                           around the torso, as MuJoCo C collides), for the ratio
steps are physics steps (a control step is robot.n_substeps of them). The MuJoCo C rows
of a batch size are timed --repeats times, interleaved, and each keeps its best: on a
shared machine the ratios between rows are then taken at like load. `paired_ratios`
are the medians, over the repeats, of the ratios within one repeat (rows timed one
after the other): less swayed than the ratio of bests by one repeat that caught a
quiet moment.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time

import numpy as np

sys.path.insert(0, __file__.rsplit("/", 1)[0])
from _common import device_name  # noqa: E402


def _batch_inputs(robot, n):
    from lmpc_jax import policy, terrain

    p = policy.seed_params(robot)
    pb = {k: np.broadcast_to(v, (n,) + v.shape).copy() for k, v in p.items()}
    trk = terrain.stack_tracks([terrain.parse_track("0:200")] * n, 1)
    noise = np.zeros((n, len(robot.joint_names)))
    return pb, {"track": trk, "joint_noise": noise}


def bench_loop(robot, seconds, n_episodes=2):
    from lmpc_jax import policy
    from lmpc_jax.deploy import Runner

    r = Runner(robot, policy.seed_params(robot))
    t = time.perf_counter()
    steps = 0
    for _ in range(n_episodes):
        res = r.run("0:200", seconds)
        steps += int(round(res.time_s / r.dt)) * robot.n_substeps
    return steps / (time.perf_counter() - t)


def bench_batch_controller(robot, n, seconds, controller=None, terrain="patches"):
    """A function timing one closed-loop batch rollout (steps/s), warmed up (compiled)."""
    from lmpc_jax.episode.cpu import Episodes
    from lmpc_jax.episode.metrics import TRAINING

    cpu = Episodes(robot, terrain=terrain)
    pb, worlds = _batch_inputs(robot, n)
    n_steps = int(round(seconds / cpu.dt))
    cpu.run(pb, worlds, 2, metrics=TRAINING, controller=controller)  # warm up (and compile)

    def timed():
        t = time.perf_counter()
        out = cpu.run(pb, worlds, n_steps, metrics=TRAINING, controller=controller)
        rate = float(out["steps"].sum()) * robot.n_substeps / (time.perf_counter() - t)
        _nothing_fell(out, f"mujoco batch, {terrain}, controller {controller or 'numpy'}")
        return rate

    return timed


def bench_batch_physics(robot, n, seconds):
    """A function timing the physics alone (steps/s): `WalkReplay`."""
    return WalkReplay(robot, n, seconds).rate


class WalkReplay:
    """The physics-only ceiling: the benchmark's own walk, its physics replayed in one call.

    The seed policy's closed-loop episodes of `_batch_inputs` (numpy controller, patches)
    are run once and recorded: the start state, and before every physics call the
    controls and the support patches' poses. `rate()` replays them through
    mujoco.batch's `rollout` (one call for the whole episode, the controls and patch
    poses set before each substep) and gives its physics steps/s: the same physics as the
    closed loop (checked: the replay ends in the walk's own state), without the controller,
    the sensing, the bookkeeping or the per-control-step calls. A robot whose controller
    also schedules its actuator gains (Digit: per-simulation model fields, which a rollout
    cannot change) is replayed call by call instead, the recorded gains written before
    each (`calls` says which: 1, or one per control step).

    (Until 2026-12-24 the ceiling was the robot "held in its start pose" by constant
    controls: Rabbit, a point-footed planar biped, cannot stand so and toppled within
    about 0.6 s, falling through the ground with no contacts for the rest of the
    episode, physics far cheaper than a walk's.)
    """

    def __init__(self, robot, n: int, seconds: float):
        import mujoco
        from mujoco import batch as mjbatch

        from lmpc_jax.episode.cpu import Episodes
        from lmpc_jax.episode.metrics import TRAINING

        cpu = Episodes(robot)
        pb, worlds = _batch_inputs(robot, n)
        n_steps = int(round(seconds / cpu.dt))
        b = cpu.batch(n)
        calls, start = [], []
        step = mjbatch.Batch.step

        def recording_step(batch, ids=None, nstep=1, **kw):
            if batch is b:
                if ids is not None:
                    raise RuntimeError("the benchmark's walk stepped a part of the batch")
                if not start:
                    start.append(b.state.copy())
                u = (b.ctrl, b.mocap_pos.reshape(n, -1), b.mocap_quat.reshape(n, -1))
                fields = {name: b.expand(name).copy() for name in cpu._expanded}
                calls.append((int(nstep), np.concatenate(u, axis=1), fields))
            return step(batch, ids, nstep, **kw)

        mjbatch.Batch.step = recording_step
        try:
            out = cpu.run(pb, worlds, n_steps, metrics=TRAINING)
        finally:
            mjbatch.Batch.step = step
        _nothing_fell(out, "the walk the physics ceiling replays")
        self.end = b.qpos.copy()
        self.start = start[0]
        # (n, physics steps, ctrl + mocap_pos + mocap_quat: mjSTATE_USER's bit order)
        self.control = np.ascontiguousarray(
            np.concatenate([np.repeat(u[:, None], k, axis=1) for k, u, _ in calls], axis=1)
        )
        #: the per-simulation model fields the walk wrote (gain scheduling), call by call
        self.fields = [f for _, _, f in calls] if calls[0][2] else None
        self.nsteps = [k for k, _, _ in calls]
        self.calls = 1 if self.fields is None else len(calls)
        self.spec = int(
            mujoco.mjtState.mjSTATE_CTRL
            | mujoco.mjtState.mjSTATE_MOCAP_POS
            | mujoco.mjtState.mjSTATE_MOCAP_QUAT
        )
        width = mujoco.mj_stateSize(cpu.model, self.spec)
        if self.control.shape[2] != width:
            raise RuntimeError(f"replay controls of width {self.control.shape[2]}, not {width}")
        self.batch = mjbatch.Batch(cpu.model, nsim=n, nthread=cpu.nthread)
        self._replay()  # warm up, and check that the replay is the walk's physics
        if not np.allclose(self.batch.qpos, self.end, rtol=0.0, atol=1e-9):
            err = float(np.abs(self.batch.qpos - self.end).max())
            raise RuntimeError(f"the replay is not the walk's physics (qpos off by {err:.3g})")

    def _replay(self) -> float:
        b = self.batch
        b.state[:] = self.start
        if self.fields is None:
            t = time.perf_counter()
            b.rollout(
                self.control.shape[1], control=self.control, control_spec=self.spec, record=()
            )
            return time.perf_counter() - t
        views = {name: b.expand(name) for name in self.fields[0]}
        nu, nmocap = self.batch.ctrl.shape[1], self.batch.mocap_pos.shape[1]
        ctrl, mpos, mquat = b.ctrl, b.mocap_pos, b.mocap_quat
        t = time.perf_counter()
        k = 0
        for nstep, fields in zip(self.nsteps, self.fields, strict=True):
            u = self.control[:, k]
            ctrl[:] = u[:, :nu]
            mpos[:] = u[:, nu : nu + 3 * nmocap].reshape(-1, nmocap, 3)
            mquat[:] = u[:, nu + 3 * nmocap :].reshape(-1, nmocap, 4)
            for name, value in fields.items():
                views[name][:] = value
            b.step(nstep=nstep)
            k += nstep
        return time.perf_counter() - t

    def rate(self) -> float:
        """Physics steps/s of one replay of the whole walk."""
        return self.control.shape[0] * self.control.shape[1] / self._replay()


def bench_mjx(robot, n, seconds, terrain="patches", per_geom=None):
    import jax
    import jax.numpy as jnp

    from lmpc_jax.env import LmpcEnv
    from lmpc_jax.episode import mjx as episode

    pb, worlds = _batch_inputs(robot, n)
    if terrain == "patches":
        env = LmpcEnv.create(robot)
    else:  # the boxes the track needs (per_geom None) or a layout given
        env = LmpcEnv.create_geometry(robot, per_geom=per_geom, tracks=worlds["track"])
    pb, worlds = jax.tree_util.tree_map(jnp.asarray, (pb, worlds))
    n_steps = int(round(seconds / env.dt))
    fn = jax.jit(lambda a, w: episode.batched(env, a, w, n_steps))
    jax.block_until_ready(fn(pb, worlds))
    t = time.perf_counter()
    out = jax.block_until_ready(fn(pb, worlds))
    rate = float(np.sum(out["steps"])) * robot.n_substeps / (time.perf_counter() - t)
    _nothing_fell(out, f"mjx, {terrain}")
    return rate


def _paired_ratios(rates: dict) -> dict:
    """The medians over the repeats of each controller row over the physics row timed in
    the same repeat (rates: row -> steps/s per repeat)."""
    phys = np.asarray(rates["mujoco_batch_physics"])
    rows = {
        "numpy_controller_vs_batch_physics": "mujoco_batch_controller",
        "c_controller_vs_batch_physics": "mujoco_batch_c_controller",
    }
    return {
        name: round(float(np.median(np.asarray(rates[row]) / phys)), 3) if row in rates else None
        for name, row in rows.items()
    }


def _nothing_fell(out, row: str) -> None:
    """The rows compare like work only if every episode walks the whole time."""
    fell = int(np.sum(np.asarray(out["fell"])))
    if fell:
        raise RuntimeError(f"{row}: {fell} episodes fell on the flat benchmark track")


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--robot", default="rabbit")
    p.add_argument("--batch", type=int, nargs="+", default=[16, 64, 256])
    p.add_argument("--seconds", type=float, default=2.0, help="simulated seconds per episode")
    p.add_argument("--skip-mjx", action="store_true", help="leave out MJX (slow to compile)")
    p.add_argument(
        "--skip-mjx-geometry", action="store_true", help="leave out the MJX geometry row"
    )
    p.add_argument(
        "--repeats", type=int, default=3, help="timings of each MuJoCo C row (best kept)"
    )
    p.add_argument("--json", action="store_true")
    a = p.parse_args(argv)
    from lmpc_jax.codegen.runtime import find_compiler
    from lmpc_jax.episode import resolve_backend
    from lmpc_jax.robots import get_robot

    robot = get_robot(a.robot)
    default = resolve_backend("auto")
    has_cc = find_compiler() is not None
    per_batch, repeats = {}, {}
    for n in a.batch:
        timers = {
            "mujoco_batch_controller": bench_batch_controller(robot, n, a.seconds),
            "mujoco_batch_physics": bench_batch_physics(robot, n, a.seconds),
            "mujoco_batch_controller_geometry": bench_batch_controller(
                robot, n, a.seconds, terrain="geometry"
            ),
        }
        if has_cc:
            timers["mujoco_batch_c_controller"] = bench_batch_controller(robot, n, a.seconds, "c")
        row = dict.fromkeys(timers, 0.0)
        rates = {key: [] for key in timers}
        for _ in range(max(1, a.repeats)):  # interleaved: each row sees the same load
            for key, timed in timers.items():
                rates[key].append(timed())
                row[key] = max(row[key], rates[key][-1])
        repeats[n] = rates
        if not a.skip_mjx or default == "mjx":
            row["mjx"] = bench_mjx(robot, n, a.seconds)
            if not a.skip_mjx_geometry:
                row["mjx_geometry"] = bench_mjx(robot, n, a.seconds, terrain="geometry")
                every = dataclasses.replace(robot, mjx_terrain_contacts=0)
                row["mjx_geometry_every_contact"] = bench_mjx(
                    every, n, a.seconds, terrain="geometry"
                )
                row["mjx_geometry_window"] = bench_mjx(
                    robot, n, a.seconds, terrain="geometry", per_geom=0
                )
        row["default"] = row["mjx"] if default == "mjx" else row["mujoco_batch_controller"]
        per_batch[n] = row
    loop = bench_loop(robot, a.seconds)
    best = max(per_batch, key=lambda n: per_batch[n]["default"])
    steps = {k: round(v, 1) for k, v in per_batch[best].items()}
    steps["mujoco_loop"] = round(loop, 1)
    steps.setdefault("mjx", None)
    steps.setdefault("mjx_geometry", None)
    steps.setdefault("mjx_geometry_every_contact", None)
    steps.setdefault("mjx_geometry_window", None)
    steps.setdefault("mujoco_batch_c_controller", None)
    out = {
        "robot": robot.name,
        "device": device_name(),
        "default_backend": default,
        "batch": best,
        "steps_per_s": steps,
        "ratios": {
            "default_vs_loop": round(steps["default"] / loop, 3),
            "default_vs_batch_physics": round(steps["default"] / steps["mujoco_batch_physics"], 3),
            "numpy_controller_vs_batch_physics": round(
                steps["mujoco_batch_controller"] / steps["mujoco_batch_physics"], 3
            ),
            "geometry_vs_patches_mujoco": round(
                steps["mujoco_batch_controller_geometry"] / steps["mujoco_batch_controller"], 3
            ),
            "geometry_vs_patches_mjx": None
            if steps["mjx_geometry"] is None or steps["mjx"] is None
            else round(steps["mjx_geometry"] / steps["mjx"], 3),
            "geometry_every_contact_vs_patches_mjx": None
            if steps["mjx_geometry_every_contact"] is None or steps["mjx"] is None
            else round(steps["mjx_geometry_every_contact"] / steps["mjx"], 3),
            "geometry_window_vs_patches_mjx": None
            if steps["mjx_geometry_window"] is None or steps["mjx"] is None
            else round(steps["mjx_geometry_window"] / steps["mjx"], 3),
            "c_controller_vs_batch_physics": None
            if steps["mujoco_batch_c_controller"] is None
            else round(steps["mujoco_batch_c_controller"] / steps["mujoco_batch_physics"], 3),
        },
        "paired_ratios": _paired_ratios(repeats[best]),
        "per_batch": {str(n): {k: round(v, 1) for k, v in r.items()} for n, r in per_batch.items()},
    }
    print(json.dumps(out) if a.json else json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
