"""The experiments: behaviours, push sweep bookkeeping, slope sweep, report, their
presentation from saved JSON alone, the robots' experiment defaults, CLI errors."""

import dataclasses
import glob
import json
import os
import shutil
import subprocess
import sys

import numpy as np
import pytest

from lmpc_jax import behaviours, codegen_c, policy
from lmpc_jax.experiments import acceptance, defaults, present, push_recovery, report, slope_sweep
from lmpc_jax.experiments import behaviours as beh_exp
from lmpc_jax.experiments import digit_slopes as digit_slopes_exp
from lmpc_jax.experiments import rabbit_slopes as rabbit_slopes_exp
from lmpc_jax.experiments.present import push_recovery as present_push
from lmpc_jax.policy_file import load_policy, save_policy
from lmpc_jax.robots import ROBOTS, get_robot
from lmpc_jax.robots.base import ExperimentDefaults

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
RABBIT = get_robot("rabbit")


# -- behaviours -----------------------------------------------------------------------------


def test_behaviour_changes_only_the_nominal_action_gains_and_reward():
    back = behaviours.apply(RABBIT, "backward")
    assert back.nominal_action[0] < 0  # a negative nominal step length
    assert back.reward.nominal_velocity < 0 and back.reward.progress < 0
    assert back.reward.pitch == RABBIT.reward.pitch
    assert back.gait == RABBIT.gait and back.model_file == RABBIT.model_file
    assert behaviours.apply(RABBIT, "in_place").nominal_action[0] == 0.0
    assert behaviours.apply(RABBIT, "forward") is RABBIT
    p = behaviours.seed_params(RABBIT, "in_place")
    np.testing.assert_allclose(
        policy.physical_gains(p), np.asarray(behaviours.RABBIT_BEHAVIOURS["in_place"].seed_gains)
    )
    with pytest.raises(behaviours.UnknownBehaviourError):
        behaviours.apply(RABBIT, "moonwalk")


@pytest.mark.parametrize("robot_name", ["rabbit", "digit"])
@pytest.mark.parametrize("name", ["backward", "in_place"])
def test_shipped_behaviour_policies_meet_their_criteria_in_the_c_runtime(robot_name, name):
    """The shipped files are the behaviour's seed, and hold their criterion over 8 s (the
    20 s criterion scaled: backwards at least 0.8 m; in place within 0.3 m)."""
    from lmpc_jax.policy_file import robot_of
    from lmpc_jax.robots import get_robot

    path = os.path.join(ROOT, "policies", f"{robot_name}_{name}.json")
    pol = load_policy(path)
    assert pol.robot == robot_name and pol.meta["behaviour"] == name
    expected = behaviours.seed_params(get_robot(robot_name), name)
    for k in ("M", "a0", "mu", "sigma"):
        np.testing.assert_allclose(pol.params[k], expected[k], atol=1e-12)
    robot = robot_of(pol)  # walked with the file's own controller constants, as shipped
    r = beh_exp.walk_mujoco(robot, pol.params, 8.0)
    assert not r["fell"] and r["time_s"] == pytest.approx(8.0)
    if name == "backward":
        assert r["distance_m"] <= -0.8
        assert r["excursion_m"] == pytest.approx(-r["distance_m"], abs=0.05)
    else:
        assert r["excursion_m"] <= 0.3
        assert abs(r["distance_m"]) <= r["excursion_m"] + 1e-9


def test_digit_backward_carries_digit_slopes_controller_without_its_level_start():
    """The shipped Digit backward walker is written with digit_slopes's controller (its
    lateral placement from the velocity estimate), the level-start calibrations off (a
    backward walker may start on a slope, which they read as sensor bias)."""
    import dataclasses

    from lmpc_jax.policy_file import robot_of
    from lmpc_jax.robots import get_robot

    back = load_policy(os.path.join(ROOT, "policies", "digit_backward.json"))
    slopes = load_policy(os.path.join(ROOT, "policies", "digit_slopes.json"))
    assert back.meta["controller_from"] == "digit_slopes"
    want = dataclasses.replace(
        robot_of(slopes).controller, level_start=0.0, terrain_level_start=0.0
    )
    assert robot_of(back).controller == want
    # and the experiment writes exactly that (the robot's behaviour defaults)
    digit = get_robot("digit")
    robot, source = beh_exp.behaviour_robot(digit, "backward")
    assert source == "digit_slopes" and robot.controller == want
    assert beh_exp.behaviour_robot(digit, "in_place") == (digit, None)
    assert beh_exp.behaviour_robot(digit, "backward", "none") == (digit, None)
    with pytest.raises(ValueError, match="is a policy of robot 'rabbit'"):
        beh_exp.behaviour_robot(digit, "backward", "rabbit_slopes")


def test_digit_backward_recovers_sideways_pushes():
    """60 N sideways for 0.2 s, either way, while walking backwards: no fall, still going
    back (with the description's own constants, no lateral placement, +60 N toppled it)."""
    from lmpc_jax import stats, terrain
    from lmpc_jax.policy_file import robot_of
    from lmpc_jax.world.pushes import parse_push

    pol = load_policy(os.path.join(ROOT, "policies", "digit_backward.json"))
    robot = robot_of(pol)
    for fy in (60, -60):
        push = (parse_push(f"t=4,fy={fy},dur=0.2"),)
        out = stats.run_episodes(
            robot, pol.params, 2, 9001, 8.0, track=terrain.parse_track("0:10"), pushes=push
        )
        assert not out["fell"].any(), fy
        assert np.all(out["distance_m"] < -0.8), (fy, out["distance_m"])


