"""Input files that are wrong in ways the loaders used to miss: hand-edited policy files
(gait and joint fields that claim constants the simulation does not use), broken
metrics.jsonl lines, damaged checkpoints, a broken C compiler, an unreachable display.
Each gets one line naming the file or field, the bad value and what is allowed, and the
exit code of `lmpc --help`'s scheme (2 bad input, 3 the environment)."""

import glob
import json
import logging
import os
import subprocess
import sys

import jax
import numpy as np
import pytest

from lmpc_jax import ars, checkpoint, cli, glbackend, policy, runlog, safeio
from lmpc_jax.codegen import runtime
from lmpc_jax.policy_file import PolicyFileError, load_policy, save_policy, shipped_policies
from lmpc_jax.robots import get_robot

RABBIT = get_robot("rabbit")
POLICIES = os.path.join(os.path.dirname(__file__), "..", "policies")
EPISODE = ["--track", "0:1", "--seconds", "1"]


def _one_line(text: str) -> str:
    lines = [ln for ln in text.strip().splitlines() if ln.strip()]
    assert len(lines) == 1 and "Traceback" not in text, text[-2000:]
    return lines[0]


def _tampered(tmp_path, change, name="rabbit_slopes"):
    """A copy of the shipped policy `name` with `change(doc)` applied, in tmp_path."""
    with open(shipped_policies()[name]) as f:
        doc = json.load(f)
    change(doc)
    path = tmp_path / f"{name}_tampered.json"
    path.write_text(json.dumps(doc))  # NaN is written as NaN, as a hand edit would
    return str(path)


def _set(section, key, value):
    return lambda d: d[section].__setitem__(key, value)


# ---- 1. every descriptive field of a policy file is checked --------------------------------


@pytest.mark.parametrize(
    "change, needle",
    [
        (_set("joints", "kp_nm_per_rad", float("nan")), "joints kp_nm_per_rad=nan differs"),
        (_set("joints", "kp_nm_per_rad", -2000.0), "joints kp_nm_per_rad=-2000.0 differs"),
        (_set("joints", "kd_nms_per_rad", 11.0), "joints kd_nms_per_rad=11.0 differs"),
        (_set("joints", "torque_limit_nm", 0), "joints torque_limit_nm=0 differs"),
        (_set("gait", "n_substeps", 0), "gait n_substeps=0 differs"),
        (_set("gait", "n_substeps", -5), "gait n_substeps=-5 differs"),
        (_set("gait", "n_substeps", 2.5), "gait n_substeps=2.5 differs"),
        (_set("gait", "n_substeps", 1e9), "gait n_substeps=1000000000.0 differs"),
        (_set("gait", "n_substeps", "5"), "gait n_substeps='5' differs"),
        (_set("gait", "n_substeps", True), "gait n_substeps=True differs"),
        (_set("gait", "physics_dt_s", 0), "gait physics_dt_s=0 differs"),
        (_set("gait", "physics_dt_s", 1.0), "gait physics_dt_s=1.0 differs"),
        (_set("gait", "control_dt_s", 0.5), "gait control_dt_s=0.5 differs"),
        (_set("gait", "legs_phase_offset", 0.25), "gait legs_phase_offset=0.25 differs"),
        (_set("gait", "frequency_hz", 10**400), "gait frequency_hz=1000"),  # no OverflowError
        (_set("joints", "names", ["left_hip", "left_knee"]), "joints names=['left_hip', 'le"),
    ],
)
def test_a_tampered_gait_or_joint_field_is_refused_naming_field_and_values(
    tmp_path, change, needle
):
    path = _tampered(tmp_path, change)
    with pytest.raises(PolicyFileError) as e:
        load_policy(path)
    msg = str(e.value)
    assert "\n" not in msg and len(msg) < 400 and msg.startswith(f"{path}: ")
    assert needle in msg
    # ... and the robot's own value, so that the user sees what is allowed
    field = needle.split("=")[0].split()[-1]
    section = needle.split()[0]
    robot_value = json.load(open(shipped_policies()["rabbit_slopes"]))[section][field]
    assert f"this lmpc-jax's rabbit {section} ({robot_value!r}" in msg
    assert "cannot change the robot's constants" in msg


