"""Robustness: success rates with 95 % intervals against single factors and presets.

    python -m experiments.robustness --robot rabbit [--episodes 200 --seconds 20 --seed 9001]

Five policies by default, each with its key and label: `seed` (the untrained seed,
`policy.seed_params`), `nominal` (trained without randomisation,
policies/<robot>_nominal.json), `randomised` (fine-tuned with it,
policies/<robot>_randomised.json), `seedc` (the untrained seed with the shipped policy's
controller constants, `seed@policies/<robot>_slopes.json`) and `shipped`
(policies/<robot>_slopes.json); `--policies seed KEY=PATH ...` names others. A missing file
is reported in one line and skipped. Each policy walks N episodes (`stats.evaluate_many`,
batched) of `seconds` in every condition:

- nominal: random tracks (`--tracks`, default random:15:0.5:3: slopes within +-15 deg,
  segments of 0.5-3 m), nominal world;
- each factor swept alone, the others nominal (`FACTORS`): IMU pitch bias, IMU roll bias
  (robots that measure a torso roll only), control latency, motor strength, mass scale,
  friction, terrain-perception pitch bias (robots with terrain perception only,
  `RobotSpec.terrain_sensing`) as fixed randomisation specs
  `{key: [v, v]}` on the random tracks; a longitudinal push of increasing force (fx, N, for
  PUSH_DUR_S from PUSH_T_S) on the random tracks; single long slopes `0:1,S:20`;
- the randomisation presets (`--presets`, default moderate and hard) on the random tracks.

Every condition and policy uses the same seed, so the episodes share their tracks and
initial states (paired comparisons); a factor's nominal value is the nominal condition (run
once). The seed must be a held-out TEST seed (`lmpc_jax.protocol`; default 9001) unless
`--allow-tuning-seed`. The "learning check": under `hard`, does the randomised policy's 95 %
interval lie strictly above the seed's?

Grids: `FACTORS` (5-7 values each); a robot may replace them
(`RobotSpec.experiments.robustness_grids`), and `--grid FACTOR=V1,V2,...` replaces them
for one run. The plan (conditions x policies x episodes) is printed before anything runs
(`--dry-run`: only that).

Compute and presentation: this module saves results/robustness_<robot>.json;
`lmpc_jax.experiments.present.robustness` draws `.md` (table) and `.png` (figure) from it.
Redraw: `python -m experiments.present --experiments robustness --robots <robot>`.
"""

from __future__ import annotations

import dataclasses
import os
import sys
import time

from lmpc_jax import protocol
from lmpc_jax.experiments._common import (
    check_grid_walks,
    check_results_prefix,
    counted,
    read_json,
    write_json,
)
from lmpc_jax.experiments._robustness_plan import (  # noqa: F401  (re-exported)
    DEFAULT_TRACKS,
    FACTOR_NAMES,
    FACTORS,
    NOMINAL_LABEL,
    PUSH_DUR_S,
    PUSH_T_S,
    SLOPE_TRACK,
    Factor,
    factors,
    grids,
    plan,
    world_of,
)
from lmpc_jax.robots import ROBOTS

DEFAULT_PRESETS = ("moderate", "hard")
#: the learning check: under this preset, candidate's interval strictly above baseline's
CHECK_PRESET, CHECK_BASELINE, CHECK_CANDIDATE = "hard", "seed", "randomised"
#: a --policies path "seed@PATH": the untrained seed with PATH's controller constants
SEED_AT = "seed@"
#: per-episode summary keys kept in the JSON (`stats.summarize`)
KEEP = ("episodes", "success_rate", "success_ci95", "falls", "mean_distance_m")
KEEP += ("distance_std_m", "time_s", "max_abs_pitch_deg", "max_abs_roll_deg")


