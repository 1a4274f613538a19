import json
import subprocess
import sys

import pytest

from lmpc_jax import cli, policy
from lmpc_jax.policy_file import save_policy
from lmpc_jax.robots import get_robot


def lmpc(*args, cwd=None):
    return subprocess.run(
        [sys.executable, "-m", "lmpc_jax.cli", *args],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=cwd,
    )


@pytest.fixture(scope="module")
def seed_file(tmp_path_factory):
    path, _ = save_policy(
        tmp_path_factory.mktemp("p") / "seed.json",
        get_robot("rabbit"),
        policy.seed_params(get_robot("rabbit")),
    )
    return path


def test_evaluate_prints_the_json_interface(seed_file):
    r = lmpc(
        "evaluate",
        seed_file,
        "--track",
        "0:1,7:2,0:3",
        "--seconds",
        "2",
        "--backend",
        "mujoco",
        "--push",
        "t=1.0,fx=5,dur=0.2",
        "--seed",
        "3",
        "--json",
    )
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout.strip().splitlines()[-1])
    assert set(out) == {
        "robot",
        "backend",
        "fell",
        "time_s",
        "distance_m",
        "mean_speed_mps",
        "max_abs_pitch_deg",
        "max_abs_roll_deg",
    }
    assert out["robot"] == "rabbit" and out["backend"] == "mujoco"
    assert out["time_s"] == pytest.approx(2.0) and out["distance_m"] > 0.3


@pytest.mark.parametrize(
    "args, needle",
    [
        (["--track", "0:2,abc", "--seconds", "2"], "abc"),
        (["--track", "0:2,95:3", "--seconds", "2"], "95"),
        (["--track", "0:2", "--seconds", "-1"], "-1"),
        (["--track", "0:2", "--seconds", "nan"], "nan"),
        (["--track", "0:2", "--seconds", "2", "--push", "t=1,fz=3"], "fz"),
        (["--track", "0:2", "--seconds", "2", "--push", "fx=3"], "t="),
        (["--track", "0:2", "--seconds", "2", "--backend", "gpu"], "gpu"),
    ],
)
def test_bad_input_exits_2_with_one_line(seed_file, args, needle):
    r = lmpc("evaluate", seed_file, *args)
    assert r.returncode == 2
    lines = [ln for ln in r.stderr.strip().splitlines() if ln.strip()]
    assert len(lines) == 1, r.stderr
    assert needle in lines[0]
    assert "Traceback" not in r.stderr


def test_shipped_policies_by_name_from_any_folder(tmp_path):
    def run(*args):
        return lmpc(*args, cwd=tmp_path)

    r = run("evaluate", "rabbit_slopes", "--track", "0:2", "--seconds", "0.5", "--json")
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["robot"] == "rabbit"
    r = run("export", "digit_slopes", "--format", "c", "--out", "c_out")
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "c_out" / "lmpc_controller.c").is_file()
    r = run("evaluate", "digit_slope", "--track", "0:2", "--seconds", "0.5")
    assert r.returncode == 2 and "digit_slopes" in r.stderr and "Traceback" not in r.stderr


def test_missing_policy_and_unknown_robot(tmp_path, seed_file):
    r = lmpc("evaluate", str(tmp_path / "none.json"), "--track", "0:2", "--seconds", "1")
    assert r.returncode == 2 and "does not exist" in r.stderr
    doc = json.loads(open(seed_file).read())
    doc["robot"] = "atlas"
    bad = tmp_path / "atlas.json"
    bad.write_text(json.dumps(doc))
    r = lmpc("evaluate", str(bad), "--track", "0:2", "--seconds", "1")
    assert r.returncode == 2 and "atlas" in r.stderr and "Traceback" not in r.stderr
    r = lmpc("train", "atlas")
    assert r.returncode == 2 and "atlas" in r.stderr
    r = lmpc("export", str(tmp_path / "no_run"))
    assert r.returncode == 2 and "no_run" in r.stderr


def test_deploy_does_not_import_jax():
    code = "import sys, lmpc_jax.deploy, lmpc_jax.evaluate; print('jax' in sys.modules)"
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "False"


