"""The robustness experiment (compute at tiny sizes, presentation from synthetic JSON) and
the evaluation protocol (train / tune / test seeds)."""

import json
import os
import shlex

import pytest

from lmpc_jax import config_cli, protocol
from lmpc_jax.experiments import present
from lmpc_jax.experiments import robustness as rob
from lmpc_jax.experiments.present import robustness as present_rob
from lmpc_jax.robots import get_robot

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SHIPPED = os.path.join(ROOT, "policies", "rabbit_nominal.json")


# -- the protocol ---------------------------------------------------------------------------


def test_protocol_sets_and_held_out_check():
    assert protocol.role(0) == protocol.role(protocol.TRACK_POOL_SEED) == "train"
    assert protocol.role(protocol.tune_seed()) == "tune" and protocol.tune_seed() == 1001
    assert protocol.role(protocol.test_seed()) == "test" and protocol.test_seed() == 9001
    assert protocol.train_seeds(3) == [0, 1, 2]
    assert protocol.assert_held_out(9001) == 9001 and protocol.assert_held_out(123456) == 123456
    for seed in (0, 999, 1000, 1001, 8999):
        with pytest.raises(protocol.ProtocolError, match="held-out TEST seed"):
            protocol.assert_held_out(seed)
    with pytest.raises(protocol.ProtocolError):
        protocol.role(-1)
    assert protocol.summary(9001)["held_out"] and not protocol.summary(1001)["held_out"]
    assert "in-sample" in protocol.note(1001)


def test_robustness_refuses_a_tuning_seed(capsys):
    with pytest.raises(protocol.ProtocolError, match="TUNE seed"):
        rob.RobustnessConfig(seed=1001).validate()
    rob.RobustnessConfig(seed=1001, allow_tuning_seed=True).validate()
    with pytest.raises(SystemExit) as e:
        rob.main(["--robot", "rabbit", "--seed", "0", "--dry-run"])
    assert e.value.code == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "TRAIN seed" in err


# -- the plan -------------------------------------------------------------------------------


def test_plan_shares_the_nominal_condition_and_skips_terrain_bias_without_perception():
    cfg = rob.RobustnessConfig()
    rabbit = rob.plan(get_robot("rabbit"), cfg)
    digit = rob.plan(get_robot("digit"), rob.RobustnessConfig(robot="digit"))
    names = [f["name"] for f in rabbit["factors"]]
    assert "terrain_pitch_bias_deg" not in names and "push_fx_n" in names
    assert "terrain_pitch_bias_deg" in [f["name"] for f in digit["factors"]]
    # a planar robot measures no roll: no IMU roll bias factor
    assert "imu_roll_bias_deg" not in names
    assert "imu_roll_bias_deg" in [f["name"] for f in digit["factors"]]
    ids = [c["id"] for c in rabbit["conditions"]]
    assert len(ids) == len(set(ids)) and ids[0] == "nominal"
    from lmpc_jax.world.randomize import FACTORS as RANDOMIZE

    for f in rabbit["factors"]:
        assert len(f["conditions"]) == len(f["values"]) and 5 <= len(f["values"]) <= 7
        if f["kind"] == "randomize":
            assert f["nominal"] == RANDOMIZE[f["name"]].nominal
        if f["kind"] != "slope":
            assert "nominal" in f["conditions"]
    by_id = {c["id"]: c for c in rabbit["conditions"]}
    assert by_id["latency_s=0.02"]["world"]["randomize"] == {"latency_s": [0.02, 0.02]}
    assert by_id["push_fx_n=50"]["world"]["pushes"][0]["fx"] == 50
    assert by_id["slope_deg=10"]["world"]["track"] == "0:1,10:20"
    assert by_id["slope_deg=10"]["world"]["random_tracks"] is None
    assert by_id["preset=hard"]["world"]["randomize"] == "hard"
    short = rob.RobustnessConfig(seconds=2.0)
    assert "push_fx_n" not in [f["name"] for f in rob.plan(get_robot("rabbit"), short)["factors"]]
    with pytest.raises(ValueError, match="terrain perception"):
        rob.RobustnessConfig(factors=("terrain_pitch_bias_deg",)).validate()
    with pytest.raises(ValueError, match="torso roll"):
        rob.RobustnessConfig(factors=("imu_roll_bias_deg",)).validate()
    with pytest.raises(ValueError, match="--grid"):
        rob.RobustnessConfig(grid=("latency_s=a,b",)).validate()
    with pytest.raises(ValueError):
        rob.RobustnessConfig(grid=("latency_s=0,5",)).validate()  # beyond the factor's bounds