def test_criteria():
    back, here = behaviours.CRITERIA["backward"], behaviours.CRITERIA["in_place"]
    assert back.check(False, -2.5, 2.5) and not back.check(False, -1.5, 1.5)
    assert not back.check(True, -5.0, 5.0)
    assert here.check(False, 0.1, 0.25) and not here.check(False, 0.0, 0.31)
    assert back.failures(False, -2.5, 2.5) == []
    assert back.failures(True, -1.5, 1.5, time_s=0.84) == [
        "fell after 0.84 s, needs no fall",
        "distance -1.5 m, needs <= -2 m",
    ]
    assert here.failures(False, 0.0, float("nan")) == ["excursion nan m, needs <= 0.3 m"]
    assert not here.check(False, 0.0, float("nan"))


def test_failed_checks_name_the_behaviour_the_walk_and_what_it_missed():
    row = {"robot": "rabbit", "seconds": 20.0, "time_s": 20.0, "max_abs_pitch_deg": 1.0}
    ok = dict(row, behaviour="in_place", backend="mujoco", seed=None, fell=False)
    ok.update(distance_m=0.1, excursion_m=0.1, passed=True)
    assert beh_exp.failed_checks([ok]) is None
    fell = dict(ok, backend="mjx", seed=None, fell=True, time_s=3.5, excursion_m=0.5)
    off = dict(ok, seed=2, excursion_m=0.4)
    for r in (fell, off):
        r["passed"] = False
    assert beh_exp.failed_checks([ok, off, fell]) == (
        "in_place failed 2 of 3 walk(s) (first: mujoco, 20 s, joint-offset seed 2: "
        "excursion 0.4 m, needs <= 0.3 m)"
    )
    back = dict(fell, behaviour="backward", distance_m=-1.0, excursion_m=1.0)
    assert beh_exp.failed_checks([fell, back]) == (
        "in_place failed 1 of 1 walk(s) (first: mjx, 20 s, no joint offsets: fell after "
        "3.5 s, needs no fall and excursion 0.5 m, needs <= 0.3 m); backward failed 1 of 1 "
        "walk(s) (first: mjx, 20 s, no joint offsets: fell after 3.5 s, needs no fall and "
        "distance -1 m, needs <= -2 m)"
    )


def test_a_failed_behaviour_check_exits_1_with_one_line(tmp_path, capsys):
    """2 s walking backwards cannot reach the criterion's 2 m: `lmpc experiment
    behaviours` exits 1 with one line naming the behaviour, the walk, the distance it
    walked and the threshold (in place passes, unnamed); the results are still saved."""
    import re

    from lmpc_jax import cli

    args = ["--out-dir", str(tmp_path), "--seconds", "2", "--backends", "mujoco"]
    args += ["--noise-seeds", "1", "--results", str(tmp_path / "res")]
    code = cli.main(["experiment", "behaviours", *args])
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert code == 1 and len(err) == 1, err
    m = re.fullmatch(
        r"lmpc experiment behaviours: check failed: backward failed 2 of 2 walk\(s\) "
        r"\(first: mujoco, 2 s, no joint offsets: distance (\S+) m, needs <= -2 m\)",
        err[0],
    )
    assert m, err[0]
    rows = json.loads((tmp_path / "res.json").read_text())["rows"]
    first = rows[0]
    assert first["behaviour"] == "backward" and not first["passed"]
    assert float(m.group(1)) == first["distance_m"] and -2.0 < first["distance_m"] < 0
    assert [r["passed"] for r in rows if r["behaviour"] == "in_place"] == [True, True]


# -- push recovery --------------------------------------------------------------------------


def test_threshold_is_the_last_success_before_the_first_fall():
    assert push_recovery.threshold([(5, True), (10, True), (20, False), (40, True)]) == 10
    assert push_recovery.threshold([(5, False)]) == 0.0
    assert push_recovery.threshold([(5, True), (10, True)]) == 10


def test_push_times_span_one_gait_cycle_after_the_warmup():
    times = push_recovery.push_times(RABBIT, 2.1, 4)
    period = 1.0 / RABBIT.gait.frequency
    assert [p for p, _ in times] == [0.0, 0.25, 0.5, 0.75]
    t = np.array([t for _, t in times])
    assert t[0] >= 2.1 and t[0] - 2.1 < period
    np.testing.assert_allclose(np.diff(t), period / 4)
    assert (t[0] / period) == pytest.approx(round(t[0] / period))  # starts at phase 0


