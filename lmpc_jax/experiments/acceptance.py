"""Walk a policy on incline-plateau-decline tracks in both backends: the acceptance table.

    python -m experiments.acceptance --policy policies/rabbit_nominal.json \\
        [--slopes 7 11 13 15 17 20] [--seconds 20] [--json]

Each slope s gives two tracks, incline first "0:1,s:3,0:2,-s:3,0:3" and decline first
"0:1,-s:3,0:2,s:3,0:3"; `--new-terrain` adds the rows of the new terrain types
(`NEW_TERRAIN`: +-10 deg bumps of 0.25 m, stairs of 4 cm x 30 cm 10 up and 10 down,
rough ground of +-2 cm, cross-slopes of +-10 deg alone and with +-10 deg pitch).
`--terrain geometry` walks on the track's real geometry (every body colliding,
`lmpc_jax.world.terrain_window`) instead of the support patches; `--no-mjx` skips MJX.
Prints a Markdown table (MuJoCo C and MJX: fell, distance, time)
and the MJX-vs-C distance difference over the first 10 s of each track. A walk passes
without a fall and at least `min_distance` m (default: the policy's robot's,
`RobotSpec.experiments.acceptance_min_distance_m`: 4 m Rabbit, 3 m Digit). The walks run
in `run` (`evaluate.evaluate` in MuJoCo C, `evaluate.evaluate_mjx_batch` in MJX).
"""

from __future__ import annotations

import dataclasses
import json
import math
import sys


@dataclasses.dataclass(frozen=True)
class Acceptance:
    policy: str = "policies/rabbit_nominal.json"
    """exported policy to walk"""
    slopes: tuple[float, ...] = (7.0, 11.0, 13.0, 15.0, 17.0, 20.0)
    """slope magnitudes (deg)"""
    seconds: float = 20.0
    """length of each walk (s)"""
    min_distance: float | None = None
    """distance (m) a walk must cover to pass; None: the robot's (4 m Rabbit, 3 m Digit)"""
    compare_seconds: float = 10.0
    """length of the MJX-vs-C comparison walks (s)"""
    json: bool = False
    """print JSON instead of Markdown"""
    terrain: str = "patches"
    """patches (a support plane under each foot) or geometry (the track's real pieces)"""
    new_terrain: bool = False
    """also walk the new terrain types (NEW_TERRAIN)"""
    mjx: bool = True
    """also walk in MJX (and compare it with MuJoCo C)"""
    controller: str = "numpy"
    """controller of the MuJoCo C walks: numpy (the Python one) or c (the generated C
    controller, compiled with the system cc, in the loop as on a robot)"""

    def validate(self):
        from lmpc_jax.evaluate import check_seconds

        check_seconds(self.seconds)
        check_seconds(self.compare_seconds, "--compare-seconds")
        for s in self.slopes:
            if not 0 <= abs(s) <= 35:
                raise ValueError(f"slope {s!r} deg is out of range; allowed 0..35")
        if self.terrain not in ("patches", "geometry"):
            raise ValueError(f"--terrain {self.terrain!r} is not allowed; use patches or geometry")
        if self.controller not in ("numpy", "c"):
            raise ValueError(f"--controller {self.controller!r} is not allowed; use numpy or c")
        d = self.min_distance
        if d is not None and not (math.isfinite(d) and d >= 0):
            raise ValueError(f"--min-distance {d!r} must be a finite number >= 0 m (or None)")

    def resolved(self) -> Acceptance:
        """This config with min_distance set (None: the policy's robot's default)."""
        if self.min_distance is not None:
            return self
        from lmpc_jax.policy_file import load_policy
        from lmpc_jax.robots import get_robot

        robot = get_robot(load_policy(self.policy).robot)
        return dataclasses.replace(
            self, min_distance=float(robot.experiments.acceptance_min_distance_m)
        )


def tracks_for(slopes):
    out = []
    for s in slopes:
        for sign in (1, -1):
            a = sign * s
            out.append(f"0:1,{a:g}:3,0:2,{-a:g}:3,0:3")
    return out


#: the new terrain types' rows (held-out issue rows; cross-slopes matter for 3D robots)
NEW_TERRAIN = (
    "0:1," + ",".join(["10:0.25", "-10:0.25"] * 12) + ",0:20",
    "0:1,stairs:10:0.04:0.3,0:1,stairs:10:-0.04:0.3,0:20",
    "0:1,rough:25:0.02:9001,0:20",
    "0:1,0:3:10,0:2,0:3:-10,0:20",
    "0:1,10:3:10,0:2,-10:3:-10,0:20",
)


def _walks_c(robot, params, tracks, seconds, terrain_mode, controller="numpy"):
    """One walk per track in MuJoCo C (no joint offsets), batched: `evaluate` rows.
    controller: "numpy" or "c" (the generated C controller in the loop)."""
    import numpy as np

    from lmpc_jax import terrain
    from lmpc_jax.codegen.runtime import NoCompilerError
    from lmpc_jax.episode.cpu import Episodes
    from lmpc_jax.evaluate import EVAL_METRICS, summary

    eps = Episodes(robot, terrain=terrain_mode)
    R = len(tracks)
    worlds = {"track": terrain.stack_tracks(tracks), "joint_noise": np.zeros((R, eps.nu))}
    p = {
        k: np.broadcast_to(np.asarray(v, np.float64), (R,) + np.shape(v)) for k, v in params.items()
    }
    n_steps = max(1, int(round(seconds / eps.dt)))
    try:
        out = eps.run(p, worlds, n_steps, EVAL_METRICS, controller=controller)
    except NoCompilerError as e:  # the environment lacks a (working) C compiler: exit 3
        from lmpc_jax.safeio import EnvironmentUnavailableError

        raise EnvironmentUnavailableError(f"--controller c: {e}") from None
    keys = ("fell", "steps")
    return [
        summary(
            robot,
            "mujoco",
            *(out[k][j] for k in keys),
            eps.dt,
            out["distance"][j],
            out["max_abs_pitch"][j],
            out["max_abs_roll"][j],
        )
        for j in range(R)
    ]