@dataclasses.dataclass(frozen=True)
class RobustnessConfig:
    """Success rates (Wilson 95 %) of the seed and trained policies against single factors
    and randomisation presets, on a held-out seed."""

    robot: str = ROBOTS[0]
    """robot: one of lmpc_jax.robots.ROBOTS"""
    episodes: int = 200
    """episodes per condition and policy"""
    seconds: float = 20.0
    """length of each episode (s); success = no fall in that time"""
    seed: int = protocol.TEST_SEED
    """evaluation seed: a held-out TEST seed (>= 9000, lmpc_jax.protocol)"""
    backend: str = "mujoco"
    """mujoco (MuJoCo C batches) or mjx (vmapped)"""
    policies: tuple[str, ...] | None = None
    """policies: 'seed', KEY=PATH, PATH or KEY=seed@PATH (the untrained seed's gains with
    PATH's controller constants: the learning check for a policy whose controller differs
    from the default); None: seed, nominal=policies/<robot>_nominal.json,
    randomised=policies/<robot>_randomised.json, seedc=seed@policies/<robot>_slopes.json,
    shipped=policies/<robot>_slopes.json (missing files are skipped)"""
    tracks: str = DEFAULT_TRACKS
    """random tracks of the non-slope conditions: random:SLOPE_MAX_DEG:SEG_MIN_M:SEG_MAX_M"""
    factors: tuple[str, ...] | None = None
    """factors swept (see FACTORS); None: all that apply to the robot"""
    grid: tuple[str, ...] = ()
    """FACTOR=V1,V2,...: replaces a factor's values (several after one --grid)"""
    presets: tuple[str, ...] = DEFAULT_PRESETS
    """randomisation presets (or spec files) evaluated on the random tracks"""
    checks: tuple[str, ...] | None = None
    """learning checks BASELINE:CANDIDATE (keys of --policies): under the hard preset, does
    the candidate's 95 % interval lie strictly above the baseline's? None: seed:randomised,
    and seedc:shipped with the default --policies"""
    allow_tuning_seed: bool = False
    """accept a TRAIN/TUNE seed (the results are then in-sample, and say so)"""
    dry_run: bool = False
    """print the plan (conditions, episodes) and stop"""
    out: str | None = None
    """output path without extension; None: results/robustness_<robot>"""

    def validate(self):
        from lmpc_jax import stats
        from lmpc_jax.evaluate import BACKENDS, check_seconds
        from lmpc_jax.robots import get_robot
        from lmpc_jax.world.randomize import load

        check_results_prefix(self.out)
        robot = get_robot(self.robot)
        stats.check_episodes(self.episodes)
        stats.check_seed(self.seed)
        check_seconds(self.seconds)
        if not self.allow_tuning_seed:
            protocol.assert_held_out(self.seed, "the robustness experiment")
        if self.backend not in BACKENDS:
            raise ValueError(f"backend {self.backend!r} is unknown; choose: {', '.join(BACKENDS)}")
        stats.parse_random_tracks(self.tracks)
        for p in self.presets:
            load(p)
        keys = [e["key"] for e in policy_entries(self)]
        for c in self.checks or ():
            base, cand = parse_check(c)
            for k in (base, cand):
                if k not in keys:
                    raise ValueError(
                        f"--checks {c!r}: policy key {k!r} is not among --policies "
                        f"({', '.join(keys)})"
                    )
        factors(robot, self)
        grids(robot, self)
        check_size(robot, self)


def check_size(robot, cfg: RobustnessConfig) -> int:
    """The most episodes `cfg` runs (its plan's conditions x --policies x --episodes;
    missing policy files are skipped later, so counted here); ValueError (one line) above
    `_common.MAX_GRID_WALKS`."""
    n_cond, n_pol = len(plan(robot, cfg)["conditions"]), len(policy_entries(cfg))
    total = n_cond * n_pol * cfg.episodes
    counts = (counted(n_cond, "conditions"), counted(n_pol, "policies"))
    how = (
        f"the robustness run walks {counts[0]} x {counts[1]} x {counted(cfg.episodes, 'episodes')}"
    )
    options = "--episodes, --policies, --factors, --grid values or --presets"
    check_grid_walks(total, how, options, "episodes")
    return total


def parse_policy(arg: str) -> tuple[str, str | None]:
    """(key, path) of a --policies entry: 'seed' (path None), KEY=PATH or PATH (key: the
    file's name without extension)."""
    arg = str(arg).strip()
    if arg == "seed":
        return "seed", None
    key, sep, path = arg.partition("=")
    if not sep:
        key, path = os.path.splitext(os.path.basename(arg))[0], arg
    if not key or not path:
        raise ValueError(f"--policies {arg!r}: expected seed, KEY=PATH or PATH")
    return key.strip(), (None if path.strip() == "seed" else path.strip())


def seed_at(path: str) -> tuple[bool, str]:
    """(seeded, file) of a --policies path: "seed@FILE" is the untrained seed with FILE's
    controller constants (seeded True), any other path the file itself."""
    if path.startswith(SEED_AT):
        return True, path[len(SEED_AT) :]
    return False, path


def parse_check(arg: str) -> tuple[str, str]:
    """(baseline, candidate) of a --checks entry BASELINE:CANDIDATE (policy keys)."""
    base, sep, cand = str(arg).strip().partition(":")
    if not sep or not base.strip() or not cand.strip() or base.strip() == cand.strip():
        raise ValueError(
            f"--checks {arg!r}: expected BASELINE:CANDIDATE, two different policy keys "
            "(e.g. seed:randomised)"
        )
    return base.strip(), cand.strip()


