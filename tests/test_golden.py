"""Behaviour kept across refactors: `lmpc evaluate --json` of every shipped policy on the
README's tracks, in both backends, equals what the revision before the world/episode
restructuring printed (MJX, float32 compiled per CPU: the same outcomes, metrics to
float32 rounding) (tests/data/golden_evaluate.json, recorded by
tests/data/record_golden.py on a clean checkout of that revision)."""

import json
import os

import pytest

from lmpc_jax.evaluate import evaluate
from lmpc_jax.policy_file import load_policy, robot_of
from lmpc_jax.world.pushes import parse_push

GOLDEN = json.load(open(os.path.join(os.path.dirname(__file__), "data", "golden_evaluate.json")))
POLICIES = os.path.join(os.path.dirname(__file__), "..", "policies")


def _load(name):
    pol = load_policy(os.path.join(POLICIES, f"{name}.json"))
    return robot_of(pol), pol.params


def _cases(backend):
    return [c for c in GOLDEN if c["result"]["backend"] == backend]


def test_golden_file_covers_every_policy_shipped_at_its_revision_in_both_backends():
    # the seven policies shipped at the recorded revision (later additions are not in it)
    names = {os.path.splitext(f)[0] for f in os.listdir(POLICIES) if f.endswith(".json")}
    for backend in ("mujoco", "mjx"):
        recorded = {c["policy"] for c in _cases(backend)}
        assert len(recorded) == 7 and recorded <= names


@pytest.mark.parametrize("case", _cases("mujoco"), ids=lambda c: f"{c['policy']}:{c['track']}")
def test_c_runtime_evaluations_are_unchanged(case):
    robot, params = _load(case["policy"])
    pushes = tuple(parse_push(p) for p in case["pushes"])
    got = evaluate(robot, params, case["track"], case["seconds"], "mujoco", pushes, case["seed"])
    assert got == case["result"]


#: MJX cases of the default suite (each compiles its own episode, as `lmpc evaluate`
#: does); the others run with `pytest -m slow` (.ci/run runs both)
FAST_MJX: set = set()  # every golden MJX case is in the slow set (one compile each)


def _mjx_param(c):
    fast = (c["policy"], c["track"]) in FAST_MJX
    return pytest.param(c, id=f"{c['policy']}:{c['track']}", marks=() if fast else pytest.mark.slow)


#: MJX runs in float32, and XLA compiles it for the CPU it runs on (vector width, fused
#: multiply-adds): the same code gives the same outcome (fall, time) on every CPU but its
#: continuous metrics agree only to float32 rounding amplified over a 20 s walk (seen:
#: revision 0ff4989, which matched every case exactly on the machine of its CI run, gives
#: 13.6246 m instead of 13.6275 m for rabbit_slopes on 0:2,13:4,0:3,-13:4,0:3 on an
#: AVX-512 AMD EPYC, 2e-4 of it; every other case stays bit for bit there). Outcomes
#: stay exact, distances and speeds within MJX_REL, torso peaks within MJX_DEG; the
#: float64 MuJoCo C cases above stay exact.
MJX_REL, MJX_DEG = 1e-3, 0.05


@pytest.mark.parametrize("case", [_mjx_param(c) for c in _cases("mjx")])
def test_mjx_evaluations_are_unchanged(case):
    # one scenario per compiled episode, exactly as `lmpc evaluate --backend mjx` runs it
    # (batching scenarios changes float32 rounding, and a 20 s walk amplifies it)
    robot, params = _load(case["policy"])
    pushes = tuple(parse_push(p) for p in case["pushes"])
    got = evaluate(robot, params, case["track"], case["seconds"], "mjx", pushes, case["seed"])
    want = case["result"]
    assert set(got) == set(want)
    for key in ("robot", "backend", "fell", "time_s"):
        assert got[key] == want[key], key
    for key in ("distance_m", "mean_speed_mps"):
        assert got[key] == pytest.approx(want[key], rel=MJX_REL, abs=1e-3), key
    for key in ("max_abs_pitch_deg", "max_abs_roll_deg"):
        assert got[key] == pytest.approx(want[key], abs=MJX_DEG), key