def _walks_mjx(robot, params, tracks, seconds, terrain_mode):
    """One walk per track in MJX: `evaluate.evaluate_mjx_batch`, or its twin on the
    real-geometry environment."""
    from lmpc_jax.evaluate import evaluate_mjx_batch

    if terrain_mode == "patches":
        return evaluate_mjx_batch(robot, params, tracks, seconds)
    import jax
    import jax.numpy as jnp

    from lmpc_jax.env import LmpcEnv
    from lmpc_jax.episode import mjx as episode
    from lmpc_jax.evaluate import EVAL_METRICS, mjx_worlds, summary

    env = LmpcEnv.create_geometry(robot, tracks=list(tracks))
    n = len(tracks)
    w = mjx_worlds(tracks, [()] * n, [None] * n, env.nu)
    w = jax.tree_util.tree_map(jnp.asarray, w)
    p = jax.tree_util.tree_map(lambda x: jnp.asarray(x, jnp.float32), params)
    n_steps = int(round(seconds / env.dt))
    out = jax.device_get(
        jax.jit(lambda w: episode.batched(env, p, w, n_steps, EVAL_METRICS, shared_params=True))(w)
    )
    return [
        summary(
            robot,
            "mjx",
            out["fell"][j],
            out["steps"][j],
            env.dt,
            out["distance"][j],
            out["max_abs_pitch"][j],
            out["max_abs_roll"][j],
        )
        for j in range(n)
    ]


def run(cfg: Acceptance) -> list[dict]:
    from lmpc_jax.policy_file import load_policy, robot_of
    from lmpc_jax.terrain import parse_track

    cfg = cfg.resolved()
    pol = load_policy(cfg.policy)
    robot = robot_of(pol)
    specs = tracks_for(cfg.slopes) + (list(NEW_TERRAIN) if cfg.new_terrain else [])
    tracks = [parse_track(s) for s in specs]
    c_all = _walks_c(robot, pol.params, tracks, cfg.seconds, cfg.terrain, cfg.controller)
    c10_all = _walks_c(robot, pol.params, tracks, cfg.compare_seconds, cfg.terrain, cfg.controller)
    none = [None] * len(specs)
    mjx = _walks_mjx(robot, pol.params, tracks, cfg.seconds, cfg.terrain) if cfg.mjx else none
    mjx10 = (
        _walks_mjx(robot, pol.params, tracks, cfg.compare_seconds, cfg.terrain) if cfg.mjx else none
    )
    rows = []
    for spec, c, c10, j, j10 in zip(specs, c_all, c10_all, mjx, mjx10, strict=True):
        d = c10["distance_m"]
        agree = float("nan")
        if j10 is not None and abs(d) > 1e-6:
            agree = abs(j10["distance_m"] - d) / abs(d)
        rows.append(
            {
                "track": spec,
                "terrain": cfg.terrain,
                "controller": cfg.controller,
                "mujoco": c,
                "mjx": j,
                "pass_mujoco": (not c["fell"]) and c["distance_m"] >= cfg.min_distance,
                "pass_mjx": None
                if j is None
                else (not j["fell"]) and j["distance_m"] >= cfg.min_distance,
                "mjx_vs_c_10s": round(agree, 4),
            }
        )
    return rows


def markdown(rows, seconds) -> str:
    c = ", C controller" if rows and rows[0].get("controller") == "c" else ""
    head = (
        f"| track | MuJoCo C{c}: {seconds:g} s | MJX: {seconds:g} s | MJX vs C distance, 10 s |\n"
        "|---|---|---|---|"
    )
    lines = [head]
    for r in rows:
        cells = []
        for b in ("mujoco", "mjx"):
            x = r[b]
            if x is None:
                cells.append("-")
                continue
            cells.append(
                f"fell at {x['time_s']:.1f} s, {x['distance_m']:.2f} m"
                if x["fell"]
                else f"walked {x['distance_m']:.2f} m"
            )
        agree = "-" if r["mjx"] is None else f"{100 * r['mjx_vs_c_10s']:.1f} %"
        lines.append(f"| `{r['track']}` | {cells[0]} | {cells[1]} | {agree} |")
    return "\n".join(lines)


def report(cfg: Acceptance):
    cfg = cfg.resolved()
    rows = run(cfg)
    if cfg.json:
        print(json.dumps(rows))
        return rows
    print(markdown(rows, cfg.seconds))
    ok_c = sum(r["pass_mujoco"] for r in rows)
    ok_j = sum(bool(r["pass_mjx"]) for r in rows)
    print(
        f"\npassed (no fall, >= {cfg.min_distance:g} m): MuJoCo C {ok_c}/{len(rows)}, "
        f"MJX {ok_j}/{len(rows)}"
    )
    return rows


def main(argv=None):
    from lmpc_jax import config_cli

    return config_cli.run_main(Acceptance, report, argv, prog="python -m experiments.acceptance")


if __name__ == "__main__":
    sys.exit(main())
