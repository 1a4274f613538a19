"""Ship and check the behaviour policies: walking backwards and stepping in place.

    python -m lmpc_jax.experiments.behaviours [--robot rabbit] [--seconds 20]

For each behaviour (`lmpc_jax.behaviours`), writes the seed policy of that behaviour to
`<out-dir>/<robot>_<behaviour>.json` (+ .npz), loads it back and walks it on flat ground in
both backends (the CPU runtime, MuJoCo C, and the training environment, MJX), and checks
the behaviour's criterion: backwards at least 2 m in 20 s, in place within 0.3 m of the
start for 20 s, without falling. Results go to results/behaviours_<robot>.{json,md}.
Exit code 0 when every check passes, 1 when one fails, 2 on bad input.

Compute and presentation: this module runs the walks (`walk_mujoco`, `walk_mjx`) and saves
`<results>.json`; `lmpc_jax.experiments.present.behaviours` draws `<results>.md` from that
file alone (`python -m experiments.present --experiments behaviours` redraws it).
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import sys

import numpy as np

from lmpc_jax.robots import ROBOTS

FLAT = "0:1"  #: flat ground (flat beyond the one-metre segment as well)


@dataclasses.dataclass(frozen=True)
class BehavioursConfig:
    """Write the behaviour policies of a robot and check them in both backends."""

    robot: str = ROBOTS[0]
    """robot: one of lmpc_jax.robots.ROBOTS (a behaviour needs settings in lmpc_jax.behaviours)"""
    behaviours: tuple[str, ...] = ("backward", "in_place")
    """behaviours to ship and check"""
    out_dir: str = "policies"
    """folder of the shipped policy files"""
    seconds: float | None = None
    """length of each check walk (s); None: the behaviour's own (20 s)"""
    backends: tuple[str, ...] = ("mujoco", "mjx")
    """backends the criteria are checked in"""
    noise_seeds: tuple[int, ...] = (1, 2, 3)
    """extra CPU-runtime walks with small seeded initial joint offsets (+-0.01 rad)"""
    ship: bool = True
    """write the policy files (False: check the files already in out_dir)"""
    controller_from: str | None = None
    """policy file (or shipped name) whose controller constants the written behaviour policies
    carry; None: the robot's default (Digit walking backwards: digit_slopes's robust
    controller, its level-start calibrations off; otherwise the description's own), 'none':
    the description's own constants"""
    results: str | None = None
    """results path without extension (.json and .md); None: results/behaviours_<robot>"""

    def validate(self):
        from lmpc_jax import behaviours
        from lmpc_jax.evaluate import BACKENDS, check_seconds
        from lmpc_jax.experiments._common import check_results_prefix
        from lmpc_jax.robots import get_robot

        check_results_prefix(self.results, "--results")
        robot = get_robot(self.robot)
        if not self.behaviours:
            raise ValueError("behaviours is empty; give at least one of backward, in_place")
        for b in self.behaviours:
            if b not in behaviours.CRITERIA:
                raise ValueError(
                    f"behaviour {b!r} has no criterion; choose from: "
                    f"{', '.join(behaviours.CRITERIA)}"
                )
            behaviours.behaviour(robot.name, b)
        for be in self.backends:
            if be not in BACKENDS:
                raise ValueError(f"backend {be!r} is unknown; choose from: {', '.join(BACKENDS)}")
        if self.seconds is not None:
            check_seconds(self.seconds)
        for s in self.noise_seeds:
            if isinstance(s, bool) or not isinstance(s, int) or s < 0:
                raise ValueError(f"--noise-seeds {s!r} must be integers >= 0")
        if self.ship:
            from lmpc_jax.safeio import check_writable_folder

            check_writable_folder(self.out_dir, "--out-dir")
            for b in self.behaviours:  # the source exists, of the same robot
                behaviour_robot(robot, b, self.controller_from)


