"""Issue 16: no lost runs, no tracebacks, one exit-code scheme (each test reproduces one of
the issue's cases). Trainings here are tiny (2 directions, 0.4 s episodes)."""

import errno
import json
import os
import socket
import subprocess
import sys

import numpy as np
import pytest

from lmpc_jax import cli, policy, safeio
from lmpc_jax.policy_file import load_policy, save_policy
from lmpc_jax.robots import get_robot
from lmpc_jax.runlock import RunLock, RunLockedError

TINY = [
    "--checkpoint-every",
    "2",
    "--ars.n-directions",
    "2",
    "--ars.tracks-per-direction",
    "1",
    "--ars.episode-seconds",
    "0.4",
    "--warmup-rollouts",
    "2",
    "--no-progress",
]


def lmpc(*args, cwd=None, timeout=300, env=None):
    return subprocess.run(
        [sys.executable, "-m", "lmpc_jax.cli", *map(str, args)],
        capture_output=True,
        text=True,
        timeout=timeout,
        cwd=cwd,
        env=env,
    )


def train(run_dir, *extra, robot="rabbit"):
    return lmpc("train", robot, "--run-dir", run_dir, *TINY, *extra)


def one_line(r):
    lines = [ln for ln in r.stderr.strip().splitlines() if ln.strip() and "warp" not in ln]
    assert len(lines) == 1, r.stderr[-3000:]
    assert "Traceback" not in r.stderr
    return lines[0]


@pytest.fixture(scope="module")
def seed_file(tmp_path_factory):
    robot = get_robot("rabbit")
    path, _ = save_policy(
        tmp_path_factory.mktemp("p") / "seed.json", robot, policy.seed_params(robot)
    )
    return path


# ---- items 1-3: no lost runs --------------------------------------------------------------


def _refused(capsys, *argv):
    """cli.main in this process (a refusal needs no training): (exit code, its one line)."""
    code = cli.main(["train", *map(str, argv)])
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    return code, err


def test_refused_trainings_do_not_touch_the_run(tmp_path, capsys):
    run = tmp_path / "R"
    r = train(run, "--iterations", "2")
    assert r.returncode == 0, r.stderr[-2000:]
    # the closing summary: seed vs final, where the curves and the policy are
    assert "seed (iteration 1)" in r.stdout and "final (iteration 2)" in r.stdout
    assert "metrics.csv" in r.stdout and "policy exported to" in r.stdout
    before = {p: (run / p).read_bytes() for p in ("config.json", "metrics.jsonl")}
    base = ["--run-dir", run, *TINY, "--iterations", "3"]
    code, err = _refused(capsys, "rabbit", *base, "--seed", "99", "--lr", "0.5")
    assert code == 2 and "--resume" in err
    code, err = _refused(capsys, "digit", *base, "--resume")
    assert code == 2 and "rabbit run" in err and "digit" in err
    code, err = _refused(capsys, "rabbit", *base, "--resume", "--ars.optimizer", "adam")
    assert code == 2 and "optimizer" in err
    for p, data in before.items():
        assert (run / p).read_bytes() == data, p
    assert not (run / ".lock").exists()
    # an export onto the run's own config.json ('.json' added) is refused, the run kept
    code = cli.main(["export", str(run), "--out", str(run / "config")])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1, err
    assert f"would overwrite {str(run / 'config.json')!r}, the run config of" in err, err
    assert (run / "config.json").read_bytes() == before["config.json"]
    assert cli.main(["export", str(run), "--out", str(tmp_path / "out.json")]) == 0