def test_push_sweep_bookkeeping_on_a_tiny_grid():
    """A fake simulator falls when the impulse exceeds a direction's limit (N s): the sweep
    must find each cell's threshold, censor unbounded cells and summarise per direction."""
    limit = {1.0: 12.0, -1.0: 5.0}  # +x, -x
    calls = []

    def simulate(track, seconds, push):
        calls.append((seconds, push))
        if push is None:
            return False
        return abs(push.fx) * push.dur > limit[float(np.sign(push.fx))]

    cfg = push_recovery.PushRecoveryConfig(
        forces=(10.0, 20.0, 40.0, 80.0), durations=(0.1, 0.25), phases=2, settle_s=1.0
    )
    sw = push_recovery.sweep(RABBIT, None, cfg, simulate=simulate, log=lambda *a: None)
    assert sw["directions"] == ["+x", "-x"]
    cells = {(c["direction"], c["duration_s"], c["phase"]): c for c in sw["cells"]}
    assert len(cells) == 2 * 2 * 2
    # +x: 0.1 s -> 80 N is 8 N s < 12: every force recovered (censored); 0.25 s -> 40 N
    assert cells[("+x", 0.1, 0.0)]["threshold_n"] == 80 and cells[("+x", 0.1, 0.0)]["censored"]
    assert cells[("+x", 0.25, 0.5)]["threshold_n"] == 40
    assert not cells[("+x", 0.25, 0.5)]["censored"]
    # -x: 0.1 s -> 40 N (4 N s); 0.25 s -> 20 N (5 N s, not above the limit)
    assert cells[("-x", 0.1, 0.5)]["threshold_n"] == 40
    assert cells[("-x", 0.25, 0.0)]["threshold_n"] == 20
    assert cells[("-x", 0.25, 0.0)]["impulse_ns"] == pytest.approx(5.0)
    # the scan stops at the first fall: 0.25 s +x tries 10, 20, 40, 80 (falls at 80)
    assert [f for f, _ in cells[("+x", 0.25, 0.0)]["tried"]] == [10, 20, 40, 80]
    assert sw["walks"] == len(calls) - 1  # plus the unpushed baseline
    assert sw["summary"]["+x"]["largest_recovered_n"] == 80
    assert sw["summary"]["-x"]["per_duration"]["0.25"] == {
        "worst_phase_n": 20.0,
        "best_phase_n": 20.0,
    }
    # pushes start at the cycle times, with the right sign and the walk lasts to settle
    seconds, push = calls[1]
    assert push.fx == 10.0 and push.t == sw["push_times_s"][0]
    assert seconds == pytest.approx(push.t + push.dur + 1.0)
    md = present_push.markdown("rabbit", "fake", [], sw, "cmd")
    assert "| +x | >= 80 |" in md and "| -x | 40 |" in md


def test_push_heatmap_and_files(tmp_path):
    cfg = push_recovery.PushRecoveryConfig(forces=(20.0, 40.0), durations=(0.1,), phases=2)
    sw = push_recovery.sweep(RABBIT, None, cfg, simulate=lambda *a: False, log=lambda *a: None)
    png = present_push.heatmap(sw, str(tmp_path / "h.png"), "t")
    assert os.path.getsize(png) > 1000


def test_rabbit_paper_tests_are_the_papers():
    tests = push_recovery.paper_tests(RABBIT)
    assert [(t.fx, t.dur) for t in tests[:3]] == [(5.0, 0.25), (-5.0, 0.25), (10.0, 0.1)]
    assert all("not the paper" in t.claim for t in tests[3:])
    assert tests[0].track.endswith("7:30")


# -- slope sweep ----------------------------------------------------------------------------


def test_slope_sweep_on_two_slopes(tmp_path):
    """Seed policy (no slope training) on flat ground and a 2 deg incline: both succeed,
    distances are consistent with the walk, and the files are written."""
    pdir = tmp_path / "p"
    path, _ = save_policy(pdir / "seed.json", RABBIT, policy.seed_params(RABBIT))
    cfg = slope_sweep.SlopeSweepConfig(
        policy=path,
        slope_min=0.0,
        slope_max=2.0,
        slope_step=2.0,
        run_ups=(0.5, 1.0),
        slope_length_m=1.0,
        seconds=5.0,
        out=str(tmp_path / "ss"),
    )
    cfg.validate()
    doc = slope_sweep.run(cfg, log=lambda *a: None)
    assert [p["slope_deg"] for p in doc["per_slope"]] == [0.0, 2.0]
    assert len(doc["walks"]) == 4
    for w in doc["walks"]:
        assert w["success"] == ((not w["fell"]) and w["distance_m"] >= w["slope_end_m"])
        assert w["distance_m"] > 1.5  # the seed walks about 0.7 m/s
    assert doc["all_succeed_range_deg"] == [0.0, 2.0]
    for ext in (".json", ".md", ".png"):
        assert os.path.getsize(str(tmp_path / "ss") + ext) > 100
    on_disk = json.loads((tmp_path / "ss.json").read_text())
    assert on_disk["per_slope"][0]["success_rate"] == 1.0


def test_slope_sweep_helpers():
    assert slope_sweep.track_spec(5, 1.0, 3.0) == "0:1,5:3"
    assert slope_sweep.track_spec(-5, 0.0, 3.0) == "-5:3"
    assert slope_sweep.slope_end_x(60, 1.0, 2.0) == pytest.approx(2.0)
    assert slope_sweep.SlopeSweepConfig().slopes() == list(np.arange(-20.0, 20.5, 1.0))
    ps = [{"slope_deg": s, "success_rate": r} for s, r in [(-2, 0.5), (-1, 1), (0, 1), (1, 0)]]
    assert slope_sweep.contiguous_range(ps) == [-1, 0]


# -- report ---------------------------------------------------------------------------------


def _no_simulation(monkeypatch):
    """Make every way of running an episode fail (the presentation must not need one)."""
    from lmpc_jax import deploy, evaluate

    def refuse(*a, **k):
        raise AssertionError("the presentation ran an episode")

    monkeypatch.setattr(deploy.Runner, "run", refuse)
    for name in ("evaluate", "evaluate_mjx", "evaluate_mjx_batch"):
        if hasattr(evaluate, name):
            monkeypatch.setattr(evaluate, name, refuse)