def test_command_line_reproduces_the_config():
    cfg = rob.RobustnessConfig(
        robot="digit", episodes=16, seed=9002, grid=("latency_s=0,0.02",), presets=("hard",)
    )
    argv = shlex.split(rob.command_line(cfg))[3:]
    assert config_cli.parse(rob.RobustnessConfig, argv) == cfg


# -- compute, tiny --------------------------------------------------------------------------


def test_compute_tiny_run_writes_the_json_and_skips_a_missing_policy(tmp_path):
    logs = []
    cfg = rob.RobustnessConfig(
        robot="rabbit",
        episodes=4,
        seconds=1.0,
        factors=("imu_pitch_bias_deg",),
        grid=("imu_pitch_bias_deg=0,3",),
        presets=("hard",),
        policies=("seed", f"nominal={tmp_path / 'absent.json'}", f"randomised={SHIPPED}"),
        out=str(tmp_path / "rob"),
    )
    rob.run(cfg, log=logs.append)
    doc = json.loads((tmp_path / "rob.json").read_text())
    assert [c["id"] for c in doc["conditions"]] == [
        "nominal",
        "imu_pitch_bias_deg=3",
        "preset=hard",
    ]
    assert [p["key"] for p in doc["policies"]] == ["seed", "randomised"]
    assert [s["key"] for s in doc["skipped_policies"]] == ["nominal"]
    assert sum("skipped (missing): nominal" in line for line in logs) == 1
    assert doc["protocol"]["seed"] == 9001 and doc["protocol"]["held_out"]
    assert "held-out TEST seed" in doc["protocol"]["note"]
    assert doc["command"].startswith("python -m experiments.robustness --robot rabbit")
    for c in doc["conditions"]:
        for r in c["results"].values():
            lo, hi = r["success_ci95"]
            assert r["episodes"] == 4 and 0.0 <= lo <= r["success_rate"] <= hi <= 1.0
    assert doc["episodes_run"] == 3 * 2 * 4
    assert doc["learning_check"]["shows"] in (True, False)
    assert any(line.startswith("under hard:") for line in logs)
    md = (tmp_path / "rob.md").read_text()
    assert doc["learning_check"]["text"] in md
    assert os.path.getsize(tmp_path / "rob.png") > 1000


def test_seed_at_path_is_the_seed_with_that_files_controller():
    """`KEY=seed@PATH`: the untrained seed's gains with PATH's controller constants (its
    calibration, swing lift, ...), so that a learning check compares like with like."""
    import numpy as np

    from lmpc_jax import policy
    from lmpc_jax.policy_file import load_policy

    path = os.path.join(ROOT, "policies", "rabbit_slopes.json")
    cfg = rob.RobustnessConfig(policies=("seed", f"seedc=seed@{path}", f"cal={path}"))
    cfg.validate()
    (seed, seedc, cal), skipped = rob.load_policies(cfg, log=lambda *a: None)
    assert not skipped and "untrained seed" in seedc["label"]
    pol = load_policy(path)
    assert pol.controller.stand_time == 1.0 and pol.controller.swing_lift > 0.0
    assert seedc["robot"].controller == pol.controller == cal["robot"].controller
    assert seed["robot"].controller == get_robot("rabbit").controller != pol.controller
    for k in ("M", "a0", "mu", "sigma"):
        np.testing.assert_array_equal(seedc["params"][k], policy.seed_params(seedc["robot"])[k])
        np.testing.assert_array_equal(seedc["params"][k], seed["params"][k])
    assert not np.array_equal(seedc["params"]["M"], cal["params"]["M"])


@pytest.mark.parametrize(
    "checks, match",
    [
        (("seed",), "expected BASELINE:CANDIDATE"),
        (("seed:seed",), "two different policy keys"),
        (("seed:other",), "policy key 'other' is not among --policies"),
    ],
)
def test_bad_learning_checks_are_refused(checks, match):
    cfg = rob.RobustnessConfig(policies=("seed", f"randomised={SHIPPED}"), checks=checks)
    with pytest.raises(ValueError, match=match):
        cfg.validate()


def test_a_learning_check_of_a_default_policy_key_that_does_not_exist_is_refused():
    cfg = rob.RobustnessConfig(checks=("seed:calibrated",))  # defaults: seed, nominal, randomised
    with pytest.raises(ValueError, match="policy key 'calibrated' is not among --policies"):
        cfg.validate()
    rob.RobustnessConfig(checks=("nominal:randomised",)).validate()