@pytest.mark.parametrize(
    "change, needle",
    [
        (lambda d: d["policy"]["physical_gains"][1].__setitem__(2, float("nan")), "non-finite"),
        (lambda d: d["policy"]["physical_gains"][0].__setitem__(0, 123.0), "physical_gains[0][0]"),
        (lambda d: d["policy"].update(physical_gains=[[0.0] * 3] * 2), "'physical_gains' has"),
        (lambda d: d["gait"].update(stance_ratio=0.6), "gait field(s) ['stance_ratio'] are"),
        (lambda d: d["joints"].update(kp_per_joint=[1, 2]), "joints field(s) ['kp_per_joint']"),
        (lambda d: d.update(joints=[1, 2]), "'joints' must be an object"),
        (lambda d: d["observation"].update(units=["m", "m", "m"]), "observation units ['m'"),
        (lambda d: d["action"].update(units="m"), "action units 'm' do not match"),
        (lambda d: d["policy"].update(orientation=["M"]), "'orientation' must be a string"),
        (lambda d: d.update(created=20260101), "'created' must be a string"),
        (lambda d: d.update(lmpc_jax_version=None), "'lmpc_jax_version' must be a string"),
    ],
)
def test_other_descriptive_fields_are_checked(tmp_path, change, needle):
    path = _tampered(tmp_path, change)
    with pytest.raises(PolicyFileError) as e:
        load_policy(path)
    assert "\n" not in str(e.value) and needle in str(e.value), str(e.value)


def test_the_unknown_field_message_lists_the_known_ones(tmp_path):
    path = _tampered(tmp_path, lambda d: d["gait"].update(stance_ratio=0.6))
    with pytest.raises(PolicyFileError, match="known: frequency_hz, hip_height_m, .*n_substeps"):
        load_policy(path)


def test_the_physical_gains_message_names_both_values(tmp_path):
    path = _tampered(tmp_path, lambda d: d["policy"]["physical_gains"][0].__setitem__(0, 123.0))
    K = policy.physical_gains(load_policy("rabbit_slopes").params)
    with pytest.raises(PolicyFileError) as e:
        load_policy(path)
    assert "physical_gains[0][0]=123.0 differs" in str(e.value)
    assert repr(float(K[0, 0])) in str(e.value)


def test_fields_a_file_leaves_out_make_no_claim(tmp_path):
    """Only what a file carries is checked: the joints section, the units and the
    physical gains may be missing (the gait's frequency, hip and swing height may not)."""

    def strip(d):
        del d["joints"], d["policy"]["physical_gains"], d["observation"]["units"]
        for key in ("physics_dt_s", "n_substeps", "control_dt_s", "legs_phase_offset"):
            del d["gait"][key]

    pol = load_policy(_tampered(tmp_path, strip))
    ref = load_policy("rabbit_slopes")
    for k in ref.params:
        np.testing.assert_array_equal(pol.params[k], ref.params[k])
    path = _tampered(tmp_path, lambda d: d["gait"].pop("hip_height_m"))
    with pytest.raises(PolicyFileError, match=r"gait hip_height_m=None differs .*\(0\.72\)"):
        load_policy(path)


def test_every_shipped_policy_and_a_fresh_save_load(tmp_path):
    files = sorted(glob.glob(os.path.join(POLICIES, "*.json")))
    assert len(files) >= 10
    for path in files:
        load_policy(path)
    for name in ("rabbit", "digit"):
        robot = get_robot(name)
        path, _ = save_policy(tmp_path / f"{name}.json", robot, policy.seed_params(robot))
        load_policy(path)


def test_the_cli_refuses_a_tampered_policy_in_one_line(tmp_path, capsys):
    path = _tampered(tmp_path, _set("gait", "n_substeps", 0))
    out = tmp_path / "c_out"
    for argv in (
        ["evaluate", path, *EPISODE],
        ["export", path, "--format", "c", "--out", str(out)],
    ):
        assert cli.main(argv) == 2, argv
        line = _one_line(capsys.readouterr().err)
        assert line.startswith(f"lmpc {argv[0]}: error: {path}: gait n_substeps=0 differs")
        assert "(5)" in line
    assert not out.exists()


# ---- 2. metrics.jsonl: every line is checked ------------------------------------------------


def _row(it, **extra):
    row = {"iteration": it, "wall_s": 1.5 * it, "iter_s": 1.5, "reward_policy": 10.0 + it}
    row.update(
        reward_mean=9.0, reward_max=11.0, distance_policy=0.1, distance_mean=0.1,
        falls_policy=0.0, falls_perturbed=0.0,
    )  # fmt: skip
    return {**row, **extra}


