"""The robustness experiment's plan: factors, grids and conditions (data, no simulation).

`lmpc_jax.experiments.robustness` runs it; see that module for what the conditions are.
A condition's world is a dict: randomize (a fixed spec {key: [v, v]}, or a preset name),
random_tracks (a `stats` random-track spec) or track (a fixed track spec), pushes (dicts of
`world.pushes.Push` fields). A factor's nominal value gives the nominal world, which every
factor shares (one condition, evaluated once).
"""

from __future__ import annotations

import dataclasses
import math

#: the swept push: from PUSH_T_S (s) for PUSH_DUR_S (s), world-frame fx (N) on the torso
PUSH_T_S, PUSH_DUR_S = 3.0, 0.2
#: the slope factor's track: 1 m flat, then 20 m of the slope
SLOPE_TRACK = "0:1,{slope:g}:20"
DEFAULT_TRACKS = "random:15:0.5:3"
NOMINAL_LABEL = "nominal world (random tracks)"


@dataclasses.dataclass(frozen=True)
class Factor:
    name: str  #: a `world.randomize` key, or push_fx_n / slope_deg
    label: str
    unit: str
    kind: str  #: "randomize" (fixed spec {name: [v, v]}), "push" or "slope"
    grid: tuple[float, ...]
    nominal: float
    terrain_sensing: bool = False  #: only for robots with terrain perception
    roll: bool = False  #: only for robots that measure a torso roll (not planar ones)


FACTORS = (
    Factor("imu_pitch_bias_deg", "IMU pitch bias", "deg", "randomize", (-4, -2, -1, 0, 1, 2, 4), 0),
    Factor(
        "imu_roll_bias_deg",
        "IMU roll bias",
        "deg",
        "randomize",
        (-4, -2, -1, 0, 1, 2, 4),
        0,
        roll=True,
    ),
    Factor("latency_s", "control latency", "s", "randomize", (0, 0.01, 0.02, 0.03, 0.04), 0),
    Factor("motor_scale", "motor strength", "x", "randomize", (0.6, 0.8, 1.0, 1.2, 1.4), 1),
    Factor("mass_scale", "mass scale", "x", "randomize", (0.7, 0.85, 1.0, 1.15, 1.3), 1),
    Factor("friction", "friction", "", "randomize", (0.3, 0.5, 0.7, 1.0, 1.2), 1),
    Factor(
        "terrain_pitch_bias_deg",
        "terrain-perception pitch bias",
        "deg",
        "randomize",
        (-4, -2, -1, 0, 1, 2, 4),
        0,
        terrain_sensing=True,
    ),
    Factor(
        "push_fx_n",
        f"push fx ({PUSH_DUR_S:g} s at {PUSH_T_S:g} s)",
        "N",
        "push",
        (0, 25, 50, 75, 100, 150),
        0,
    ),
    Factor("slope_deg", "slope (0:1,S:20)", "deg", "slope", (-20, -15, -10, 0, 10, 15, 20), 0),
)
FACTOR_NAMES = tuple(f.name for f in FACTORS)


def _has_roll(robot) -> bool:
    return "torso_roll" in robot.obs_names


def factors(robot, cfg) -> list[Factor]:
    """The factors swept for `robot` (the terrain bias only with terrain perception, the
    IMU roll bias only for robots that measure a roll)."""
    if cfg.factors is None:  # all that apply (the push only when the episode reaches it)
        return [
            f
            for f in FACTORS
            if (robot.terrain_sensing or not f.terrain_sensing)
            and (_has_roll(robot) or not f.roll)
            and (f.kind != "push" or cfg.seconds > PUSH_T_S)
        ]
    by_name = {f.name: f for f in FACTORS}
    out = []
    for name in cfg.factors:
        if name not in by_name:
            raise ValueError(f"factor {name!r} is unknown; choose from: {', '.join(FACTOR_NAMES)}")
        if by_name[name].terrain_sensing and not robot.terrain_sensing:
            raise ValueError(f"factor {name!r} needs a robot with terrain perception")
        if by_name[name].roll and not _has_roll(robot):
            raise ValueError(f"factor {name!r} needs a robot that measures a torso roll")
        if by_name[name].kind == "push" and cfg.seconds <= PUSH_T_S:
            raise ValueError(f"factor {name!r} needs --seconds > {PUSH_T_S:g} (the push's time)")
        out.append(by_name[name])
    return out