@pytest.mark.parametrize(
    "args, needle",
    [
        (["train", "rabbit", "--lr", "-0.1"], "lr"),
        (["train", "rabbit", "--noise", "nan"], "noise"),
        (["train", "rabbit", "--ars.episode-seconds", "-1"], "episode_seconds"),
        (["train", "rabbit", "--ars.n-directions", "0"], "n_directions"),
        (["train", "rabbit", "--tracks.slopes-deg", "50"], "50"),
        (["train", "rabbit", "--backend", "tpu9"], "tpu9"),
        (["train", "rabbit", "--iterations", "many"], "many"),
        (["train", "digit", "--world.pushes.probability", "2"], "probability=2.0"),
        (["train", "digit", "--world.pushes.fx-n", "10", "-10"], "fx_n=(10.0, -10.0)"),
        (["experiment", "push_recovery", "--robot", "digit", "--phases", "0"], "phases=0"),
        (["plot", "/nonexistent/run"], "nonexistent"),
        (["experiment", "acceptance", "--policy", "/nonexistent.json"], "does not exist"),
        (["experiment", "rabbit_slopes", "--train.lr", "0"], "lr"),
        (["experiment", "nope"], "nope"),
        (["experiment", "digit_slopes", "--train.noise", "-2"], "noise"),
        (["experiment", "push_recovery", "--robot", "atlas"], "atlas"),
        (["experiment", "slope_sweep", "--robot", "atlas"], "atlas"),
        (["experiment", "behaviours", "--robot", "atlas"], "atlas"),
        (["experiment", "report", "--bogus", "1"], "bogus"),
    ],
)
def test_every_cli_rejects_bad_input_in_one_line(args, needle):
    r = lmpc(*args)
    assert r.returncode == 2, (args, r.stdout[-500:], r.stderr[-1500:])
    lines = [ln for ln in r.stderr.strip().splitlines() if ln.strip() and "warp" not in ln]
    assert len(lines) == 1, r.stderr
    assert needle in lines[0]


def test_policy_files_of_the_wrong_version_or_shape(tmp_path, seed_file):
    doc = json.loads(open(seed_file).read())
    v99 = dict(doc, format_version=99)  # a version no reader knows
    (tmp_path / "v99.json").write_text(json.dumps(v99))
    shape = json.loads(json.dumps(doc))
    shape["policy"]["M"] = [[0.0] * 8] * 10
    (tmp_path / "shape.json").write_text(json.dumps(shape))
    for name, needle in (("v99.json", "format_version"), ("shape.json", "shape")):
        for cmd in (
            ["evaluate", str(tmp_path / name), "--track", "0:2", "--seconds", "1"],
            ["export", str(tmp_path / name), "--format", "c", "--out", str(tmp_path / "c")],
        ):
            r = lmpc(*cmd)
            assert r.returncode == 2 and needle in r.stderr, (cmd, r.stderr[-800:])
    (tmp_path / "unreadable.json").write_bytes(b"\xff\xfe\x00garbage")
    r = lmpc("evaluate", str(tmp_path / "unreadable.json"), "--track", "0:2", "--seconds", "1")
    assert r.returncode == 2 and "Traceback" not in r.stderr


@pytest.mark.parametrize("track", [["--track", "-10:10"], ["--track=-10:10"]])
def test_evaluate_takes_a_track_that_starts_with_a_minus(seed_file, track):
    r = lmpc("evaluate", seed_file, *track, "--seconds=1", "--seed", "0", "--json")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout.strip().splitlines()[-1])
    assert out["time_s"] == pytest.approx(1.0) and out["robot"] == "rabbit"


@pytest.mark.parametrize("name", [*cli.COMMANDS, "--help"])
def test_every_command_has_help(capsys, name):
    assert cli.main([name, "--help"] if name != "--help" else ["-h"]) == 0
    text = capsys.readouterr().out
    if name == "--help":
        for other in cli.COMMANDS:
            assert f"\n  lmpc {other} " in text
        assert "lmpc evaluate POLICY --seconds FLOAT [options]" in text
    else:
        assert text.startswith(f"usage: lmpc {name}") and "-h, --help" in text