def test_several_learning_checks():
    doc = synthetic_doc()
    conds = doc["conditions"]
    got = [
        rob.learning_check(conds, "hard", *rob.parse_check(c))
        for c in ("seed:randomised", "randomised:seed")
    ]
    assert [c["shows"] for c in got] == [True, False]
    doc["learning_checks"] = got
    md = present_rob.markdown(doc)
    assert all(f"**Learning check:** {c['text']}." in md for c in got)


def test_a_policy_of_another_robot_is_refused(tmp_path):
    cfg = rob.RobustnessConfig(robot="digit", policies=(f"x={SHIPPED}",), dry_run=True)
    with pytest.raises(ValueError, match="not 'digit'"):
        rob.run(cfg, log=lambda *a: None)


# -- presentation ---------------------------------------------------------------------------


def _res(p, lo, hi):
    return {"episodes": 200, "success_rate": p, "success_ci95": [lo, hi], "falls": 0}


def synthetic_doc():
    pols = [
        {"key": "seed", "label": "untrained seed", "path": None},
        {"key": "randomised", "label": "trained, randomised", "path": "policies/x.json"},
    ]

    def cond(cid, label, a, b):
        return {"id": cid, "label": label, "results": {"seed": a, "randomised": b}}

    conds = [
        cond("nominal", rob.NOMINAL_LABEL, _res(0.97, 0.94, 0.99), _res(1.0, 0.981, 1.0)),
        cond(
            "latency_s=0.04",
            "control latency = 0.04 s",
            _res(0.25, 0.19, 0.31),
            _res(0.9, 0.85, 0.94),
        ),
        cond("preset=hard", "preset hard", _res(0.41, 0.34, 0.48), _res(0.88, 0.83, 0.92)),
    ]
    factor = {"name": "latency_s", "label": "control latency", "unit": "s", "kind": "randomize"}
    factor.update(nominal=0, values=[0.0, 0.04], conditions=["nominal", "latency_s=0.04"])
    doc = {
        "experiment": "robustness",
        "robot": "rabbit",
        "command": "python -m experiments.robustness --robot rabbit",
        "protocol": protocol.summary(9001),
        "episodes": 200,
        "seconds": 20.0,
        "backend": "mujoco",
        "tracks": rob.DEFAULT_TRACKS,
        "push": {"t_s": rob.PUSH_T_S, "dur_s": rob.PUSH_DUR_S},
        "policies": pols,
        "skipped_policies": [{"key": "nominal", "path": "policies/n.json", "reason": "not found"}],
        "factors": [factor],
        "presets": [{"name": "hard", "condition": "preset=hard"}],
        "conditions": conds,
        "episodes_run": 1200,
        "wall_s": 60.0,
    }
    doc["learning_check"] = rob.learning_check(conds)
    return doc


def test_learning_check():
    doc = synthetic_doc()
    assert doc["learning_check"]["shows"] is True
    assert "learning shows" in doc["learning_check"]["text"]
    conds = json.loads(json.dumps(doc["conditions"]))
    conds[2]["results"]["randomised"] = _res(0.5, 0.43, 0.57)  # overlaps [0.34, 0.48]
    assert rob.learning_check(conds)["shows"] is False
    del conds[2]["results"]["randomised"]
    out = rob.learning_check(conds)
    assert out["shows"] is None and "not available" in out["text"]


def test_presentation_from_synthetic_json(tmp_path):
    (tmp_path / "robustness_rabbit.json").write_text(json.dumps(synthetic_doc()))
    cfg = present.PresentConfig(
        robots=("rabbit",), experiments=("robustness",), results=str(tmp_path)
    )
    cfg.validate()
    files = present.run(cfg, log=lambda *a: None)
    assert files == [
        str(tmp_path / "robustness_rabbit.md"),
        str(tmp_path / "robustness_rabbit.png"),
    ]
    md = (tmp_path / "robustness_rabbit.md").read_text()
    assert "| condition | untrained seed | trained, randomised |" in md
    assert "| nominal world (random tracks) | 0.97 [0.94, 0.99] | 1.00 [0.98, 1.00] |" in md
    assert "| control latency = 0.04 s | 0.25 [0.19, 0.31] | 0.90 [0.85, 0.94] |" in md
    assert "| preset hard | 0.41 [0.34, 0.48] | 0.88 [0.83, 0.92] |" in md
    assert "learning shows" in md and "held-out TEST seed" in md and "`nominal`" in md
    assert os.path.getsize(tmp_path / "robustness_rabbit.png") > 1000
    assert present_rob.cell(None) == "-"