def _report_policies(tmp_path):
    """A policy folder for the report: the seed as rabbit_slopes, the shipped behaviours."""
    pdir = tmp_path / "policies"
    pdir.mkdir()
    save_policy(pdir / "rabbit_slopes.json", RABBIT, policy.seed_params(RABBIT))
    for name in ("backward", "in_place"):
        shutil.copy(os.path.join(ROOT, "policies", f"rabbit_{name}.json"), pdir)
        shutil.copy(os.path.join(ROOT, "policies", f"rabbit_{name}.npz"), pdir)
    return pdir


@pytest.mark.slow  # 16-35 s (the default suite's budget); .ci/run runs it
def test_report_writes_its_files(tmp_path, monkeypatch):
    pdir = _report_policies(tmp_path)
    out = tmp_path / "results"
    cfg = report.ReportConfig(
        robots=("rabbit",), out_dir=str(out), policy_dir=str(pdir), seconds=6.0
    )
    res = report.run(cfg, log=lambda *a: None)
    for name in (
        "fig3_slopes_rabbit.png",
        "fig4_pushes_rabbit.png",
        "behaviours_rabbit.png",
        "README.md",
        "report.json",
    ):
        assert os.path.getsize(out / name) > 200, name
    readme = (out / "README.md").read_text()
    assert "| paper (figure / claim) | ours | command |" in readme
    assert "python -m experiments.slope_sweep --robot rabbit" in readme
    facts = res["facts"]["rabbit"]
    assert set(facts["behaviours"]) == {"forward", "backward", "in_place"}
    assert facts["behaviours"]["backward"]["distance_m"] < 0
    assert facts["n_params"] == 9
    # the walks the figures show are saved; the figures and README redraw from them alone
    traces = json.loads((out / "report_traces_rabbit.json").read_text())
    assert [w["label"] for w in traces["slopes"]] == list(facts["slopes"])
    assert len(traces["pushes"]["tests"]) == len(facts["pushes"])
    for name in ("fig3_slopes_rabbit.png", "fig4_pushes_rabbit.png", "behaviours_rabbit.png"):
        os.remove(out / name)
    _no_simulation(monkeypatch)
    again = report.run(dataclasses.replace(cfg, from_results=True), log=lambda *a: None)
    assert (out / "README.md").read_text() == readme
    assert (
        again["facts"]["rabbit"]
        == json.loads((out / "report.json").read_text())["robots"]["rabbit"]
    )
    for name in ("fig3_slopes_rabbit.png", "fig4_pushes_rabbit.png", "behaviours_rabbit.png"):
        assert os.path.getsize(out / name) > 200, name


def test_report_all_checks_the_shipped_behaviour_policies_without_rewriting_them(
    tmp_path, monkeypatch
):
    """`--all` reruns the behaviours experiment on the shipped files (ship=False): the
    policy files stay byte for byte as they were (they once were re-exported with the
    current controller defaults, changing the behaviour policies)."""
    from lmpc_jax.experiments import behaviours as behaviours_exp
    from lmpc_jax.experiments import push_recovery, slope_sweep

    pdir = _report_policies(tmp_path)
    before = {p.name: p.read_bytes() for p in pdir.iterdir()}
    ROW = {"backend": "mujoco", "seed": None, "seconds": 1.0, "fell": False, "passed": True}
    ROW.update(distance_m=-1.0, excursion_m=1.0, max_abs_pitch_deg=1.0)
    seen = []
    monkeypatch.setattr(push_recovery, "run", lambda c, log=None: seen.append(c.policy))
    monkeypatch.setattr(slope_sweep, "run", lambda c, log=None: seen.append(c.policy))
    monkeypatch.setattr(behaviours_exp, "check_policy", lambda *a, **k: [dict(ROW, behaviour=a[2])])
    cfg = report.ReportConfig(robots=("rabbit",), out_dir=str(tmp_path / "r"), policy_dir=str(pdir))
    report.run_all(cfg, log=lambda *a: None)
    assert {p.name: p.read_bytes() for p in pdir.iterdir()} == before
    assert seen == [str(pdir / "rabbit_slopes.json")] * 2


def _fake_report_walks(monkeypatch):
    """The report's own walks (slopes, pushes, behaviours) as tiny hand-written facts and
    traces, so that `report.run` only draws (in seconds)."""
    t = np.round(np.arange(1, 201) * 0.01, 2)
    walk = {"t": t.tolist(), "x": (0.7 * t).tolist(), "pitch": (0.05 * np.sin(t)).tolist()}
    walk.update(z=[0.75] * 200, ground=[0.0] * 200, roll=[0.0] * 200)
    push = {"t": 1.0, "fx": -100.0, "fy": 0.0, "dur": 0.25}
    slope = {"track": "0:1,11:3", "fell": False, "time_s": 2.0, "distance_m": 1.4}
    slope.update(pitch_range_deg=[-0.2, 5.6], roll_range_deg=[0.0, 0.0])
    slope.update(hip_above_terrain_m=[0.69, 0.76], speed_mps={"flat": 0.7})
    test = {"name": "-100N", "track": "0:1,7:30", "seconds": 2.0, "push": push}
    test.update(fell=False, angle="pitch", t=walk["t"], pitch=walk["pitch"])
    monkeypatch.setattr(
        report,
        "slopes",
        lambda *a: (
            {"11 deg": slope},
            [{"label": "11 deg", "track": "0:1,11:3", "fell": False, **walk}],
        ),
    )
    monkeypatch.setattr(
        report,
        "pushes",
        lambda *a: (
            {"-100N": {"fell": False, "note": "", "push": push, "track": "0:1,7:30"}},
            {"baselines": [{"track": "0:1,7:30", "seconds": 2.0, **walk}], "tests": [test]},
        ),
    )
    monkeypatch.setattr(report, "behaviours", lambda *a: ({}, []))