def behaviour_robot(robot, name: str, controller_from: str | None = None):
    """(robot description with behaviour `name`'s policy's controller constants, where
    they come from or None): those of `controller_from` (a policy file or shipped name;
    None: the robot's `ExperimentDefaults.behaviour_controller` for that behaviour, with
    its behaviour_controller_changes; 'none': the description's own). ValueError (one
    line) for a file of another robot; PolicyFileError for a bad file."""
    from lmpc_jax import policy_file

    defaults = robot.experiments
    source = defaults.behaviour_controller.get(name) if controller_from is None else controller_from
    if source is None or source == "none":
        return robot, None
    pol = policy_file.load_policy(source)
    if pol.robot != robot.name:
        raise ValueError(
            f"--controller-from {source!r} is a policy of robot {pol.robot!r}; give a "
            f"{robot.name} policy (or none)"
        )
    controller = policy_file.robot_of(pol).controller
    if controller_from is None and defaults.behaviour_controller_changes:
        controller = dataclasses.replace(controller, **defaults.behaviour_controller_changes)
        controller.check()
    return dataclasses.replace(robot, controller=controller), source


def policy_path(out_dir: str, robot_name: str, name: str) -> str:
    return os.path.join(out_dir, f"{robot_name}_{name}.json")


def walk_mujoco(robot, params, seconds: float, track: str = FLAT, seed=None) -> dict:
    """A walk in the CPU runtime: fell, time_s, distance_m (end - start, m) and
    excursion_m (largest |x - x_start| over the walk, m)."""
    from lmpc_jax.deploy import Runner
    from lmpc_jax.evaluate import joint_noise

    runner = Runner(robot, params)
    res = runner.run(track, seconds, record=True, joint_noise=joint_noise(seed, runner.model.nu))
    x = np.asarray(res.trace["x"], np.float64)
    x_start = float(x[-1] - res.distance_m) if x.size else 0.0
    finite = x[np.isfinite(x)]
    excursion = float(np.max(np.abs(finite - x_start))) if finite.size else math.inf
    return {
        "backend": "mujoco",
        "seed": seed,
        "fell": bool(res.fell),
        "time_s": round(float(res.time_s), 4),
        "distance_m": round(float(res.distance_m), 4),
        "excursion_m": round(excursion, 4),
        "max_abs_pitch_deg": round(float(res.max_abs_pitch_deg), 3),
    }


def walk_mjx(robot, params, seconds: float, track: str = FLAT, seed=None) -> dict:
    """The same walk in MJX (the MJX episode), with the same metrics."""
    import jax
    import jax.numpy as jnp

    from lmpc_jax import terrain
    from lmpc_jax.env import LmpcEnv
    from lmpc_jax.episode import mjx as episode
    from lmpc_jax.world.start import seeded_joint_noise

    env = LmpcEnv.create(robot)
    world = {
        "track": terrain.breakpoints(terrain.parse_track(track)),
        "joint_noise": seeded_joint_noise(seed, env.model.nu),
    }
    world = jax.tree_util.tree_map(jnp.asarray, world)
    n_steps = int(round(seconds / env.dt))
    p = jax.tree_util.tree_map(lambda a: jnp.asarray(a, jnp.float32), params)
    names = ("steps", "distance", "excursion", "max_abs_pitch")
    out = jax.jit(lambda p, w: episode.run(env, p, w, n_steps, names))(p, world)
    out = jax.device_get(out)
    alive, steps, exc, dist, mp = (
        not out["fell"],
        out["steps"],
        out["excursion"],
        out["distance"],
        out["max_abs_pitch"],
    )
    return {
        "backend": "mjx",
        "seed": seed,
        "fell": bool(not alive),
        "time_s": round(float(steps) * env.dt, 4),
        "distance_m": round(float(dist), 4),
        "excursion_m": round(float(exc), 4),
        "max_abs_pitch_deg": round(math.degrees(float(mp)), 3),
    }


def check_policy(robot, params, name: str, backends=("mujoco",), seconds=None, noise_seeds=()):
    """Walk a behaviour policy and check its criterion. Returns a list of rows."""
    from lmpc_jax import behaviours

    crit = behaviours.CRITERIA[name]
    secs = float(crit.seconds if seconds is None else seconds)
    runs = []
    for be in backends:
        walk = walk_mujoco if be == "mujoco" else walk_mjx
        runs.append(walk(robot, params, secs))
        if be == "mujoco":
            runs += [walk(robot, params, secs, seed=s) for s in noise_seeds]
    rows = []
    for r in runs:
        ok = crit.check(r["fell"], r["distance_m"], r["excursion_m"])
        rows.append({"behaviour": name, "robot": robot.name, "seconds": secs, **r, "passed": ok})
    return rows