@pytest.mark.slow  # MJX compiles: 30-40 s (the default suite's budget)
def test_damaged_newest_checkpoint_is_set_aside_and_the_resume_is_bit_identical(tmp_path):
    run = tmp_path / "run"
    assert train(run, "--iterations", "4").returncode == 0
    unbroken = load_policy(run / "policy.json")
    with open(run / "checkpoints" / "4" / "default" / "_METADATA", "r+b") as f:
        f.truncate(10)  # the reproduction
    r = train(run, "--resume", "--iterations", "4")  # recomputes iterations 3 and 4
    assert r.returncode == 0, r.stderr[-2000:]
    assert "resumed" in r.stdout and "iteration 2" in r.stdout
    assert "set the damaged checkpoint step 4 aside" in r.stderr
    assert "already exists" not in r.stderr + r.stdout
    assert any(d.startswith("4.damaged-") for d in os.listdir(run / "checkpoints"))
    resumed = load_policy(run / "policy.json")
    for k in unbroken.params:
        np.testing.assert_array_equal(unbroken.params[k], resumed.params[k])
    rows = [json.loads(ln) for ln in (run / "metrics.jsonl").read_text().splitlines()]
    assert [row["iteration"] for row in rows] == [1, 2, 3, 4]


def test_a_second_writer_is_refused_naming_the_holder(tmp_path, capsys):
    run = tmp_path / "R"
    run.mkdir()
    holder = RunLock.acquire(str(run))  # this (live) process holds the run
    try:
        with pytest.raises(RunLockedError, match=f"pid {os.getpid()} on {socket.gethostname()}"):
            RunLock.acquire(str(run))
        code, err = _refused(capsys, "rabbit", "--run-dir", run, *TINY, "--iterations", "1")
        assert code == 2 and f"pid {os.getpid()}" in err and "since" in err
        assert not (run / "config.json").exists() and not (run / "metrics.jsonl").exists()
    finally:
        holder.release()
    assert not (run / ".lock").exists()