@pytest.fixture
def run_dir(tmp_path):
    run = tmp_path / "run"
    run.mkdir()
    (run / "metrics.jsonl").write_text("".join(json.dumps(_row(i)) + "\n" for i in (1, 2, 3)))
    return run


def _append(run, text):
    with open(run / "metrics.jsonl", "a") as f:
        f.write(text)


@pytest.mark.parametrize(
    "line, why",
    [
        ("[1,2]\n", "line 4 is an array, not a JSON object"),
        ("3\n", "line 4 is a number, not a JSON object"),
        (json.dumps({"iteration": 4}) + "\n", "line 4 lacks 'wall_s'"),
        (json.dumps({"wall_s": 4.0}) + "\n", "line 4 lacks 'iteration'"),
        (json.dumps(_row(4, wall_s="abc")) + "\n", "line 4 'wall_s' is 'abc', not a number"),
        (json.dumps(_row(4, wall_s=None)) + "\n", "line 4 'wall_s' is None, not a number"),
        (json.dumps(_row(4, wall_s=float("nan"))) + "\n", "'wall_s' is nan, not a finite"),
        (json.dumps(_row(4, wall_s=-1.0)) + "\n", "'wall_s' is -1.0, not a finite number"),
        (json.dumps(_row(4, iteration=0)) + "\n", "'iteration' is 0, not a whole number"),
        (json.dumps(_row(4, iteration=2.5)) + "\n", "'iteration' is 2.5, not a whole number"),
        (json.dumps(_row(4, reward_policy=True)) + "\n", "'reward_policy' is True, not a"),
        (json.dumps(_row(4, slope_limit_deg=3.0, falls_perturbed="x")) + "\n", "'falls_pert"),
        ('{"iteration": 4, "wall_s": 1e999999}\n', "'wall_s' is inf, not a finite"),
        ('{"iteration": 4,\n', "line 4 is not valid JSON"),  # cut, then a newline: damage
    ],
)
def test_a_damaged_metrics_line_names_file_line_and_problem(run_dir, line, why):
    _append(run_dir, line)
    with pytest.raises(runlog.MetricsFileError) as e:
        runlog.read_metrics(str(run_dir))
    msg = str(e.value)
    path = os.path.join(str(run_dir), "metrics.jsonl")
    assert "\n" not in msg and msg.startswith(f"metrics file {path!r} ") and why in msg, msg
    assert msg.endswith("each line is a JSON object of numbers with 'iteration' and 'wall_s'")
    assert safeio.exit_code(e.value) == safeio.EXIT_BAD_INPUT


def test_a_curriculum_row_needs_the_share_of_falls(run_dir):
    row = _row(4, slope_limit_deg=3.0)
    del row["falls_perturbed"]
    _append(run_dir, json.dumps(row) + "\n")
    with pytest.raises(runlog.MetricsFileError, match="line 4 lacks 'falls_perturbed'"):
        runlog.read_metrics(str(run_dir))


def test_a_torn_last_line_is_a_row_being_written_not_damage(run_dir):
    _append(run_dir, '{"iteration": 4, "wall_')  # no newline: a killed run's last write
    rows = runlog.read_metrics(str(run_dir))
    assert [r["iteration"] for r in rows] == [1, 2, 3]
    _append(run_dir, "\n\n")  # empty lines are no rows, but now the cut line is complete
    with pytest.raises(runlog.MetricsFileError, match="line 4 is not valid JSON"):
        runlog.read_metrics(str(run_dir))


def test_metrics_files_that_cannot_be_read(tmp_path):
    with pytest.raises(runlog.MetricsFileError, match="does not exist"):
        runlog.read_metrics(str(tmp_path / "nope"))
    with pytest.raises(runlog.MetricsFileError, match="has no metrics.jsonl"):
        runlog.read_metrics(str(tmp_path))
    (tmp_path / "metrics.jsonl").mkdir()
    with pytest.raises(runlog.MetricsFileError, match="is a folder"):
        runlog.read_metrics(str(tmp_path))
    (tmp_path / "metrics.jsonl").rmdir()
    (tmp_path / "metrics.jsonl").write_bytes(b'{"iteration": 1, "wall_s": 1}\n\xff\xfe\n')
    with pytest.raises(runlog.MetricsFileError, match="line 2 is not UTF-8 text"):
        runlog.read_metrics(str(tmp_path))
    (tmp_path / "metrics.jsonl").write_text("")
    with pytest.raises(runlog.MetricsFileError, match="holds no iterations yet"):
        runlog.read_metrics(str(tmp_path))