@pytest.mark.parametrize("passed", [False, True])
def test_report_all_exits_1_with_one_line_when_the_behaviours_check_fails(
    passed, tmp_path, monkeypatch, capsys
):
    """`python -m experiments.report --all` carries the behaviours experiment's verdict:
    a failed check still writes the report (figures, README.md, the behaviours' results),
    then one line naming the robot, the behaviour, the walk and what it missed, exit 1
    (it exited 0); all passing: exit 0, nothing on stderr."""
    from lmpc_jax.experiments import behaviours as behaviours_exp

    pdir = _report_policies(tmp_path)
    out = tmp_path / "r"
    row = {"backend": "mujoco", "seed": None, "seconds": 20.0, "time_s": 20.0, "fell": False}
    row.update(distance_m=-1.5, excursion_m=1.5, max_abs_pitch_deg=1.0)

    def check_policy(robot, params, name, *a, **k):
        ok = passed or name != "backward"  # backward walked 1.5 m of the 2 m it needs
        return [dict(row, behaviour=name, robot=robot.name, passed=ok)]

    monkeypatch.setattr(behaviours_exp, "check_policy", check_policy)
    monkeypatch.setattr(push_recovery, "run", lambda c, log=None: None)
    monkeypatch.setattr(slope_sweep, "run", lambda c, log=None: None)
    _fake_report_walks(monkeypatch)
    args = ["--all", "--robots", "rabbit", "--out-dir", str(out), "--policy-dir", str(pdir)]
    code = report.main(args)
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    # everything is written either way
    for name in ("README.md", "report.json", "fig3_slopes_rabbit.png", "behaviours_rabbit.json"):
        assert os.path.getsize(out / name) > 100, name
    doc = json.loads((out / "report.json").read_text())
    if passed:
        assert code == 0 and err == [] and doc["failed_checks"] == []
        return
    line = (
        "behaviours of rabbit: backward failed 1 of 1 walk(s) (first: mujoco, 20 s, no joint "
        "offsets: distance -1.5 m, needs <= -2 m)"
    )
    assert code == 1 and err == [f"python -m experiments.report: check failed: {line}"], err
    assert doc["failed_checks"] == [line]
    rows = json.loads((out / "behaviours_rabbit.json").read_text())["rows"]
    assert [(r["behaviour"], r["passed"]) for r in rows] == [
        ("backward", False),
        ("in_place", True),
    ]


# -- presentation from saved results -------------------------------------------------------