def grids(robot, cfg) -> dict[str, tuple[float, ...]]:
    """Each factor's values: --grid, else the robot's robustness_grids, else FACTORS."""
    g = {f.name: tuple(float(v) for v in f.grid) for f in FACTORS}
    own = getattr(robot.experiments, "robustness_grids", None) or {}
    for name, vals in own.items():
        if name not in g:
            raise ValueError(f"{robot.name}: robustness_grids has an unknown factor {name!r}")
        g[name] = tuple(float(v) for v in vals)
    for arg in cfg.grid:
        name, sep, vals = str(arg).partition("=")
        name = name.strip()
        try:
            values = tuple(float(v) for v in vals.split(","))  # '1,,2' is refused
        except ValueError:
            values = ()
        if not sep or name not in g or not values or not all(map(math.isfinite, values)):
            raise ValueError(
                f"--grid {arg!r}: expected FACTOR=V1,V2,... with FACTOR in {', '.join(g)}"
            )
        g[name] = values
    for name, values in g.items():
        if name in {f.name for f in FACTORS if f.kind == "randomize"}:
            from lmpc_jax.world.randomize import validate

            for v in values:
                validate({name: [v, v]}, f"--grid {name}")
    return g


def world_of(factor: Factor | None, value, tracks: str) -> dict:
    """The world of a condition: randomize (spec dict or preset/file name), random tracks
    or a fixed track, pushes (dicts of world.pushes.Push fields)."""
    world = {"randomize": {}, "random_tracks": tracks, "track": None, "pushes": []}
    if factor is None:
        return world
    if factor.kind == "randomize" and value != factor.nominal:
        world["randomize"] = {factor.name: [value, value]}
    elif factor.kind == "push" and value != 0:
        world["pushes"] = [{"t": PUSH_T_S, "fx": value, "fy": 0.0, "dur": PUSH_DUR_S}]
    elif factor.kind == "slope":
        world.update(random_tracks=None, track=SLOPE_TRACK.format(slope=value))
    return world


def plan(robot, cfg) -> dict:
    """The factors, presets and unique conditions (a factor's nominal value is the nominal
    condition)."""
    conds = {"nominal": {"id": "nominal", "label": NOMINAL_LABEL, "factor": None, "value": None}}
    conds["nominal"]["world"] = world_of(None, None, cfg.tracks)
    g, out_factors = grids(robot, cfg), []
    for f in factors(robot, cfg):
        ids = []
        for v in g[f.name]:
            v = int(v) if float(v).is_integer() else v
            w = world_of(f, v, cfg.tracks)
            cid = "nominal" if w == conds["nominal"]["world"] else f"{f.name}={v:g}"
            label = f"{f.label} = {v:g} {f.unit}".rstrip()
            conds.setdefault(cid, {"id": cid, "label": label, "factor": f.name, "value": v})
            conds[cid].setdefault("world", w)
            ids.append(cid)
        out_factors.append({**dataclasses.asdict(f), "values": list(g[f.name]), "conditions": ids})
        del out_factors[-1]["grid"]
    presets = []
    for p in cfg.presets:
        cid = f"preset={p}"
        w = {**world_of(None, None, cfg.tracks), "randomize": p}
        conds[cid] = {"id": cid, "label": f"preset {p}", "factor": "preset", "value": p, "world": w}
        presets.append({"name": p, "condition": cid})
    return {"factors": out_factors, "presets": presets, "conditions": list(conds.values())}