def default_policies(robot_name: str) -> list[dict]:
    p = os.path.join("policies", robot_name)
    shipped = p + "_slopes.json"
    return [
        {"key": "seed", "label": "untrained seed", "path": None},
        {"key": "nominal", "label": "trained, nominal world", "path": p + "_nominal.json"},
        {"key": "randomised", "label": "trained, randomised", "path": p + "_randomised.json"},
        {
            "key": "seedc",
            "label": f"untrained seed, {os.path.basename(shipped)}'s controller",
            "path": "seed@" + shipped,
        },
        {"key": "shipped", "label": "shipped", "path": shipped},
    ]


def default_checks(cfg: RobustnessConfig) -> tuple[str, ...]:
    """--checks when not given: seed:randomised, and seedc:shipped with the default
    --policies."""
    if cfg.checks is not None:
        return cfg.checks
    pairs = (f"{CHECK_BASELINE}:{CHECK_CANDIDATE}",)
    return pairs + (("seedc:shipped",) if cfg.policies is None else ())


def policy_entries(cfg: RobustnessConfig) -> list[dict]:
    if cfg.policies is None:
        return default_policies(cfg.robot)
    out = []
    for arg in cfg.policies:
        key, path = parse_policy(arg)
        label = "untrained seed" if path is None else key
        if path is not None:
            seeded, file = seed_at(path)
            if seeded:
                label = f"untrained seed, {os.path.basename(file)}'s controller"
        out.append({"key": key, "label": label, "path": path})
    keys = [e["key"] for e in out]
    if len(set(keys)) != len(keys):
        raise ValueError(f"--policies: keys must be unique, got {keys}")
    return out


def load_policies(cfg: RobustnessConfig, log=print):
    """(loaded, skipped): loaded entries carry "robot" and "params"; a missing file is
    skipped (one line in the log for all of them); a file for another robot is an error."""
    from lmpc_jax import policy
    from lmpc_jax.policy_file import load_policy, resolve_policy_path, robot_of
    from lmpc_jax.robots import get_robot

    loaded, skipped = [], []
    for e in policy_entries(cfg):
        if e["path"] is None:
            robot = get_robot(cfg.robot)
            loaded.append({**e, "robot": robot, "params": policy.seed_params(robot)})
            continue
        seed, path = seed_at(e["path"])
        path = resolve_policy_path(path)  # outside the source tree: the shipped file
        if not os.path.isfile(path):
            skipped.append({**e, "reason": "not found"})
            continue
        pol = load_policy(path)
        if pol.robot != get_robot(cfg.robot).name:
            raise ValueError(f"policy {path!r} is for {pol.robot!r}, not {cfg.robot!r}")
        robot = robot_of(pol)
        params = policy.seed_params(robot) if seed else pol.params
        loaded.append({**e, "robot": robot, "params": params})
    if skipped:
        log(
            "skipped (missing): "
            + ", ".join(f"{s['key']} ({s['path']}: {s['reason']})" for s in skipped)
        )
    return loaded, skipped


# ---- the plan -------------------------------------------------------------------------


# ---- running it -----------------------------------------------------------------------


def evaluate_condition(robot, params, world: dict, cfg: RobustnessConfig) -> dict:
    from lmpc_jax import stats
    from lmpc_jax.world.pushes import Push

    res = stats.evaluate_many(
        robot,
        params,
        cfg.episodes,
        cfg.seed,
        cfg.seconds,
        track=world["track"],
        random_tracks=world["random_tracks"],
        pushes=tuple(Push(**p) for p in world["pushes"]),
        backend=cfg.backend,
        randomize=world["randomize"] or None,
    )
    return {k: res[k] for k in KEEP}


