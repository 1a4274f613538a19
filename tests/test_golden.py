"""Behaviour kept across refactors: `lmpc evaluate --json` of every shipped policy on the
README's tracks, in both backends, equals what the revision before the world/episode
restructuring printed (tests/data/golden_evaluate.json, recorded by
tests/data/record_golden.py on a clean checkout of that revision)."""

import json
import os

import pytest

from lmpc_jax.evaluate import evaluate, evaluate_mjx_batch
from lmpc_jax.policy_file import load_policy, robot_of
from lmpc_jax.terrain import parse_track
from lmpc_jax.world.pushes import parse_push

GOLDEN = json.load(open(os.path.join(os.path.dirname(__file__), "data", "golden_evaluate.json")))
POLICIES = os.path.join(os.path.dirname(__file__), "..", "policies")


def _load(name):
    pol = load_policy(os.path.join(POLICIES, f"{name}.json"))
    return robot_of(pol), pol.params


def _cases(backend):
    return [c for c in GOLDEN if c["result"]["backend"] == backend]


def test_golden_file_covers_every_shipped_policy_in_both_backends():
    names = {os.path.splitext(f)[0] for f in os.listdir(POLICIES) if f.endswith(".json")}
    for backend in ("mujoco", "mjx"):
        assert {c["policy"] for c in _cases(backend)} == names


@pytest.mark.parametrize("case", _cases("mujoco"), ids=lambda c: f"{c['policy']}:{c['track']}")
def test_c_runtime_evaluations_are_unchanged(case):
    robot, params = _load(case["policy"])
    pushes = tuple(parse_push(p) for p in case["pushes"])
    got = evaluate(robot, params, case["track"], case["seconds"], "mujoco", pushes, case["seed"])
    assert got == case["result"]


@pytest.mark.parametrize("robot_name", ["rabbit", "digit"])
def test_mjx_evaluations_are_unchanged(robot_name):
    # one compiled batch per (robot, policy): each policy's scenarios run side by side
    cases = [c for c in _cases("mjx") if c["policy"].startswith(robot_name)]
    for name in sorted({c["policy"] for c in cases}):
        robot, params = _load(name)
        mine = [c for c in cases if c["policy"] == name]
        for secs in sorted({c["seconds"] for c in mine}):
            group = [c for c in mine if c["seconds"] == secs]
            got = evaluate_mjx_batch(
                robot,
                params,
                [parse_track(c["track"]) for c in group],
                secs,
                [tuple(parse_push(p) for p in c["pushes"]) for c in group],
                [c["seed"] for c in group],
            )
            for c, g in zip(group, got, strict=True):
                assert g == c["result"], (c["policy"], c["track"])