def test_train_help_lists_the_train_config_with_the_robots_defaults(capsys):
    assert cli.main(["train", "--help"]) == 0
    text = capsys.readouterr().out
    assert "usage: lmpc train ROBOT [options]" in text and "rabbit, digit" in text
    for flag in ("--ars.n-directions INT", "--run-dir STR", "--world.pushes.fx-n FLOAT FLOAT"):
        assert flag in text
    assert "--ars.mirror-symmetric, --ars.no-mirror-symmetric" in text
    assert "--resume, --no-resume" in text and "--progress, --no-progress" in text
    assert cli.main(["train", "digit", "--iterations", "2", "-h"]) == 0
    text = capsys.readouterr().out
    assert "--ars.n-directions INT" in text and "(default: 8)" in text  # digit's recipe
    assert "(default: runs/digit)" in text


def test_train_flags_parse_into_the_robots_recipe(capsys):
    from lmpc_jax.experiments import defaults

    cmd, default = cli.command("train")
    argv = ["digit", "--ars.n-directions", "4", "--world.pushes.probability", "0.8"]
    argv += ["--tracks.start-range-m", "-0.5", "0.7", "--ars.mirror-symmetric", "--no-progress"]
    argv += ["--export", "None", "--run-dir=runs/x", "--tracks.slopes-deg", "7", "9"]
    cfg = cmd.parse(argv, default)
    recipe = defaults.train_config("digit")
    assert cfg.robot == "digit" and cfg.ars.n_directions == 4 and cfg.ars.mirror_symmetric
    assert cfg.world.pushes.probability == 0.8 and cfg.tracks.start_range_m == (-0.5, 0.7)
    assert cfg.tracks.slopes_deg == (7.0, 9.0) and cfg.run_dir == "runs/x"
    assert cfg.export is None and cfg.progress is False
    assert cfg.ars.episode_seconds == recipe.ars.episode_seconds  # unset: digit's recipe
    assert cfg.warmup_rollouts == recipe.warmup_rollouts and cfg.iterations == recipe.iterations
    # slopes are magnitudes (each walked both ways): a negative one is refused in one line
    with pytest.raises(SystemExit) as e:
        cmd.parse(["digit", "--tracks.slopes-deg", "-7", "9"], default)
    err = capsys.readouterr().err
    assert e.value.code == 2 and err.count("\n") == 1 and "training slope -7.0 deg" in err