def test_a_resume_sets_a_damaged_metrics_file_aside_and_keeps_its_rows(run_dir):
    lines = (run_dir / "metrics.jsonl").read_text().splitlines(keepends=True)
    lines.insert(1, "[1,2]\n")
    lines[2] = json.dumps(_row(2, wall_s="abc")) + "\n"
    original = "".join(lines)
    (run_dir / "metrics.jsonl").write_text(original)
    messages = []
    log = runlog.MetricsLog(str(run_dir), resume_from=3, log=messages.append)
    assert [r["iteration"] for r in log.rows] == [1, 3]
    aside = [f for f in os.listdir(run_dir) if f.startswith("metrics.jsonl.damaged-")]
    assert len(aside) == 1 and (run_dir / aside[0]).read_text() == original  # nothing lost
    path = os.path.join(str(run_dir), "metrics.jsonl")
    assert len(messages) == 1 and "\n" not in messages[0]
    assert messages[0].startswith(f"warning: metrics file {path!r} line 2 is an array")
    assert "(and 1 more line(s))" in messages[0] and aside[0] in messages[0]
    assert "keeps its 2 valid row(s) up to iteration 3" in messages[0]
    # the rewritten log is readable, and goes on
    assert [r["iteration"] for r in runlog.read_metrics(str(run_dir))] == [1, 3]
    log.append(_row(4))
    assert [r["iteration"] for r in runlog.read_metrics(str(run_dir))] == [1, 3, 4]
    assert float(log.rows[-1]["wall_s"]) == 6.0


def test_a_resume_says_it_drops_a_cut_off_last_line(run_dir, capsys):
    cut = '{"iteration": 4, "wall_'  # the write of iteration 4, killed before its newline
    _append(run_dir, cut)
    log = runlog.MetricsLog(str(run_dir), resume_from=3)  # (lmpc train's: on stderr)
    out, err = capsys.readouterr()
    path = os.path.join(str(run_dir), "metrics.jsonl")
    assert out == "" and _one_line(err) == (
        f"note: dropped a cut-off last line of {path} ({len(cut)} bytes) written when "
        "the run was interrupted"
    )
    assert [r["iteration"] for r in log.rows] == [1, 2, 3]
    assert (run_dir / "metrics.jsonl").read_text().endswith("}\n")  # the cut line gone
    assert set(os.listdir(run_dir)) == {"metrics.jsonl", "metrics.csv"}
    # with damaged lines the file is set aside whole (the cut line in it): one warning
    _append(run_dir, "[1,2]\n" + cut)
    messages = []
    runlog.MetricsLog(str(run_dir), resume_from=3, log=messages.append)
    assert len(messages) == 1 and messages[0].startswith("warning: ") and "line 4" in messages[0]
    assert runlog.cut_off_bytes(b'{"iteration": 1, "wall_s": 1}') == 0  # whole: a row
    assert runlog.cut_off_bytes(b"\n\n") == runlog.cut_off_bytes(b"") == 0


def test_an_intact_metrics_file_resumes_silently(run_dir):
    messages = []
    log = runlog.MetricsLog(str(run_dir), resume_from=2, log=messages.append)
    assert [r["iteration"] for r in log.rows] == [1, 2] and messages == []
    assert set(os.listdir(run_dir)) == {"metrics.jsonl", "metrics.csv"}


@pytest.mark.parametrize("bad", ["[1,2]", '{"iteration": 4}', '{"iteration": 4, "wall_s": "a"}'])
def test_lmpc_plot_of_a_damaged_metrics_file_is_exit_2(run_dir, capsys, bad):
    _append(run_dir, bad + "\n")
    code = cli.main(["plot", str(run_dir)])
    line = _one_line(capsys.readouterr().err)
    assert code == 2 and "metrics.jsonl' line 4 " in line


# ---- 3. damaged checkpoints: one account of what happened ----------------------------------


def _state(seed):
    st = ars.init_state(policy.seed_params(RABBIT), jax.random.PRNGKey(seed), 0.03)
    return st.replace(iteration=st.iteration + seed)


@pytest.fixture
def two_steps(tmp_path):
    ckpt = tmp_path / "checkpoints"
    checkpoint.save(str(ckpt), _state(1))
    checkpoint.save(str(ckpt), _state(2))
    return ckpt