def _synthetic_results(d):
    """Small hand-written results files of every experiment for Rabbit, in folder d."""
    push = {"t": 4.0, "fx": -100.0, "fy": 0.0, "dur": 0.25}
    pr = {
        "robot": "rabbit",
        "policy": "fake.json",
        "command": "python -m experiments.push_recovery --robot rabbit",
        "config": {},
        "paper_tests": [
            {
                "test": "-100N_0.25s_7deg",
                "track": "0:1,7:30",
                "push": push,
                "seconds": 10.0,
                "paper": "back-steps",
                "recovered": {"mujoco": True, "mjx": False},
                "peak_pitch_dev_deg": 16.34,
                "settled_pitch_dev_deg": 0.32,
                "peak_roll_dev_deg": 0.0,
                "settled_roll_dev_deg": 0.0,
                "step_length_before_m": 0.14,
                "min_step_length_after_m": -0.29,
            }
        ],
        "sweep": {
            "directions": ["+x", "-x"],
            "forces_n": [10.0, 20.0, 40.0],
            "durations_s": [0.1],
            "phases": [0.0, 0.5],
            "push_times_s": [2.0, 2.4],
            "settle_s": 3.0,
            "track": "0:1",
            "baseline_fell": False,
            "walks": 9,
            "wall_s": 1.5,
            "cells": [
                {"direction": d, "duration_s": 0.1, "phase": ph, "threshold_n": f, "censored": c}
                for d, ph, f, c in [
                    ("+x", 0.0, 40.0, True),
                    ("+x", 0.5, 20.0, False),
                    ("-x", 0.0, 10.0, False),
                    ("-x", 0.5, 20.0, False),
                ]
            ],
            "summary": {
                "+x": {
                    "largest_recovered_n": 40.0,
                    "censored": True,
                    "at_duration_s": 0.1,
                    "at_phase": 0.0,
                    "largest_impulse_ns": 4.0,
                    "per_duration": {"0.1": {"worst_phase_n": 20.0, "best_phase_n": 40.0}},
                },
                "-x": {
                    "largest_recovered_n": 20.0,
                    "censored": False,
                    "at_duration_s": 0.1,
                    "at_phase": 0.5,
                    "largest_impulse_ns": 2.0,
                    "per_duration": {"0.1": {"worst_phase_n": 10.0, "best_phase_n": 20.0}},
                },
            },
        },
    }
    per_slope = [
        {
            "slope_deg": sl,
            "walks": 2,
            "success_rate": r,
            "falls": 0 if r == 1 else 1,
            "distance_mean_m": 12.34 + sl,
            "distance_min_m": 11.0 + sl,
            "distance_max_m": 13.0 + sl,
            "max_abs_pitch_deg": 5.5,
        }
        for sl, r in [(-5.0, 0.5), (0.0, 1.0), (5.0, 1.0)]
    ]
    ss = {
        "robot": "rabbit",
        "policy": "fake.json",
        "command": "python -m experiments.slope_sweep --robot rabbit",
        "config": {"run_ups": [0.5, 1.5], "slope_length_m": 5.0, "seconds": 20.0},
        "walks": [{}] * 6,
        "per_slope": per_slope,
        "all_succeed_range_deg": [0.0, 5.0],
    }
    ss["config"]["backend"] = "mujoco"
    row = {"behaviour": "backward", "robot": "rabbit", "backend": "mujoco", "seed": None}
    row.update(seconds=20.0, fell=False, distance_m=-6.55, excursion_m=6.55)
    row.update(max_abs_pitch_deg=4.235, passed=True)
    beh = {"command": "python -m lmpc_jax.experiments.behaviours --robot rabbit", "rows": [row]}
    for name, doc in (("push_recovery", pr), ("slope_sweep", ss), ("behaviours", beh)):
        (d / f"{name}_rabbit.json").write_text(json.dumps(doc))
    t = np.round(np.arange(1, 301) * 0.01, 2)
    walk = {"t": t.tolist(), "x": (0.7 * t).tolist(), "pitch": (0.05 * np.sin(t)).tolist()}
    walk.update(z=[0.75] * 300, ground=[0.0] * 300, roll=[0.0] * 300)
    traces = {
        "robot": "rabbit",
        "slopes": [{"label": "11 deg", "track": "0:1,11:3", "fell": False, **walk}],
        "pushes": {
            "baselines": [{"track": "0:1,7:30", "seconds": 3.0, **walk}],
            "tests": [
                {"name": "-100N", "track": "0:1,7:30", "seconds": 3.0, "push": push}
                | {"fell": False, "angle": "pitch", "t": walk["t"], "pitch": walk["pitch"]}
            ],
        },
        "behaviours": [{"name": "forward", "policy": "p/rabbit_slopes.json", **walk}],
    }
    (d / "report_traces_rabbit.json").write_text(json.dumps(traces))
    facts = {
        "policy": "p/rabbit_slopes.json",
        "n_params": 9,
        "slopes": {
            "11 deg": {
                "track": "0:1,11:3",
                "fell": False,
                "time_s": 3.0,
                "distance_m": 2.1,
                "pitch_range_deg": [-0.21, 5.61],
                "roll_range_deg": [0.0, 0.0],
                "hip_above_terrain_m": [0.691, 0.762],
                "speed_mps": {"incline": 0.67, "flat": 0.68},
            }
        },
        "pushes": {"-100N": {"fell": False, "note": "", "push": push, "track": "0:1,7:30"}},
        "behaviours": {"forward": {"policy": "p/rabbit_slopes.json", "fell": False}},
        "figures": [str(d / n) for n in ("fig3_slopes_rabbit.png", "fig4_pushes_rabbit.png")]
        + [str(d / "behaviours_rabbit.png")],
    }
    doc = {"command": "python -m experiments.report", "robots": {"rabbit": facts}, "missing": {}}
    doc.update(all=True, wall_s=321.0)
    (d / "report.json").write_text(json.dumps(doc))


def test_presentation_runs_from_saved_json_alone(tmp_path, monkeypatch):
    """Every experiment's tables and figures, and the report's README, are drawn from the
    saved JSON files without running an episode."""
    _synthetic_results(tmp_path)
    _no_simulation(monkeypatch)
    cfg = present.PresentConfig(robots=("rabbit",), results=str(tmp_path))
    cfg.validate()
    files = present.run(cfg, log=lambda *a: None)
    for name in (
        "push_recovery_rabbit.md",
        "push_recovery_rabbit_heatmap.png",
        "slope_sweep_rabbit.md",
        "slope_sweep_rabbit.png",
        "behaviours_rabbit.md",
        "fig3_slopes_rabbit.png",
        "fig4_pushes_rabbit.png",
        "behaviours_rabbit.png",
        "README.md",
    ):
        assert str(tmp_path / name) in files, name
        assert os.path.getsize(tmp_path / name) > 100, name
    md = (tmp_path / "push_recovery_rabbit.md").read_text()
    assert "| -100N_0.25s_7deg | 4, -100, 0, 0.25 | yes / **fell** | 16.34 | 0.32 |" in md
    assert "| +x | >= 40 | 0.1, 0.0 | 4 | 20 / 40 |" in md and "| -x | 20 |" in md
    md = (tmp_path / "slope_sweep_rabbit.md").read_text()
    assert "Every walk succeeds from 0 to 5 deg" in md
    assert "| -5 | 0.50 | 1/2 | 7.34 | 6.00 | 8.00 | 5.5 |" in md
    assert (
        "| backward | mujoco | - | 20 | no | -6.550 | 6.550 | 4.24 | yes |"
        in (tmp_path / "behaviours_rabbit.md").read_text()
    )
    readme = (tmp_path / "README.md").read_text()
    assert "walked 2.1 m; pitch -0.2 to +5.6 deg (after 1 s); hip 0.69-0.76 m" in readme
    assert "every walk succeeds from 0 to 5 deg; slopes with failures: -5" in readme
    assert "mujoco: recovered, mjx: FELL; peak pitch deviation 16.34 deg" in readme
    assert "+x: >= 40 N (at 0.1 s; 20 N at the worst duration and phase)" in readme
    assert "passes (at least 2 m backwards in 20 s): mujoco: -6.55 m" in readme
    assert "| Parameters: 9 (3x3) | 9 in M" in readme
    assert "This run (experiments and report) took 321 s." in readme
    assert "python -m experiments.report --from-results" in readme