def learning_check(conditions, preset=CHECK_PRESET, base=CHECK_BASELINE, cand=CHECK_CANDIDATE):
    """Under `preset`: does `cand`'s 95 % interval lie strictly above `base`'s?"""
    out = {"preset": preset, "baseline": base, "candidate": cand, "shows": None}
    cond = next((c for c in conditions if c["id"] == f"preset={preset}"), None)
    res = (cond or {}).get("results", {})
    if base not in res or cand not in res:
        missing = [k for k in (base, cand) if k not in res] if cond else [f"preset {preset}"]
        out["text"] = f"learning check not available (missing: {', '.join(missing)})"
        return out
    b, c = res[base]["success_ci95"], res[cand]["success_ci95"]
    out.update(baseline_ci95=b, candidate_ci95=c, shows=bool(c[0] > b[1]))
    verdict = (
        "learning shows (non-overlapping 95 % intervals)"
        if out["shows"]
        else "learning does NOT show (the 95 % intervals overlap or the seed is better)"
    )
    out["text"] = (
        f"under {preset}: {cand} {res[cand]['success_rate']:.2f} [{c[0]:.2f}, {c[1]:.2f}] vs "
        f"{base} {res[base]['success_rate']:.2f} [{b[0]:.2f}, {b[1]:.2f}]: {verdict}"
    )
    return out


def command_line(cfg: RobustnessConfig) -> str:
    """The command that reproduces cfg (the fields that differ from the defaults)."""
    parts = ["python -m experiments.robustness", f"--robot {cfg.robot}"]
    for f in dataclasses.fields(cfg):
        v = getattr(cfg, f.name)
        if f.name in ("robot", "dry_run") or v == f.default:
            continue
        flag = "--" + f.name.replace("_", "-")
        if isinstance(v, bool):
            parts.append(flag if v else "--no-" + flag[2:])
        elif isinstance(v, tuple):
            parts.append(flag + " " + " ".join(map(str, v)))
        else:
            parts.append(f"{flag} {v}")
    return " ".join(parts)


def run(cfg: RobustnessConfig, log=print) -> dict | None:
    """Evaluate every condition x policy, save `<out>.json`, draw `<out>.md` and `.png`
    (`present.robustness.write`). Returns the saved document (None for --dry-run)."""
    from lmpc_jax.robots import get_robot

    cfg.validate()
    robot = get_robot(cfg.robot)
    pl = plan(robot, cfg)
    pols, skipped = load_policies(cfg, log)
    n_cond = len(pl["conditions"])
    total = n_cond * len(pols) * cfg.episodes
    log(
        f"robustness of {robot.name}: {n_cond} conditions x {len(pols)} policies "
        f"({', '.join(p['key'] for p in pols)}) x {cfg.episodes} episodes = {total} episodes "
        f"of {cfg.seconds:g} s ({total * cfg.seconds / 3600:.1f} h simulated); "
        f"{protocol.note(cfg.seed)}"
    )
    if cfg.dry_run:
        return None
    t0, done = time.time(), 0
    for cond in pl["conditions"]:
        cond["results"] = {}
        for p in pols:
            cond["results"][p["key"]] = evaluate_condition(
                p["robot"], p["params"], cond["world"], cfg
            )
            done += cfg.episodes
        el = time.time() - t0
        line = " ".join(f"{k}={r['success_rate']:.2f}" for k, r in cond["results"].items())
        log(
            f"  {cond['label']}: {line}  [{done}/{total} episodes, {el:.0f} s, "
            f"about {el / done * (total - done) / 60:.1f} min left]"
        )
    pairs = default_checks(cfg)
    checks = [learning_check(pl["conditions"], CHECK_PRESET, *parse_check(c)) for c in pairs]
    for check in checks:
        log(check["text"])
    out = cfg.out or os.path.join("results", f"robustness_{robot.name}")
    os.makedirs(os.path.dirname(os.path.abspath(out)), exist_ok=True)
    doc = {
        "experiment": "robustness",
        "robot": robot.name,
        "command": command_line(cfg),
        "config": dataclasses.asdict(cfg),
        "protocol": {**protocol.summary(cfg.seed), "allow_tuning_seed": cfg.allow_tuning_seed},
        "episodes": cfg.episodes,
        "seconds": cfg.seconds,
        "backend": cfg.backend,
        "tracks": cfg.tracks,
        "push": {"t_s": PUSH_T_S, "dur_s": PUSH_DUR_S},
        "policies": [{k: p[k] for k in ("key", "label", "path")} for p in pols],
        "skipped_policies": skipped,
        **pl,
        "learning_check": checks[0] if checks else learning_check([]),
        "learning_checks": checks,
        "episodes_run": done,
        "wall_s": round(time.time() - t0, 1),
    }
    write_json(out + ".json", doc, indent=1)
    from lmpc_jax.experiments.present import robustness as present

    files = present.write(read_json(out + ".json"), out)
    log(f"wrote {out}.json, " + ", ".join(files))
    return doc


def main(argv=None):
    from lmpc_jax import config_cli

    return config_cli.run_main(RobustnessConfig, run, argv, prog="python -m experiments.robustness")


if __name__ == "__main__":
    sys.exit(main())