@pytest.mark.parametrize(
    "args, needle",
    [
        (
            ["evaluate", "P", "--track", "0:1", "--seconds", "abc"],
            "--seconds 'abc' is not a number",
        ),
        (["evaluate", "P", "--track", "0:1", "--seconds", "1", "--seed", "-1"], "--seed -1"),
        (["evaluate", "P", "--trak", "0:1", "--seconds", "1"], "did you mean --track?"),
        (["evaluate", "--track", "0:1", "--seconds", "1"], "missing POLICY"),
        (["evaluate", "P", "--seconds", "1"], "missing required option --track"),
        (["evaluate", "P", "--track", "0:1", "--seconds", "1", "--json=perhaps"], "perhaps"),
        (["render", "P", "--track", "0:1", "--out", "w.gif", "--width", "wide"], "wide"),
        (["export"], "missing RUN_DIR"),
        (["plot", "a", "b"], "unexpected argument 'b'"),
        (["train"], "missing ROBOT"),
        (["train", "rabbit", "--tracks.start-range-m", "1"], "takes 2 values"),
        (["train", "rabbit", "--resume", "yes"], "--resume takes no value"),
        (["train", "rabbit", "--resume=maybe"], "is not a boolean"),
        (["train", "rabbit", "--ars.n-direction", "8"], "did you mean --ars.n-directions?"),
        (["experiment"], "missing NAME"),
        (["evalute"], "did you mean 'evaluate'?"),
        # found by the CLI audit: each was a traceback-free exit 0, exit 1 or a vague line
        (
            ["render", "P", "--track", "0:1", "--out", "w.gif", "--width", "2147483648"],
            "2147483648",
        ),
        (["train", "rabbit", "--run-dir", ""], "--run-dir is empty"),
        (["train", "rabbit", "--ars.episode-seconds", "0.001"], "episode_seconds=0.001 is shorter"),
        (
            ["train", "rabbit", "--ars.episode-seconds", "1", "--world.pushes.probability", "0.5"],
            "world.pushes.start_s=(1.0, 5.0) starts at or after the episodes' end",
        ),
        (
            ["evaluate", "P", "--tracks", "random:9:0.5:1e300:rough=1", "--seconds", "1"]
            + ["--episodes", "1"],
            "'random:9:0.5:1e300:rough=1': SEG_MAX_M 1e300 is not allowed; use 0.01 <= SEG_MIN_M",
        ),
        (["experiment", "acceptance", "--min-distance", "nan"], "--min-distance nan"),
        (["experiment", "behaviours", "--noise-seeds", "-1", "--no-ship"], "--noise-seeds -1"),
        (["experiment", "robustness", "--grid", "latency_s=0,,0.02", "--dry-run"], "0,,0.02"),
        (["experiment", "present", "--results", "/nonexistent/results"], "does not exist"),
    ],
)
def test_bad_command_lines_exit_2_with_one_line(capsys, seed_file, args, needle):
    args = [seed_file if a == "P" else a for a in args]
    assert cli.main(args) == 2
    captured = capsys.readouterr()
    assert captured.err.count("\n") == 1 and needle in captured.err, captured.err
    assert "Traceback" not in captured.err


def test_a_file_where_a_folder_is_expected_is_named_in_one_line(capsys, tmp_path, seed_file):
    """A file given as a run folder, or as an experiment's --out-dir, is refused as a file
    (not 'does not exist', not a raw [Errno 17]) before anything is written."""
    afile = tmp_path / "afile"
    afile.write_text("")
    for args, needle in (
        (["export", str(afile)], "is a file, not a folder"),
        (["plot", str(afile)], "is a file, not a folder"),
        (["experiment", "behaviours", "--out-dir", str(afile)], "--out-dir"),
        (["experiment", "report", "--out-dir", str(afile)], "--out-dir"),
    ):
        assert cli.main(args) == 2, args
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and needle in err and str(afile) in err, err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["afile"]


def test_evaluate_notes_that_a_planar_robot_ignores_cross_slopes(capsys):
    """Rabbit moves in the x-z plane: a track's cross-slopes get one note on stderr (the
    walk runs, JSON on stdout); Digit, which they act on, and tracks without them: none."""
    from lmpc_jax import terrain
    from lmpc_jax.policy_file import load_policy, robot_of

    rabbit = robot_of(load_policy("rabbit_nominal"))
    digit = robot_of(load_policy("digit_nominal"))
    rolled = terrain.parse_track("0:1,0:2:10,3:2:-4")
    note = cli.rolls_ignored(rabbit, rolled)
    assert note is not None and "planar" in note and "10 deg" in note and "\n" not in note
    assert cli.rolls_ignored(digit, rolled) is None
    assert cli.rolls_ignored(rabbit, terrain.parse_track("0:1,10:2")) is None
    args = ["evaluate", "rabbit_nominal", "--track", "0:1,0:2:10", "--seconds", "0.05", "--json"]
    assert cli.main(args) == 0
    out = capsys.readouterr()
    assert json.loads(out.out)["robot"] == "rabbit" and out.err.count("is planar") == 1