def test_presentation_imports_no_simulator(tmp_path):
    """`python -m experiments.present` loads neither the runtimes nor JAX."""
    _synthetic_results(tmp_path)
    code = (
        "import sys; from lmpc_jax.experiments import present; "
        f"present.main(['--robots', 'rabbit', '--results', {str(tmp_path)!r}]); "
        "bad = [m for m in ('jax', 'lmpc_jax.deploy', 'lmpc_jax.evaluate', 'lmpc_jax.env') "
        "if m in sys.modules]; print(bad); sys.exit(1 if bad else 0)"
    )
    r = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=120, cwd=ROOT
    )
    assert r.returncode == 0, r.stdout + r.stderr
    assert os.path.getsize(tmp_path / "README.md") > 100


# -- the robots' experiment defaults --------------------------------------------------------


@pytest.mark.parametrize("name", ROBOTS)
def test_every_robot_has_experiment_defaults_and_they_drive_the_grids(name):
    robot = get_robot(name)
    ex = robot.experiments
    assert isinstance(ex, ExperimentDefaults)
    # the push sweep's grid
    calls = []

    def simulate(track, seconds, push):
        calls.append(push)
        return False

    cfg = push_recovery.PushRecoveryConfig(robot=name)
    sw = push_recovery.sweep(robot, None, cfg, simulate=simulate, log=lambda *a: None)
    assert sw["forces_n"] == list(ex.push_forces_n)
    assert sw["durations_s"] == list(ex.push_durations_s)
    assert len(sw["phases"]) == ex.push_phases
    n_dirs = len(push_recovery.default_directions(robot))
    assert len(sw["cells"]) == n_dirs * len(ex.push_durations_s) * ex.push_phases
    assert calls[-1].dur == ex.push_durations_s[-1]
    assert abs(calls[-1].fx) + abs(calls[-1].fy) == ex.push_forces_n[-1]
    # the paper's tests
    tests = push_recovery.paper_tests(robot)
    assert tests and [t.name for t in tests] == [t["name"] for t in ex.push_tests]
    # the slope sweep
    c = slope_sweep.SlopeSweepConfig(robot=name).resolved()
    assert (c.slope_min, c.slope_max, c.slope_step) == tuple(ex.slope_range_deg)
    assert c.run_ups == tuple(ex.slope_run_ups_m) and c.slope_length_m == ex.slope_length_m
    assert slope_sweep.seconds_for(slope_sweep.SlopeSweepConfig(robot=name)) == (
        ex.slope_sweep_seconds
    )
    assert slope_sweep.seconds_for(slope_sweep.SlopeSweepConfig(robot=name, seconds=3.0)) == 3.0
    # the acceptance distance, from the policy's robot
    path = os.path.join(ROOT, "policies", f"{name}_slopes.json")
    assert acceptance.Acceptance(policy=path).resolved().min_distance == (
        ex.acceptance_min_distance_m
    )
    # the report's walks and `lmpc train ROBOT`
    assert report.slope_walks(robot) == [tuple(w) for w in ex.report_slope_walks]
    assert defaults.train_config(name).robot == name


def test_the_robots_experiment_values():
    """The values the shipped results were made with."""
    from lmpc_jax.ars import ARSConfig
    from lmpc_jax.tracks import TrackConfig
    from lmpc_jax.train import TrainConfig

    rabbit, digit = get_robot("rabbit").experiments, get_robot("digit").experiments
    assert rabbit.push_durations_s == (0.05, 0.1, 0.25, 0.5) and rabbit.push_phases == 8
    assert digit.push_durations_s == (0.1, 0.2, 0.3) and digit.push_phases == 4
    assert rabbit.push_forces_n[0] == 5 and rabbit.push_forces_n[-1] == 1000
    assert digit.push_forces_n[0] == 20 and digit.push_forces_n[-1] == 800
    assert (rabbit.slope_sweep_seconds, digit.slope_sweep_seconds) == (20.0, 40.0)
    assert (rabbit.acceptance_min_distance_m, digit.acceptance_min_distance_m) == (4.0, 3.0)
    assert rabbit.report_matched_push_deg == 12.0 and digit.report_matched_push_deg is None
    t = push_recovery.paper_tests(get_robot("digit"))
    assert [(x.fx, x.fy, x.dur) for x in t[:3]] == [(-120.0, 0.0, d) for d in (0.1, 0.2, 0.3)]
    assert len(t) == 12 and {x.t for x in t} == {1.5}
    assert defaults.train_config("rabbit") == TrainConfig(
        robot="rabbit",
        iterations=40,
        run_dir="runs/rabbit",
        ars=ARSConfig(n_directions=16, tracks_per_direction=2, episode_seconds=10.0),
    )
    assert defaults.train_config("digit") == TrainConfig(
        robot="digit",
        iterations=30,
        run_dir="runs/digit",
        ars=ARSConfig(n_directions=8, tracks_per_direction=1, episode_seconds=7.0),
        tracks=TrackConfig(run_up_m=1.0, slope_length_m=(2.0, 3.0), start_range_m=(-0.5, 0.8)),
        warmup_rollouts=8,
    )
    with pytest.raises(ValueError, match="no field"):
        defaults.with_overrides(TrainConfig(), {"no_such_field": 1})


