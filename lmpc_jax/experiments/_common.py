"""Helpers shared by the experiments' compute and presentation modules (no simulation)."""

from __future__ import annotations

import json
import os

#: most walks (episodes) the grid of an experiment may imply: the push sweep's directions x
#: durations x phases x forces, the robustness run's conditions x policies x episodes
#: (checked before any walk: a mistyped grid would otherwise run for months)
MAX_GRID_WALKS = 200_000


def counted(n: int, plural: str) -> str:
    """'1 direction', '4 directions' (`plural` ends in 's'; 'policies' -> 'policy')."""
    if n != 1:
        return f"{n} {plural}"
    return f"1 {plural[:-3] + 'y' if plural.endswith('ies') else plural[:-1]}"


def check_grid_walks(total: int, how: str, options: str, unit: str = "walks") -> None:
    """ValueError (one line) if `total` walks exceed MAX_GRID_WALKS: `how` says what
    multiplies up to it ("2 directions x 4 durations x ..."), `options` the options that
    set those counts."""
    if total > MAX_GRID_WALKS:
        raise ValueError(
            f"{how} = {total} {unit}; at most {MAX_GRID_WALKS} are allowed (fewer {options})"
        )


def check_results_prefix(out, what: str = "--out") -> None:
    """ValueError (one line) unless `out` (None: the experiment's default) can prefix an
    experiment's result files (OUT.json, OUT.md, OUT.png): not empty, not a folder or a
    path ending in a separator, not under a file (`safeio.check_output_path`: its missing
    folders are made when it saves). Checked before any walk, so a long run is not lost at
    its end; creates nothing."""
    if out is None:
        return
    import os

    from lmpc_jax.safeio import check_output_path, check_writable_folder

    check_output_path(
        str(out),
        what,
        "my_run",
        give="a path prefix",
        empty_example="results/my_run",
        note=": the results are PREFIX.json, .md and .png",
    )
    check_writable_folder(os.path.dirname(os.path.abspath(str(out))), what, named=out)


def write_json(path: str, doc, indent: int = 2) -> None:
    """`doc` as JSON at `path`, written atomically (readers never see a part)."""
    from lmpc_jax.safeio import atomic_write

    atomic_write(path, json.dumps(doc, indent=indent), fsync=False)


def write_text(path: str, text: str) -> None:
    """`text` at `path`, written atomically."""
    from lmpc_jax.safeio import atomic_write

    atomic_write(path, text, fsync=False)


def read_json(path: str):
    """The JSON document at `path`, or None when there is no such file."""
    if not os.path.exists(path):
        return None
    with open(path) as f:
        return json.load(f)


def check_trains(train, robot_name: str) -> None:
    """ValueError (one line) unless the experiment's training config trains `robot_name`:
    an experiment that ships one robot's files (its tracks, seed policy and output names)
    must not train the other."""
    if train.robot != robot_name:
        raise ValueError(
            f"--train.robot {train.robot!r}: this experiment trains {robot_name} (its tracks, "
            f"seed policy and output files are {robot_name}'s)"
        )


def is_planar(robot) -> bool:
    """True for a planar robot (pushes along x only, no roll plots): one whose model has
    no free joint, so that it moves in the x-z plane only (`robots.base.is_planar_model`,
    the notion lmpc train and lmpc evaluate use)."""
    from lmpc_jax.robots.base import is_planar_model

    return is_planar_model(robot.load_model())


def load_policy_or_seed(robot_name: str, path: str | None = None):
    """(robot, params, label): the policy file, policies/<robot>_slopes.json by default (the
    shipped one outside the source tree), or the robot's seed when no path is given and no
    such file exists. The robot carries
    the file's controller constants (`policy_file.robot_of`)."""
    from lmpc_jax import policy
    from lmpc_jax.policy_file import load_policy, resolve_policy_path, robot_of
    from lmpc_jax.robots import get_robot

    robot = get_robot(robot_name)
    if path is None:  # outside the source tree: the shipped file
        default = resolve_policy_path(os.path.join("policies", f"{robot.name}_slopes.json"))
        if not os.path.exists(default):
            return robot, policy.seed_params(robot), "seed (no trained policy file)"
        path = default
    pol = load_policy(path)
    if pol.robot != robot.name:
        raise ValueError(f"policy {path!r} is for robot {pol.robot!r}, not {robot.name!r}")
    return robot_of(pol), pol.params, path
