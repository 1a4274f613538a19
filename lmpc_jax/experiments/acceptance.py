"""Walk a policy on incline-plateau-decline tracks in both backends: the acceptance table.

    python -m experiments.acceptance --policy policies/rabbit_slopes.json \\
        [--slopes 7 11 13 15 17 20] [--seconds 20] [--json]

Each slope s gives two tracks, incline first "0:1,s:3,0:2,-s:3,0:3" and decline first
"0:1,-s:3,0:2,s:3,0:3". Prints a Markdown table (MuJoCo C and MJX: fell, distance, time)
and the MJX-vs-C distance difference over the first 10 s of each track. A walk passes
without a fall and at least `min_distance` m (default: the policy's robot's,
`RobotSpec.experiments.acceptance_min_distance_m`: 4 m Rabbit, 3 m Digit). The walks run
in `run` (`evaluate.evaluate` in MuJoCo C, `evaluate.evaluate_mjx_batch` in MJX).
"""

from __future__ import annotations

import dataclasses
import json
import sys


@dataclasses.dataclass(frozen=True)
class Acceptance:
    policy: str = "policies/rabbit_slopes.json"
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

    def validate(self):
        from lmpc_jax.evaluate import check_seconds

        check_seconds(self.seconds)
        check_seconds(self.compare_seconds)
        for s in self.slopes:
            if not 0 <= abs(s) <= 35:
                raise ValueError(f"slope {s!r} deg is out of range; allowed 0..35")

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


def run(cfg: Acceptance) -> list[dict]:
    from lmpc_jax.evaluate import evaluate, evaluate_mjx_batch
    from lmpc_jax.policy_file import load_policy, robot_of
    from lmpc_jax.terrain import parse_track

    cfg = cfg.resolved()
    pol = load_policy(cfg.policy)
    robot = robot_of(pol)
    specs = tracks_for(cfg.slopes)
    tracks = [parse_track(s) for s in specs]
    mjx = evaluate_mjx_batch(robot, pol.params, tracks, cfg.seconds)
    mjx10 = evaluate_mjx_batch(robot, pol.params, tracks, cfg.compare_seconds)
    rows = []
    for spec, t, j, j10 in zip(specs, tracks, mjx, mjx10, strict=True):
        c = evaluate(robot, pol.params, t, cfg.seconds, "mujoco")
        c10 = evaluate(robot, pol.params, t, cfg.compare_seconds, "mujoco")
        d = c10["distance_m"]
        agree = abs(j10["distance_m"] - d) / abs(d) if abs(d) > 1e-6 else float("nan")
        rows.append(
            {
                "track": spec,
                "mujoco": c,
                "mjx": j,
                "pass_mujoco": (not c["fell"]) and c["distance_m"] >= cfg.min_distance,
                "pass_mjx": (not j["fell"]) and j["distance_m"] >= cfg.min_distance,
                "mjx_vs_c_10s": round(agree, 4),
            }
        )
    return rows


def markdown(rows, seconds) -> str:
    head = (
        f"| track | MuJoCo C: {seconds:g} s | MJX: {seconds:g} s | MJX vs C distance, 10 s |\n"
        "|---|---|---|---|"
    )
    lines = [head]
    for r in rows:
        cells = []
        for b in ("mujoco", "mjx"):
            x = r[b]
            cells.append(
                f"fell at {x['time_s']:.1f} s, {x['distance_m']:.2f} m"
                if x["fell"]
                else f"walked {x['distance_m']:.2f} m"
            )
        lines.append(
            f"| `{r['track']}` | {cells[0]} | {cells[1]} | {100 * r['mjx_vs_c_10s']:.1f} % |"
        )
    return "\n".join(lines)


def report(cfg: Acceptance):
    cfg = cfg.resolved()
    rows = run(cfg)
    if cfg.json:
        print(json.dumps(rows))
        return rows
    print(markdown(rows, cfg.seconds))
    ok_c = sum(r["pass_mujoco"] for r in rows)
    ok_j = sum(r["pass_mjx"] for r in rows)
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