def _break(step_dir):
    with open(step_dir / "default" / "_METADATA", "r+b") as f:
        f.truncate(10)


def test_a_damaged_newest_step_names_the_step_used_instead(two_steps):
    _break(two_steps / "2")
    messages = []
    _, step = checkpoint.restore(str(two_steps), _state(0), log=messages.append)
    assert step == 1
    assert messages == [
        f"checkpoint step 2 in {two_steps} is damaged: its metadata cannot be read "
        "(ValueError); using step 1"
    ]


def test_a_resume_sets_the_damaged_step_aside_in_one_line(two_steps):
    _break(two_steps / "2")
    messages = []
    _, step = checkpoint.restore(
        str(two_steps), _state(0), log=messages.append, set_aside_damaged=True
    )
    assert step == 1 and len(messages) == 1
    assert messages[0].startswith("warning: set the damaged checkpoint step 2 aside as ")
    assert messages[0].endswith("(its metadata cannot be read (ValueError)); using step 1")


def test_no_readable_step_says_so_once_and_promises_nothing(two_steps):
    _break(two_steps / "1")
    _break(two_steps / "2")
    messages = []
    with pytest.raises(checkpoint.CheckpointError) as e:
        checkpoint.restore(str(two_steps), _state(0), log=messages.append)
    assert messages == []  # no "using the previous one" before the error
    msg = str(e.value)
    assert "\n" not in msg and f"no checkpoint in {two_steps} is readable" in msg
    assert "newest, step 2" in msg and "1 older step(s) damaged too" in msg
    assert safeio.exit_code(e.value) == 2


def test_an_empty_step_metadata_file_logs_nothing(two_steps, caplog):
    (two_steps / "2" / "_CHECKPOINT_METADATA").write_text("")
    messages = []
    with caplog.at_level(logging.DEBUG):
        _, step = checkpoint.restore(str(two_steps), _state(0), log=messages.append)
        checkpoint.steps(str(two_steps))
    assert step == 2 and messages == []
    assert not [r for r in caplog.records if r.name == "absl"], caplog.text


def test_late_closed_loop_reports_of_orbax_are_dropped(two_steps, monkeypatch):
    seen = []
    monkeypatch.setattr(sys, "unraisablehook", seen.append)  # the hook that was there
    checkpoint.restore(str(two_steps), _state(0))
    hook = sys.unraisablehook
    assert getattr(hook, "_lmpc_drops_closed_loop", False)

    class Report:
        exc_type, exc_traceback, err_msg, object = RuntimeError, None, None, None

        def __init__(self, text):
            self.exc_value = RuntimeError(text)

    hook(Report("Event loop is closed"))  # orbax's late callbacks: dropped
    other = Report("something else")
    hook(other)  # anything else: to the hook that was there
    assert seen == [other]
    checkpoint._drop_closed_loop_reports()  # installed once
    assert sys.unraisablehook is hook


# ---- 4. a broken C compiler is the environment's, with its own error line --------------------


@pytest.fixture
def broken_cc(tmp_path, monkeypatch):
    cc = tmp_path / "brokencc"
    cc.write_text(
        "#!/bin/sh\necho 'note: something first' >&2\n"
        "echo 'cc1: error: bad option -ffp-contract=off' >&2\necho 'more' >&2\nexit 1\n"
    )
    cc.chmod(0o755)
    monkeypatch.setenv("CC", str(cc))
    monkeypatch.setenv("LMPC_C_CACHE", str(tmp_path / "cache"))
    return str(cc)


def test_a_failing_compiler_is_a_compile_error_with_its_first_error_line(tmp_path, broken_cc):
    with pytest.raises(runtime.CompileError) as e:
        runtime.compile_shared(str(tmp_path), str(tmp_path / "x.so"))
    msg = str(e.value)
    assert "\n" not in msg and broken_cc in msg
    assert "cc1: error: bad option -ffp-contract=off" in msg and "note:" not in msg
    assert "--controller numpy" in msg
    assert "more" in e.value.output and e.value.command[0] == broken_cc
    assert isinstance(e.value, runtime.NoCompilerError)  # the family callers already catch
    assert safeio.exit_code(e.value) == safeio.EXIT_ENVIRONMENT