def test_no_experiment_branches_on_a_robot_name():
    """Per-robot settings come from RobotSpec.experiments (robot-named recipes aside)."""
    here = os.path.join(ROOT, "lmpc_jax", "experiments")
    for path in glob.glob(os.path.join(here, "**", "*.py"), recursive=True):
        if os.path.basename(path) in ("rabbit_slopes.py", "digit_slopes.py"):
            continue
        src = open(path).read()
        for name in ROBOTS:
            assert f'"{name}"' not in src and f"'{name}'" not in src, (path, name)
        assert ".name ==" not in src and ".name !=" not in src, path


# -- command lines --------------------------------------------------------------------------


@pytest.mark.parametrize(
    "module, args",
    [
        (push_recovery, ["--phases", "0"]),
        (push_recovery, ["--robot", "nobody"]),
        (push_recovery, ["--forces", "10", "5"]),
        (push_recovery, ["--policy", "/nonexistent.json"]),
        (slope_sweep, ["--slope-min", "50"]),
        (slope_sweep, ["--seconds", "abc"]),
        (report, ["--robots", "nobody"]),
        (report, ["--all", "--from-results"]),
        (present, ["--experiments", "nothing"]),
        (present, ["--robots", "nobody"]),
        (beh_exp, ["--behaviours", "moonwalk"]),
        (push_recovery, ["--no-such-flag"]),
    ],
)
def test_bad_cli_input_exits_2_with_one_line(module, args, capsys):
    with pytest.raises(SystemExit) as e:
        module.main(args)
    assert e.value.code == 2
    err = capsys.readouterr().err.strip()
    assert err and len(err.splitlines()) == 1, err
    assert "error" in err


@pytest.mark.parametrize(
    "module, args, named",
    [
        (acceptance, ["--compare-seconds", "-1"], "--compare-seconds -1.0 must be"),
        (acceptance, ["--seconds", "0"], "--seconds 0.0 must be"),
        (digit_slopes_exp, ["--check-seconds", "-1"], "--check-seconds -1.0 must be"),
        (rabbit_slopes_exp, ["--check-seconds", "-1"], "--check-seconds -1.0 must be"),
        # an experiment that ships one robot's files trains that robot only
        (rabbit_slopes_exp, ["--train.robot", "digit"], "this experiment trains rabbit"),
    ],
)
def test_a_bad_option_is_named_in_its_one_line(module, args, named, capsys):
    with pytest.raises(SystemExit) as e:
        module.main(args)
    err = capsys.readouterr().err.strip()
    assert e.value.code == 2 and len(err.splitlines()) == 1 and named in err, err


def test_shim_runs_as_a_module():
    r = subprocess.run(
        [sys.executable, "-m", "experiments.slope_sweep", "--slope-step", "0"],
        capture_output=True,
        text=True,
        timeout=60,
        cwd=ROOT,
    )
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1


@pytest.mark.skipif(codegen_c.find_compiler() is None, reason="no C compiler")
def test_acceptance_walks_with_the_generated_c_controller_as_with_numpy():
    base = acceptance.Acceptance(
        policy=os.path.join(ROOT, "policies", "rabbit_nominal.json"),
        slopes=(11.0,),
        seconds=4.0,
        compare_seconds=1.0,
    )
    base = dataclasses.replace(base, mjx=False)
    rows = {c: acceptance.run(dataclasses.replace(base, controller=c)) for c in ("numpy", "c")}
    assert [r["controller"] for r in rows["c"]] == ["c", "c"]
    for a, b in zip(rows["numpy"], rows["c"], strict=True):
        assert a["mujoco"]["fell"] == b["mujoco"]["fell"]
        assert abs(a["mujoco"]["distance_m"] - b["mujoco"]["distance_m"]) < 1e-6
    assert "MuJoCo C, C controller: 4 s" in acceptance.markdown(rows["c"], 4.0)
    with pytest.raises(ValueError, match="--controller 'fortran' is not allowed"):
        dataclasses.replace(base, controller="fortran").validate()


def test_push_and_slope_experiments_walk_with_the_files_controller_constants():
    """The push-recovery and slope-sweep experiments load a policy file's controller
    section with its gains: a calibrating policy (rabbit_slopes: a stand before the
    walk, a higher swing) keeps its constants; a file with the default constants
    (rabbit_nominal) gets the registered robot itself."""
    from lmpc_jax.experiments._common import load_policy_or_seed

    path = os.path.join(os.path.dirname(__file__), "..", "policies", "rabbit_slopes.json")
    pol = load_policy(path)
    robot, params, _ = load_policy_or_seed("rabbit", path)
    assert robot.controller == pol.controller
    assert robot.controller.stand_time == 1.0 and robot.controller.swing_lift > 0.0
    np.testing.assert_array_equal(params["M"], pol.params["M"])
    nominal = os.path.join(os.path.dirname(__file__), "..", "policies", "rabbit_nominal.json")
    robot, _, _ = load_policy_or_seed("rabbit", nominal)
    assert robot is get_robot("rabbit")
