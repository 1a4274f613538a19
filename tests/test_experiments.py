"""The experiments: behaviours, push sweep bookkeeping, slope sweep, report, CLI errors."""

import json
import os
import shutil
import subprocess
import sys

import numpy as np
import pytest

from lmpc_jax import behaviours, policy
from lmpc_jax.experiments import behaviours as beh_exp
from lmpc_jax.experiments import push_recovery, report, slope_sweep
from lmpc_jax.policy_file import load_policy, save_policy
from lmpc_jax.robots import get_robot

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
    from lmpc_jax.robots import get_robot

    robot = get_robot(robot_name)
    path = os.path.join(ROOT, "policies", f"{robot_name}_{name}.json")
    pol = load_policy(path)
    assert pol.robot == robot_name and pol.meta["behaviour"] == name
    expected = behaviours.seed_params(robot, name)
    for k in ("M", "a0", "mu", "sigma"):
        np.testing.assert_allclose(pol.params[k], expected[k], atol=1e-12)
    r = beh_exp.walk_mujoco(robot, pol.params, 8.0)
    assert not r["fell"] and r["time_s"] == pytest.approx(8.0)
    if name == "backward":
        assert r["distance_m"] <= -0.8
        assert r["excursion_m"] == pytest.approx(-r["distance_m"], abs=0.05)
    else:
        assert r["excursion_m"] <= 0.3
        assert abs(r["distance_m"]) <= r["excursion_m"] + 1e-9


def test_criteria():
    back, here = behaviours.CRITERIA["backward"], behaviours.CRITERIA["in_place"]
    assert back.check(False, -2.5, 2.5) and not back.check(False, -1.5, 1.5)
    assert not back.check(True, -5.0, 5.0)
    assert here.check(False, 0.1, 0.25) and not here.check(False, 0.0, 0.31)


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
    md = push_recovery.markdown("rabbit", "fake", [], sw, "cmd")
    assert "| +x | >= 80 |" in md and "| -x | 40 |" in md


def test_push_heatmap_and_files(tmp_path):
    cfg = push_recovery.PushRecoveryConfig(forces=(20.0, 40.0), durations=(0.1,), phases=2)
    sw = push_recovery.sweep(RABBIT, None, cfg, simulate=lambda *a: False, log=lambda *a: None)
    png = push_recovery.heatmap(sw, str(tmp_path / "h.png"), "t")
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


def test_report_writes_its_files(tmp_path):
    pdir = tmp_path / "policies"
    pdir.mkdir()
    save_policy(pdir / "rabbit_slopes.json", RABBIT, policy.seed_params(RABBIT))
    for name in ("backward", "in_place"):
        shutil.copy(os.path.join(ROOT, "policies", f"rabbit_{name}.json"), pdir)
        shutil.copy(os.path.join(ROOT, "policies", f"rabbit_{name}.npz"), pdir)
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


def test_shim_runs_as_a_module():
    r = subprocess.run(
        [sys.executable, "-m", "experiments.slope_sweep", "--slope-step", "0"],
        capture_output=True,
        text=True,
        timeout=60,
        cwd=ROOT,
    )
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1