def test_evaluate_notes_a_level_start_calibration_on_ground_that_is_not_level(capsys):
    """A policy that calibrates on a level start (digit_slopes, rabbit_slopes) started on a
    slope, a cross-slope or a stair edge gets one note on stderr (its JSON on stdout is
    untouched); on level ground, or with a policy that does not calibrate, nothing."""
    from lmpc_jax import terrain
    from lmpc_jax.policy_file import load_policy, robot_of

    digit = robot_of(load_policy("digit_slopes"))
    nominal = robot_of(load_policy("rabbit_nominal"))
    for spec, x in [
        ("10:20", 0.0),
        ("0:1,5:10", 3.0),
        ("0:2:5", 0.0),
        ("0:1,stairs:3:0.04:0.3", 1.05),
    ]:
        note = cli.start_not_level(digit, terrain.parse_track(spec).starting_at(x))
        assert note is not None and "level_start" in note and "\n" not in note, spec
        assert cli.start_not_level(nominal, terrain.parse_track(spec).starting_at(x)) is None
    for spec, x in [("0:1", 0.0), ("0:1,10:10", -0.4), ("0:1,stairs:3:0.04:0.3", 0.5)]:
        assert cli.start_not_level(digit, terrain.parse_track(spec).starting_at(x)) is None, spec
    # one plane steeper than digit_slopes's slope_start (6 deg) + 1 deg: calibrated as a
    # slope, no note; rabbit_slopes (no slope_start) still gets it there
    rabbit = robot_of(load_policy("rabbit_slopes"))
    for spec, x in [("0:1,10:10", 3.0), ("-8:20", 5.0), ("0:20:-8", 5.0)]:
        assert cli.start_not_level(digit, terrain.parse_track(spec).starting_at(x)) is None, spec
        assert cli.start_not_level(rabbit, terrain.parse_track(spec).starting_at(x)) is not None
    assert cli.start_not_level(digit, terrain.parse_track("6.5:20").starting_at(5.0)) is not None
    args = ["evaluate", "rabbit_slopes", "--track", "0:1,10:10", "--start-x", "3"]
    assert cli.main([*args, "--seconds", "0.05", "--json"]) == 0
    out = capsys.readouterr()
    assert json.loads(out.out)["robot"] == "rabbit"
    assert out.err.count("note: this policy calibrates") == 1


# ---- a Ctrl-C while lmpc starts -----------------------------------------------------------

# `lmpc` (lmpc_jax.entry, the console script) whose import of lmpc_jax.cli hangs in
# lmpc_jax.commands (as jax and mujoco take their time): argv[1] is touched once the import
# is under way, the rest is lmpc's command line
_SLOW_START = r"""
import importlib.abc, sys, time
ready = sys.argv.pop(1)

class Slow(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name == "lmpc_jax.commands":
            open(ready, "w").close()
            time.sleep(2)
        return None

sys.meta_path.insert(0, Slow())
from lmpc_jax import entry
sys.exit(entry.main())
"""


@pytest.mark.parametrize(
    "argv, line", [(["train", "rabbit"], "lmpc train"), (["--help"], "lmpc"), ([], "lmpc")]
)
def test_a_ctrl_c_while_lmpc_starts_is_one_line_exit_130(tmp_path, argv, line):
    """A Ctrl-C while `lmpc` imports lmpc_jax.cli printed a KeyboardInterrupt traceback:
    now one line naming the command (as a command's own interrupt does), exit 130, once
    the import is done (`safeio.interrupts_after_imports`)."""

    ready = tmp_path / "ready"
    rc, out, err = _ctrl_c_when_ready([sys.executable, "-c", _SLOW_START, str(ready), *argv], ready)
    assert (rc, err, out) == (130, f"{line}: interrupted\n", "")


def _ctrl_c_when_ready(cmd, ready):
    """Run cmd, send it SIGINT once it has made the file `ready`: (exit code, out, err)."""
    import signal
    import time

    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 60
        while not ready.exists():
            assert p.poll() is None and time.monotonic() < deadline, p.communicate()[1][-3000:]
            time.sleep(0.02)
        p.send_signal(signal.SIGINT)
        out, err = p.communicate(timeout=60)
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
    return p.returncode, out, err