def failed_checks(rows) -> str | None:
    """One line naming each behaviour whose walks failed its criterion: how many walks
    failed, and the first one's backend, length, seed and what it missed (the measured
    value and the threshold); None when every walk passed."""
    from lmpc_jax import behaviours

    parts = []
    for name in dict.fromkeys(r["behaviour"] for r in rows):
        walks = [r for r in rows if r["behaviour"] == name]
        bad = [r for r in walks if not r["passed"]]
        if not bad:
            continue
        r = bad[0]
        fell_at = r["time_s"] if r["fell"] else None
        missed = behaviours.CRITERIA[name].failures(
            r["fell"], r["distance_m"], r["excursion_m"], fell_at
        )
        seed = "no joint offsets" if r["seed"] is None else f"joint-offset seed {r['seed']}"
        parts.append(
            f"{name} failed {len(bad)} of {len(walks)} walk(s) (first: {r['backend']}, "
            f"{r['seconds']:g} s, {seed}: {' and '.join(missed)})"
        )
    return "; ".join(parts) or None


def run(cfg: BehavioursConfig, log=print) -> list[dict]:
    """Ship and check the behaviour policies, save `<results>.json`, then draw
    `<results>.md` from it (`present.behaviours.write`). Returns the rows."""
    from lmpc_jax import behaviours, policy_file
    from lmpc_jax.experiments._common import read_json
    from lmpc_jax.experiments.present import behaviours as present
    from lmpc_jax.robots import get_robot

    described = get_robot(cfg.robot)
    rows = []
    for name in cfg.behaviours:
        path = policy_path(cfg.out_dir, described.name, name)
        if cfg.ship:
            robot, controller_source = behaviour_robot(described, name, cfg.controller_from)
            b = behaviours.behaviour(robot.name, name)
            meta = {
                "behaviour": name,
                "source": "hand-tuned seed of lmpc_jax.behaviours (grid search in the CPU "
                "runtime), not trained",
                "description": b.description,
                "criterion": dataclasses.asdict(behaviours.CRITERIA[name]),
                "command": f"python -m lmpc_jax.experiments.behaviours --robot {robot.name}",
            }
            if controller_source is not None:
                meta["controller_from"] = os.path.basename(controller_source).removesuffix(".json")
            policy_file.save_policy(path, robot, behaviours.seed_params(robot, name), meta=meta)
            log(f"wrote {path}")
        pol = policy_file.load_policy(path)
        for row in check_policy(  # with the file's own controller constants
            policy_file.robot_of(pol), pol.params, name, cfg.backends, cfg.seconds, cfg.noise_seeds
        ):
            row["policy"] = path
            rows.append(row)
            log(json.dumps(row))
    out = cfg.results or os.path.join("results", f"behaviours_{described.name}")
    os.makedirs(os.path.dirname(os.path.abspath(out)), exist_ok=True)
    from lmpc_jax.experiments._common import write_json

    write_json(out + ".json", {"command": command_line(cfg), "rows": rows}, indent=2)
    present.write(read_json(out + ".json"), out, described.name)
    log(f"wrote {out}.json and {out}.md")
    return rows


def command_line(cfg: BehavioursConfig) -> str:
    return f"python -m lmpc_jax.experiments.behaviours --robot {cfg.robot}"


def main(argv=None):
    from lmpc_jax import config_cli

    prog = "python -m lmpc_jax.experiments.behaviours"
    cfg = config_cli.parse(BehavioursConfig, argv, prog=prog)
    failed = failed_checks(run(cfg))
    if failed is None:
        return 0
    print(f"{config_cli._prog(prog)}: check failed: {failed}", file=sys.stderr)
    return 1


if __name__ == "__main__":
    sys.exit(main())