def test_a_failing_compiler_makes_auto_the_numpy_controller(broken_cc):
    """controller="auto" (CPU training's C-in-the-loop option) falls back to numpy when the
    compiler found does not work, as when there is none; "c" says why it cannot."""
    from lmpc_jax import control
    from lmpc_jax.episode.cpu import Episodes
    from lmpc_jax.robots import get_robot

    eps = Episodes(get_robot("rabbit"))
    assert eps.controller_fn("auto") is control.control_step
    with pytest.raises(runtime.CompileError):
        eps.controller_fn("c")


def test_a_compiler_that_cannot_run_or_is_not_there(tmp_path, monkeypatch):
    junk = tmp_path / "junkcc"
    junk.write_text("not a program")
    junk.chmod(0o755)
    monkeypatch.setenv("CC", str(junk))
    with pytest.raises(runtime.CompileError, match="cannot be run"):
        runtime.compile_shared(str(tmp_path), str(tmp_path / "x.so"))
    monkeypatch.setenv("CC", str(tmp_path / "missing-cc"))
    assert runtime.find_compiler() is None  # a $CC that is not there is not replaced by cc
    with pytest.raises(runtime.NoCompilerError) as e:
        runtime.compile_shared(str(tmp_path), str(tmp_path / "x.so"))
    assert "$CC=" in str(e.value) and "missing-cc" in str(e.value)
    assert safeio.exit_code(e.value) == safeio.EXIT_ENVIRONMENT


def test_lmpc_evaluate_with_a_broken_compiler_is_exit_3(broken_cc, capsys):
    code = cli.main(["evaluate", "rabbit_seed", *EPISODE, "--controller", "c"])
    line = _one_line(capsys.readouterr().err)
    assert "cc1: error: bad option" in line and "internal error" not in line
    assert code == safeio.EXIT_ENVIRONMENT


def test_lmpc_evaluate_with_a_broken_compiler_is_one_line_not_a_bug(broken_cc, capsys):
    code = cli.main(["evaluate", "rabbit_seed", *EPISODE, "--controller", "c"])
    line = _one_line(capsys.readouterr().err)
    assert code != safeio.EXIT_INTERNAL and "internal error" not in line
    assert line.startswith("lmpc evaluate: error: ") and "cc1: error: bad option" in line


# ---- 5. a display that is set but cannot be reached --------------------------------------------


def test_an_unreachable_display_is_one_line_naming_it(monkeypatch):
    monkeypatch.setenv("DISPLAY", ":99")
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    with pytest.raises(glbackend.RenderUnavailableError) as e:
        glbackend.check_window_system()
    msg = str(e.value)
    assert "\n" not in msg and "DISPLAY=':99' cannot be reached" in msg and "lmpc render" in msg
    monkeypatch.delenv("DISPLAY")
    with pytest.raises(glbackend.RenderUnavailableError, match="no DISPLAY or WAYLAND_DISPLAY"):
        glbackend.check_window_system()


def test_a_reachable_display_passes_the_probe(tmp_path, monkeypatch):
    (tmp_path / "glfw.py").write_text(  # a GLFW that initialises: the probe says yes
        "def set_error_callback(f):\n    pass\ndef init():\n    return True\n"
        "def terminate():\n    pass\n"
    )
    monkeypatch.setenv("PYTHONPATH", str(tmp_path))
    monkeypatch.setenv("DISPLAY", ":0")
    assert glbackend.check_window_system() is None


def test_mujoco_gl_glfw_without_a_reachable_display_is_one_line(monkeypatch):
    monkeypatch.setattr(glbackend, "_chosen_backend", None)
    monkeypatch.setenv("MUJOCO_GL", "glfw")
    monkeypatch.setenv("DISPLAY", ":99")
    with pytest.raises(glbackend.RenderUnavailableError, match="MUJOCO_GL=glfw renders through"):
        glbackend.choose_gl_backend()
    assert glbackend._chosen_backend is None


def test_lmpc_view_on_an_unreachable_display_is_exit_3(tmp_path):
    env = {**os.environ, "DISPLAY": ":99"}
    env.pop("WAYLAND_DISPLAY", None)
    r = subprocess.run(
        [sys.executable, "-m", "lmpc_jax.cli", "view", "rabbit_seed", *EPISODE],
        capture_output=True,
        text=True,
        timeout=120,
        env=env,
        cwd=tmp_path,
    )
    line = _one_line(r.stderr)
    assert r.returncode == 3 and "DISPLAY=':99'" in line and "GLFWError" not in r.stderr