def test_the_lmpc_program_is_the_light_entry_module():
    """pyproject's `lmpc` script is lmpc_jax.entry:main, which imports nothing of the
    package before its guard (so a Ctrl-C in the imports meets it) and names the same
    commands as lmpc_jax.cli."""
    import os

    import tomllib

    from lmpc_jax import entry

    root = os.path.join(os.path.dirname(__file__), "..")
    with open(os.path.join(root, "pyproject.toml"), "rb") as f:
        scripts = tomllib.load(f)["project"]["scripts"]
    assert scripts == {"lmpc": "lmpc_jax.entry:main"}
    assert tuple(cli.COMMANDS) == entry.COMMAND_NAMES
    code = "import sys, lmpc_jax.entry; print(*sorted(m for m in sys.modules if 'lmpc_jax.' in m))"
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert r.stdout.split() == ["lmpc_jax.entry"], r.stderr[-2000:]


def _ctrl_c_in_an_extensions_start(cfg=None):
    """What a Ctrl-C landing while MuJoCo's C++ extension initialises raises (pybind11)."""
    try:
        raise KeyboardInterrupt
    except KeyboardInterrupt as e:
        raise ImportError("initialization failed") from e


def test_an_error_a_ctrl_c_caused_ends_as_interrupted(monkeypatch, capsys):
    """`lmpc evaluate` stopped by a Ctrl-C while mujoco was first imported ended as
    'internal error (ImportError: initialization failed)', exit 1 (4 of 30 tries): an
    error caused by a KeyboardInterrupt is an interrupt (one line, 130), in lmpc and in
    the experiments' mains; an ImportError of its own stays an error."""
    from lmpc_jax import config_cli, safeio
    from lmpc_jax.commands import Plot

    monkeypatch.setitem(cli.COMMANDS, "plot", (Plot, _ctrl_c_in_an_extensions_start))
    assert cli.main(["plot", "somewhere"]) == 130
    assert capsys.readouterr().err == "lmpc plot: interrupted\n"
    with pytest.raises(SystemExit) as e:
        config_cli.run_main(Plot, _ctrl_c_in_an_extensions_start, ["somewhere"], prog="p")
    assert e.value.code == 130 and capsys.readouterr().err == "p: interrupted\n"
    try:
        _ctrl_c_in_an_extensions_start()
    except ImportError as err:
        assert safeio.from_interrupt(err) and safeio.exit_code(err) == 130
    assert not safeio.from_interrupt(ImportError("no module named x"))

    def broken(cfg):
        raise ImportError("libGL.so.1: cannot open shared object file")

    monkeypatch.setitem(cli.COMMANDS, "plot", (Plot, broken))
    assert cli.main(["plot", "somewhere"]) == 1
    assert "internal error (ImportError: libGL" in capsys.readouterr().err


# a module that imports an optional part under `except BaseException`, as trimesh (which
# MuJoCo's MJX imports) does; the part's import is slow and touches argv[1]
_SWALLOWING_IMPORT = r"""
import sys, time
sys.path.insert(0, sys.argv[2])
from lmpc_jax import safeio

safeio.interrupts_after_imports()
try:
    import swallows
    print("imported", flush=True)
    time.sleep(10)
    print("the Ctrl-C was lost", file=sys.stderr)
except KeyboardInterrupt:
    print("interrupted", file=sys.stderr)
    sys.exit(130)
"""


def test_a_ctrl_c_in_an_import_that_swallows_it_is_raised_after_the_import(tmp_path):
    """trimesh imports its optional dependencies under `except BaseException`: a Ctrl-C
    landing there was swallowed and lmpc train went on (1 of 12 SIGINTs 1-9 s into
    lmpc train --backend mjx). lmpc's SIGINT handler keeps it until the import is done."""

    swallows = "try:\n    import slow\nexcept BaseException:\n    pass\n"
    (tmp_path / "swallows.py").write_text(swallows)
    ready = tmp_path / "ready"
    (tmp_path / "slow.py").write_text(
        f"import time\nopen({str(ready)!r}, 'w').close()\ntime.sleep(2)\n"
    )
    cmd = [sys.executable, "-c", _SWALLOWING_IMPORT, str(ready), str(tmp_path)]
    rc, out, err = _ctrl_c_when_ready(cmd, ready)
    assert (rc, err) == (130, "interrupted\n") and out in ("imported\n", "")