def test_a_stale_lock_of_a_dead_process_is_taken_over_with_a_warning(tmp_path):
    dead = subprocess.run(
        [sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True
    )
    pid = int(dead.stdout)
    (tmp_path / ".lock").write_text(
        json.dumps({"pid": pid, "host": socket.gethostname(), "started": "earlier"})
    )
    warnings = []
    lock = RunLock.acquire(str(tmp_path), warn=warnings.append)
    assert len(warnings) == 1 and f"pid {pid}" in warnings[0]
    assert json.loads((tmp_path / ".lock").read_text())["pid"] == os.getpid()
    lock.release()
    # a lock held from another host is never taken over
    (tmp_path / ".lock").write_text(json.dumps({"pid": pid, "host": "elsewhere", "started": "x"}))
    with pytest.raises(RunLockedError, match="elsewhere"):
        RunLock.acquire(str(tmp_path))


def test_sigterm_stops_lmpc_train_as_ctrl_c_does_and_the_run_resumes(tmp_path):
    """SIGTERM (what SLURM and other schedulers send before they kill a job) mid-run: one
    line, exit 130, the lock released, no partial checkpoint folder; `--resume` goes on
    from the newest checkpoint. It used to end the process on the spot (exit 143, the
    lock left, at times `<step>.orbax-checkpoint-tmp`)."""
    import signal
    import time

    run = tmp_path / "run"
    out, err = tmp_path / "out", tmp_path / "err"
    with open(out, "w") as fo, open(err, "w") as fe:  # files: no pipe to fill up and stall
        p = subprocess.Popen(
            [sys.executable, "-m", "lmpc_jax.cli", "train", "rabbit", "--run-dir", str(run),
             *TINY, "--iterations", "10000", "--validation-episodes", "0"],
            stdout=fo, stderr=fe, text=True,
        )  # fmt: skip
        try:
            deadline = time.monotonic() + 120
            while "iter 3:" not in out.read_text() and time.monotonic() < deadline:
                assert p.poll() is None, err.read_text()[-3000:]
                time.sleep(0.05)
            p.send_signal(signal.SIGTERM)
            rc = p.wait(timeout=60)
        finally:
            if p.poll() is None:
                p.kill()
    assert (rc, err.read_text()) == (130, "lmpc train: interrupted\n"), err.read_text()[-3000:]
    assert not (run / ".lock").exists()
    names = os.listdir(run / "checkpoints")
    assert names and all(n.isdigit() for n in names), names  # no tmp folder
    last = max(map(int, names))
    r = train(run, "--resume", "--iterations", last + 1, "--validation-episodes", "0")
    assert r.returncode == 0, r.stderr[-3000:]
    assert f"resumed {run} at iteration {last}" in r.stdout
    assert "taking over the lock" not in r.stdout + r.stderr


def test_metrics_and_config_are_written_atomically(tmp_path, monkeypatch):
    """An interrupted write leaves the old file and no temporary file."""
    target = tmp_path / "config.json"
    target.write_text("old")

    def boom(*a):
        raise KeyboardInterrupt

    monkeypatch.setattr(os, "replace", boom)
    with pytest.raises(KeyboardInterrupt):
        safeio.atomic_write(target, "new")
    monkeypatch.undo()
    assert target.read_text() == "old" and os.listdir(tmp_path) == ["config.json"]


# ---- items 4-5: names are not paths; bounded reads ----------------------------------------


@pytest.mark.parametrize("name", ["../../evil", "/tmp/lmpc_evil_abs"])
@pytest.mark.parametrize("fmt", ["c", "json"])
def test_the_policy_name_does_not_pick_the_output_path(tmp_path, seed_file, name, fmt):
    doc = json.loads(open(seed_file).read())
    doc["name"] = name
    work = tmp_path / "a" / "b"
    work.mkdir(parents=True)
    (work / "p.json").write_text(json.dumps(doc))
    r = lmpc("export", "p.json", "--format", fmt, cwd=work)
    assert r.returncode == 0, r.stderr
    written = sorted(
        os.path.relpath(os.path.join(d, f), tmp_path) for d, _, fs in os.walk(tmp_path) for f in fs
    )
    assert all(
        p.startswith(os.path.join("a", "b", "policies")) or p == "a/b/p.json" for p in written
    ), written
    assert not os.path.exists("/tmp/lmpc_evil_abs.json")
    assert not os.path.exists("/tmp/lmpc_evil_abs_c")


def test_a_policy_linked_to_dev_zero_is_refused_without_reading_it(tmp_path):
    os.symlink("/dev/zero", tmp_path / "zero.json")
    r = lmpc("evaluate", tmp_path / "zero.json", "--track", "0:2", "--seconds", "1", timeout=60)
    assert r.returncode == 2 and "not a regular file" in one_line(r)


# ---- items 6-7: one line instead of tracebacks; validation gaps ---------------------------


def test_run_folder_under_a_file_is_one_line(tmp_path, capsys):
    (tmp_path / "f").write_text("x")
    code, err = _refused(capsys, "rabbit", "--run-dir", tmp_path / "f" / "run", *TINY)
    assert code == 2 and "is a file" in err and str(tmp_path / "f") in err


def test_read_only_run_folder_is_one_line(tmp_path, monkeypatch, capsys):
    def read_only(path, *a, **k):
        raise OSError(errno.EROFS, "Read-only file system", str(path))

    monkeypatch.setattr(os, "makedirs", read_only)
    code = cli.main(["train", "rabbit", "--run-dir", str(tmp_path / "ro"), *TINY])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and "read-only" in err and "ro" in err


def test_full_disk_is_exit_3_naming_the_path(tmp_path, seed_file, monkeypatch, capsys):
    def full(fd):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(os, "fsync", full)
    code = cli.main(["export", seed_file, "--out", str(tmp_path / "x.json")])
    err = capsys.readouterr().err
    assert code == 3 and err.count("\n") == 1, err
    assert "no space left on device" in err.lower() and "x." in err and "--out" in err


@pytest.mark.parametrize(
    "doc_change, needle",
    [
        (lambda d: d.update(action=[]), "action"),
        (lambda d: d["policy"].update(M=[["1", "0", "0"]] * 3), "numbers only"),
        (lambda d: d.update(format_version=True), "format_version"),
        (lambda d: d["policy"]["M"][0].__setitem__(0, 1e300), "float32"),
        # bounds beyond the robot's action limits, a nominal outside its bounds
        (lambda d: d["action"].update(low=[-1e30] * 3, high=[1e30] * 3), "action limits"),
        (lambda d: d["action"].update(nominal=[100.0] * 3), "outside its bounds"),
    ],
)
def test_bad_policy_documents_are_one_line(tmp_path, seed_file, doc_change, needle):
    doc = json.loads(open(seed_file).read())
    doc_change(doc)
    (tmp_path / "p.json").write_text(json.dumps(doc))
    r = lmpc("evaluate", tmp_path / "p.json", "--track", "0:2", "--seconds", "1")
    assert r.returncode == 2 and needle in one_line(r)


def test_a_policy_nested_100000_deep_is_one_line(tmp_path):
    (tmp_path / "deep.json").write_text("[" * 100_000 + "]" * 100_000)
    r = lmpc("evaluate", tmp_path / "deep.json", "--track", "0:2", "--seconds", "1")
    assert r.returncode == 2 and "nested too deeply" in one_line(r)


def test_plot_without_matplotlib_is_exit_3(tmp_path, monkeypatch, capsys):
    (tmp_path / "metrics.jsonl").write_text(json.dumps({"iteration": 1, "wall_s": 1.0}) + "\n")
    monkeypatch.setitem(sys.modules, "matplotlib", None)  # import fails as if not installed
    code = cli.main(["plot", str(tmp_path)])
    err = capsys.readouterr().err
    assert code == 3 and err.count("\n") == 1 and "matplotlib" in err and "pip install" in err


@pytest.mark.parametrize(
    "args, needle",
    [
        (["--track", "０:２", "--seconds", "1"], "ASCII"),
        (["--track", "0:2", "--seconds", "2", "--push", "t=5,fx=10"], "never act"),
        # too short to cover the start of a physics step (every 2 ms): it would never act
        (["--track", "0:2", "--seconds", "1", "--push", "t=0.5005,fx=30,dur=1e-9"], "never act"),
        (["--track", "0:2", "--seconds", "1", "--push", "t=0.9995,fx=30"], "never act"),
        # Rabbit is planar: a sideways-only push never acts on it
        (["--track", "0:2", "--seconds", "1", "--push", "t=0.5,fy=30"], "planar"),
        (["--track", "0:2", "--seconds", "1e-9"], "control step"),
        (["--track", "0:2", "--seconds", "1", "--push", "t=０.５,fx=10"], "not a number"),
    ],
)
def test_evaluate_validation_gaps(capsys, seed_file, args, needle):
    assert cli.main(["evaluate", seed_file, *args]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and needle in err, err


def test_a_push_with_a_sideways_part_on_planar_rabbit_gets_a_note(capsys, seed_file):
    args = ["--track", "0:2", "--seconds", "0.6", "--push", "t=0.2,fx=5,fy=30", "--json"]
    assert cli.main(["evaluate", seed_file, *args]) == 0
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "planar" in err and "fy up to 30 N" in err, err
    assert cli.main(["evaluate", seed_file, "--track", "0:2", "--seconds", "0.6"]) == 0
    assert "planar" not in capsys.readouterr().err  # no push, no note


def test_train_seed_must_be_non_negative_naming_the_flag(capsys):
    from lmpc_jax.train import TrainConfig

    with pytest.raises(ValueError, match="--seed -1"):
        TrainConfig(seed=-1).validate()
    assert cli.main(["train", "rabbit", "--seed", "-1"]) == 2
    assert "--seed -1" in capsys.readouterr().err


def test_a_bad_export_path_is_refused_before_training(tmp_path, capsys):
    (tmp_path / "f").write_text("x")
    run = ["rabbit", "--run-dir", tmp_path / "run", *TINY, "--iterations", "1"]
    code, err = _refused(capsys, *run, "--export", tmp_path / "f" / "p.json")
    assert code == 2 and "--export" in err
    assert not (tmp_path / "run").exists()  # refused before anything was written
    (tmp_path / "d.json").mkdir()
    code, err = _refused(capsys, *run, "--export", tmp_path / "d.json")
    assert code == 2 and "folder" in err


@pytest.mark.skipif(not os.path.isdir("/proc/self"), reason="needs Linux's /proc")
def test_a_folder_that_takes_no_files_is_refused_before_the_work(tmp_path, capsys):
    """/proc is a folder whose permission bits let root write, but it takes no new files:
    train's --export and an experiment's --out are refused before training or walking,
    naming the option and the path, and an experiment's errors name `lmpc experiment`."""
    run = ["rabbit", "--run-dir", tmp_path / "run", *TINY, "--iterations", "1"]
    code, err = _refused(capsys, *run, "--export", "/proc/x.json")
    assert code == 2 and "--export '/proc/x.json': cannot write there" in err
    assert not (tmp_path / "run").exists()
    assert cli.main(["experiment", "slope_sweep", "--seconds", "1", "--out", "/proc/x"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("lmpc experiment slope_sweep: error: --out")
    assert "'/proc/x': cannot write there" in err


@pytest.mark.parametrize("name", ["", "../../evil", "_hidden", "x.", "a/b"])
def test_export_refuses_a_name_that_is_not_a_plain_file_name(tmp_path, capsys, name):
    code = cli.main(["export", "rabbit_slopes", "--name", name, "--out", str(tmp_path / "p")])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and f"--name {name!r} is not allowed" in err
    assert not list(tmp_path.iterdir())


def test_a_json_key_given_twice_is_refused(tmp_path, capsys, seed_file):
    """JSON parsers keep the later of two values of one key silently: a world spec (and
    any file the package reads) that gives one twice is refused in one line."""
    (tmp_path / "w.json").write_text('{"friction": [1, 2], "friction": [0.5, 0.6]}')
    args = ["evaluate", seed_file, "--track", "0:1", "--seconds", "1", "--episodes", "2"]
    assert cli.main([*args, "--randomize", str(tmp_path / "w.json")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "the key 'friction' twice" in err
    doc = json.loads(open(seed_file).read())
    text = json.dumps(doc)
    (tmp_path / "p.json").write_text(text[:-1] + ', "format_version": 1}')
    assert cli.main(["evaluate", str(tmp_path / "p.json"), "--track", "0:1", "--seconds", "1"]) == 2
    assert "twice" in capsys.readouterr().err


def test_a_resume_with_other_settings_says_which(tmp_path):
    """A resumed run computes with the settings it is given now: those that differ from
    its config.json (other than the iteration count and the like) are named in one
    warning; a plain resume says nothing of the kind."""
    run = tmp_path / "R"
    assert train(run, "--iterations", "2").returncode == 0
    plain = train(run, "--iterations", "3", "--resume")
    assert plain.returncode == 0 and "settings other than" not in plain.stderr
    r = train(run, "--iterations", "4", "--resume", "--lr", "0.01")
    assert r.returncode == 0, r.stderr[-2000:]
    warned = [ln for ln in r.stderr.splitlines() if "settings other than" in ln]
    assert len(warned) == 1 and "--lr 0.03 -> 0.01" in warned[0], r.stderr[-2000:]


# ---- item 8: one exit-code scheme ----------------------------------------------------------


def test_the_exit_code_scheme_is_documented_and_kept(capsys, monkeypatch):
    assert cli.main(["--help"]) == 0
    text = capsys.readouterr().out
    for code in ("  1 ", "  2 ", "  3 ", "  130 "):
        assert code in text
    readme = open(os.path.join(os.path.dirname(__file__), "..", "README.md")).read()
    assert "exit codes" in readme.lower() and "130" in readme

    def bug(cfg):
        raise TypeError("a bug")

    monkeypatch.setitem(cli.COMMANDS, "plot", (cli.Plot, bug))
    assert cli.main(["plot", "somewhere"]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "internal error" in err and "LMPC_DEBUG" in err

    def interrupted(cfg):
        raise KeyboardInterrupt

    monkeypatch.setitem(cli.COMMANDS, "plot", (cli.Plot, interrupted))
    assert cli.main(["plot", "somewhere"]) == 130


def test_an_experiment_that_trains_ends_interrupted_in_one_line(monkeypatch, capsys):
    """`python -m experiments.rabbit_slopes` and `lmpc experiment rabbit_slopes` stopped
    while they train (Ctrl-C, or SIGTERM as safeio.Terminated): one line, exit 130 (the
    module's main printed a KeyboardInterrupt traceback)."""
    import lmpc_jax.train
    from lmpc_jax.experiments import rabbit_slopes

    def stopped(cfg, log=print):
        raise safeio.Terminated("terminated (SIGTERM)")

    monkeypatch.setattr(lmpc_jax.train, "train", stopped)
    with pytest.raises(SystemExit) as e:
        rabbit_slopes.main([])
    assert e.value.code == 130
    assert capsys.readouterr().err == "python -m experiments.rabbit_slopes: interrupted\n"
    assert cli.main(["experiment", "rabbit_slopes"]) == 130
    assert capsys.readouterr().err == "lmpc experiment rabbit_slopes: interrupted\n"


def test_render_unavailable_is_exit_3(seed_file, monkeypatch, capsys):
    from lmpc_jax import render

    def no_gl(*a, **k):
        raise render.RenderUnavailableError("no headless OpenGL for MuJoCo: install EGL")

    monkeypatch.setattr(render, "render_video", no_gl)
    code = cli.main(["render", seed_file, "--track", "0:2", "--seconds", "1", "--out", "w.gif"])
    assert code == 3 and "OpenGL" in capsys.readouterr().err


def test_progress_goes_to_stderr(capsys, monkeypatch):
    from lmpc_jax.progress import progress

    progress("compiling the MJX episode (about 30 s)...")
    out = capsys.readouterr()
    assert out.out == "" and out.err == "compiling the MJX episode (about 30 s)...\n"
    monkeypatch.setenv("LMPC_QUIET", "1")
    progress("hidden")
    assert capsys.readouterr().err == ""


def test_a_failed_policy_write_leaves_the_old_pair_whole(tmp_path, monkeypatch):
    """save_policy writes the .json and its .npz in full before renaming either: a disk
    that fills while the second is written leaves the old pair as it was (not a new .npz
    beside an old .json) and no temporary file; into an empty folder, nothing."""
    rabbit, digit = get_robot("rabbit"), get_robot("digit")
    path = str(tmp_path / "p.json")
    save_policy(path, rabbit, policy.seed_params(rabbit))
    before = {n: (tmp_path / n).read_bytes() for n in ("p.json", "p.npz")}
    real_fsync = os.fsync
    calls = []

    def full_on_second(fd):
        calls.append(fd)
        if len(calls) == 2:
            raise OSError(errno.ENOSPC, "No space left on device")
        return real_fsync(fd)

    monkeypatch.setattr(os, "fsync", full_on_second)
    with pytest.raises(OSError, match="No space"):
        save_policy(path, digit, policy.seed_params(digit))
    assert sorted(os.listdir(tmp_path)) == ["p.json", "p.npz"]
    assert {n: (tmp_path / n).read_bytes() for n in before} == before
    assert load_policy(path).robot == "rabbit"
    empty = tmp_path / "empty"
    empty.mkdir()
    calls.clear()
    with pytest.raises(OSError, match="No space"):
        save_policy(str(empty / "q.json"), rabbit, policy.seed_params(rabbit))
    assert os.listdir(empty) == []


# ---- an interrupt ends the program at once: exit 130, not Python's shutdown ---------------

_INTERRUPTED_WITH_A_THREAD_AT_WORK = """
import atexit, sys, threading, time
from lmpc_jax import cli

def stopped(cfg):
    threading.Thread(target=time.sleep, args=(60,)).start()  # (as JAX's compile threads)
    print("partial output", end="")  # (buffered: flushed before the process ends)
    raise KeyboardInterrupt

atexit.register(lambda: print("python shutdown ran", file=sys.stderr))
if sys.argv[1] == "lmpc":
    cli.COMMANDS["plot"] = (cli.Plot, stopped)
    sys.argv = ["lmpc", "plot", "somewhere"]
    sys.exit(cli.main())
import lmpc_jax.train  # python -m experiments.rabbit_slopes: config_cli.run_main
from lmpc_jax.experiments import rabbit_slopes

lmpc_jax.train.train = lambda cfg, log=print: stopped(cfg)
sys.argv = ["rabbit_slopes"]
sys.exit(rabbit_slopes.main())
"""


@pytest.mark.parametrize(
    "program, line",
    [("lmpc", "lmpc plot"), ("experiment", "python -m experiments.rabbit_slopes")],
)
def test_an_interrupted_command_ends_the_process_without_pythons_shutdown(program, line):
    """`lmpc` (cli.main with the process's own command line) and `python -m
    experiments.NAME` (config_cli.run_main, likewise) end an interrupted command
    with its one line, the outputs flushed, then exit 130 at once (os._exit): Python's
    shutdown, which crashed (SIGSEGV, exit 139) after a Ctrl-C or SIGTERM landing while
    JAX compiled, never runs (no atexit handler; a thread still at work is not waited
    for: the 60 s sleep above would hold a normal exit)."""
    import time

    t0 = time.monotonic()
    r = subprocess.run(
        [sys.executable, "-c", _INTERRUPTED_WITH_A_THREAD_AT_WORK, program],
        capture_output=True, text=True, timeout=50,
    )  # fmt: skip
    assert (r.returncode, r.stderr, r.stdout) == (130, f"{line}: interrupted\n", "partial output")
    assert time.monotonic() - t0 < 30


@pytest.mark.slow  # MJX starts compiling after about 5 s; each case about 10 s
@pytest.mark.parametrize("sig", ["SIGINT", "SIGTERM"])
def test_an_interrupt_while_mjx_compiles_is_exit_130(tmp_path, sig):
    """Ctrl-C or SIGTERM while the MJX step compiles: one line, exit 130, the lock
    released, no checkpoint. The process used to crash in Python's shutdown after the
    line (exit 139, SIGSEGV: JAX's compile threads outlived it), in 5 of 20 tries."""
    import signal
    import time

    run = tmp_path / "run"
    out, err = tmp_path / "out", tmp_path / "err"
    with open(out, "w") as fo, open(err, "w") as fe:
        p = subprocess.Popen(
            [sys.executable, "-m", "lmpc_jax.cli", "train", "rabbit", "--backend", "mjx",
             "--run-dir", str(run), *TINY, "--iterations", "2", "--validation-episodes", "0"],
            stdout=fo, stderr=fe, text=True,
        )  # fmt: skip
        try:
            deadline = time.monotonic() + 120
            while "training rabbit" not in out.read_text() and time.monotonic() < deadline:
                assert p.poll() is None, err.read_text()[-3000:]
                time.sleep(0.05)
            time.sleep(1.0)  # (compiling: the first iteration takes far longer)
            assert "iter 1:" not in out.read_text()
            p.send_signal(getattr(signal, sig))
            rc = p.wait(timeout=120)
        finally:
            if p.poll() is None:
                p.kill()
    assert (rc, err.read_text()) == (130, "lmpc train: interrupted\n"), err.read_text()[-3000:]
    assert not (run / ".lock").exists()


def test_output_cut_by_a_closed_pipe_is_one_line_saying_so():
    """`lmpc evaluate ... --json | head -c 10`: the reader closes the pipe; the line said
    'writing ? failed: Broken pipe' (no path: it is the standard output)."""
    import errno

    from lmpc_jax import safeio

    e = BrokenPipeError(errno.EPIPE, "Broken pipe")
    assert safeio.one_line(e) == "the output was closed before it was all written (broken pipe)"
    named = BrokenPipeError(errno.EPIPE, "Broken pipe", "out.fifo")
    assert safeio.one_line(named) == "writing out.fifo failed: Broken pipe"
