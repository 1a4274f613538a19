"""Files the commands write: their mode (a plain open()'s, not mkstemp's 0o600), refused
--out paths (one line naming the path, exit 2, nothing created), write errors naming the
user's path (never a temporary file) and videos that appear only when complete."""

import errno
import json
import os
import subprocess
import sys

import numpy as np
import pytest

from lmpc_jax import cli, render, safeio, video
from lmpc_jax.policy_file import load_policy

POLICY = "rabbit_slopes"  # a shipped policy: `lmpc export NAME` loads it in well under 1 s
HAS_PROC = sys.platform.startswith("linux") and os.path.isdir("/proc/self")


@pytest.fixture
def umask022():
    old = os.umask(0o022)
    try:
        yield
    finally:
        os.umask(old)


@pytest.fixture
def scratch(tmp_path, monkeypatch):
    """An empty working folder: a relative --out never lands in the repository."""
    monkeypatch.chdir(tmp_path)
    return tmp_path


def mode(path) -> int:
    return os.stat(path).st_mode & 0o777


def tree(folder) -> list[str]:
    """Every path under `folder` (hidden files included), relative."""
    found = []
    for root, dirs, files in os.walk(folder):
        for n in dirs + files:
            found.append(os.path.relpath(os.path.join(root, n), folder))
    return sorted(found)


def run(capsys, *args):
    """(exit code, stdout, stderr lines) of `lmpc ARGS` in this process."""
    code = cli.main(list(args))
    out, err = capsys.readouterr()
    return code, out, [ln for ln in err.splitlines() if ln.strip()]


def fake_run(folder, n=3):
    os.makedirs(folder)
    keys = "reward_policy reward_mean reward_max distance_policy distance_mean"
    keys = (*keys.split(), "falls_policy", "falls_perturbed")
    rows = [{"iteration": i, "wall_s": 2.0 * i, **{k: 0.1 * i for k in keys}} for i in range(1, n)]
    with open(os.path.join(folder, "metrics.jsonl"), "w") as f:
        f.writelines(json.dumps(r) + "\n" for r in rows)
    return str(folder)


# ---------------------------------------------------------------------------------------
# modes
# ---------------------------------------------------------------------------------------


def test_atomic_write_gives_the_mode_of_open(tmp_path):
    old = os.umask(0o022)
    try:
        assert safeio.new_file_mode() == 0o644
        safeio.atomic_write(tmp_path / "a.txt", "x")
        assert mode(tmp_path / "a.txt") == 0o644
        os.umask(0o077)
        assert safeio.new_file_mode() == 0o600
        safeio.atomic_write(tmp_path / "b.txt", b"y")
        assert mode(tmp_path / "b.txt") == 0o600
        os.umask(0o002)
        safeio.atomic_write(tmp_path / "c.txt", "z")
        assert mode(tmp_path / "c.txt") == 0o664
        # a file that exists keeps its own mode, as open() keeps it
        os.chmod(tmp_path / "a.txt", 0o640)
        safeio.atomic_write(tmp_path / "a.txt", "new")
        assert mode(tmp_path / "a.txt") == 0o640
        assert (tmp_path / "a.txt").read_text() == "new"
    finally:
        os.umask(old)
    assert tree(tmp_path) == ["a.txt", "b.txt", "c.txt"]  # no temporary file left


def test_reading_the_umask_leaves_it(umask022):
    for _ in range(3):
        safeio.new_file_mode()
    assert os.umask(0o022) == 0o022


def test_export_json_and_c_are_0644(capsys, scratch, umask022):
    code, out, err = run(capsys, "export", POLICY, "--out", "p.json")
    assert code == 0, err
    assert mode("p.json") == mode("p.npz") == 0o644
    code, out, err = run(capsys, "export", POLICY, "--format", "c", "--out", "c_out/")
    assert code == 0, err  # for C, --out is a folder: a trailing '/' is fine, it is made
    assert tree("c_out") == ["lmpc_controller.c", "lmpc_controller.h"]
    assert all(mode(os.path.join("c_out", f)) == 0o644 for f in tree("c_out"))
    # the defaults: policies/<name>.json and policies/<name>_c, policies/ made
    assert run(capsys, "export", POLICY)[0] == 0
    assert run(capsys, "export", POLICY, "--format", "c")[0] == 0
    assert mode(f"policies/{POLICY}.json") == mode(f"policies/{POLICY}.npz") == 0o644
    assert mode(f"policies/{POLICY}_c/lmpc_controller.h") == 0o644


def test_run_folder_metrics_are_0644(tmp_path, umask022):
    from lmpc_jax.runlog import MetricsLog

    log = MetricsLog(str(tmp_path), None, log=lambda m: None)
    log.append({"iteration": 1, "wall_s": 0.5, "reward_policy": 1.0})
    written = [f for f in tree(tmp_path) if f.startswith("metrics")]
    assert written and all(mode(tmp_path / f) == 0o644 for f in written)
    assert not [f for f in tree(tmp_path) if f.endswith(".tmp")]


def test_plot_is_0644(capsys, scratch, umask022):
    pytest.importorskip("matplotlib")
    fake_run("run")
    code, out, err = run(capsys, "plot", "run")
    assert code == 0, err
    assert mode("run/curves.png") == 0o644
    assert open("run/curves.png", "rb").read(8) == b"\x89PNG\r\n\x1a\n"


# ---------------------------------------------------------------------------------------
# refused --out paths: exit 2, one line naming the path, nothing created
# ---------------------------------------------------------------------------------------

REFUSED_EXPORT = [
    ("", "--out is empty"),
    ("adir/", "'adir/' ends with '/'"),
    ("adir", "'adir' is a folder"),  # an existing folder: refused, the file path suggested
    ("afile/x.json", "'afile' is a file"),
    ("afile/sub/x.json", "'afile' is a file"),  # a folder to make under a file
]


@pytest.mark.parametrize("out, needle", REFUSED_EXPORT)
def test_export_refuses_out(capsys, scratch, out, needle):
    os.mkdir("adir")
    open("afile", "w").close()
    before = tree(".")
    code, _, err = run(capsys, "export", POLICY, "--out", out)
    assert code == 2
    assert len(err) == 1 and needle in err[0], err
    assert err[0].startswith("lmpc export: error: --out")
    assert tree(".") == before  # no file, no folder, no hidden .json


def test_export_refusal_suggests_the_file_name(capsys, scratch):
    os.mkdir("adir")
    _, _, err = run(capsys, "export", POLICY, "--out", "adir")
    assert f"adir/{POLICY}.json" in err[0]


def test_export_makes_the_missing_folders_of_out(capsys, scratch, umask022):
    """As `lmpc train --export` does: the parent folders of --out are made (mkdir -p)."""
    code, out, err = run(capsys, "export", POLICY, "--out", "new/deeper/p")
    assert code == 0 and err == [], err
    assert tree("new") == ["deeper", "deeper/p.json", "deeper/p.npz"]
    assert load_policy("new/deeper/p.json").name == POLICY
    assert mode("new/deeper") == 0o755 and mode("new/deeper/p.json") == 0o644
    code, out, err = run(capsys, "export", POLICY, "--format", "c", "--out", "c/new/gen")
    assert code == 0 and err == [], err
    assert tree("c") == ["new", "new/gen", "new/gen/lmpc_controller.c", "new/gen/lmpc_controller.h"]


@pytest.mark.skipif(not HAS_PROC, reason="needs Linux's /proc (a folder that takes no files)")
@pytest.mark.parametrize("fmt", ["json", "c"])
def test_export_refuses_missing_folders_in_an_unwritable_place(capsys, scratch, fmt):
    out = "/proc/no/such/p.json" if fmt == "json" else "/proc/no/such/c"
    code, _, err = run(capsys, "export", POLICY, "--format", fmt, "--out", out)
    assert code == 2
    assert len(err) == 1 and err[0].startswith(f"lmpc export: error: --out {out!r}"), err
    assert "cannot write" in err[0] and not os.path.exists("/proc/no")


def _pair(path):
    return {p: open(p, "rb").read() for p in (path, path[:-5] + ".npz") if os.path.exists(p)}


@pytest.mark.parametrize("out", ["p.json", "p", "sub/../p.json", "link.json", "linked"])
def test_export_refuses_to_write_over_the_policy_it_exports(capsys, scratch, out):
    assert run(capsys, "export", POLICY, "--out", "p.json")[0] == 0
    os.mkdir("sub")
    os.symlink("p.json", "link.json")  # the same file under another name
    os.symlink("p.npz", "linked.npz")  # --out linked: its .npz twin is p's
    before, files = _pair("p.json"), tree(".")
    code, out_, err = run(capsys, "export", "p.json", "--out", out)
    assert code == 2 and out_ == ""
    assert len(err) == 1 and err[0].startswith(f"lmpc export: error: --out {out!r} would "), err
    assert "of 'p.json' being exported; give another --out (e.g. " in err[0], err
    assert _pair("p.json") == before and tree(".") == files  # untouched, nothing new
    # the default --out, policies/<name>.json, of the file policies/<name>.json itself
    assert run(capsys, "export", "p.json", "--out", "policies/mine")[0] == 0
    code, _, err = run(capsys, "export", "policies/mine.json", "--name", "mine")
    assert code == 2 and len(err) == 1
    assert err[0].startswith("lmpc export: error: default --out 'policies/mine.json' would ")
    # another file, and the C of the policy beside it, are fine
    assert run(capsys, "export", "p.json", "--out", "p2.json")[0] == 0
    assert run(capsys, "export", "p.json", "--format", "c", "--out", ".")[0] == 0


def test_export_refuses_to_rewrite_a_shipped_policy_in_place(capsys, scratch, monkeypatch):
    from lmpc_jax import policy_file

    # a copy of the installed policies/ (a failing test must not rewrite the real one)
    real = policy_file.resolve_policy_path(POLICY)
    os.makedirs("pkg/policies")
    shipped = os.path.abspath(f"pkg/policies/{POLICY}.json")
    with open(real, "rb") as f, open(shipped, "wb") as g:
        g.write(f.read())
    monkeypatch.setattr(policy_file, "shipped_policies", lambda: {POLICY: shipped})
    before = _pair(shipped)
    for source in (shipped, POLICY):
        code, _, err = run(capsys, "export", source, "--format", "json", "--out", shipped)
        assert code == 2 and len(err) == 1, err
        assert f"would overwrite {shipped!r}, the policy file of {source!r}" in err[0], err
    os.chdir(os.path.dirname(os.path.dirname(shipped)))  # the default --out there: itself
    code, _, err = run(capsys, "export", POLICY)
    assert code == 2 and len(err) == 1 and "default --out" in err[0], err
    assert _pair(shipped) == before


@pytest.mark.parametrize(
    "out, needle",
    [
        ("", "--out is empty"),
        ("afile", "'afile' is a file"),
        ("afile/c", "'afile' is a file, not a folder"),
    ],
)
def test_export_c_refuses_out(capsys, scratch, out, needle):
    open("afile", "w").close()
    before = tree(".")
    code, _, err = run(capsys, "export", POLICY, "--format", "c", "--out", out)
    assert code == 2
    assert len(err) == 1 and needle in err[0], err
    assert tree(".") == before


@pytest.mark.parametrize(
    "out, needle",
    [
        ("o.jpg", "must end with .png, not .jpg"),
        ("o", "must end with .png"),
        ("", "--out is empty"),
        ("adir", "'adir' is a folder"),
        ("adir/", "ends with '/'"),
        ("missing/o.png", "'missing' does not exist"),
    ],
)
def test_plot_refuses_out(capsys, scratch, out, needle):
    fake_run("run")
    os.mkdir("adir")
    before = tree(".")
    code, _, err = run(capsys, "plot", "run", "--out", out)
    assert code == 2
    assert len(err) == 1 and needle in err[0], err
    assert tree(".") == before


# ---------------------------------------------------------------------------------------
# write errors name the option and the user's path, not a temporary file
# ---------------------------------------------------------------------------------------


@pytest.mark.skipif(not HAS_PROC, reason="needs Linux's /proc (a folder that takes no files)")
@pytest.mark.parametrize(
    "args",
    [
        ("export", POLICY, "--out", "/proc/x"),
        ("export", POLICY, "--format", "c", "--out", "/proc/x_c"),
        ("plot", "RUN", "--out", "/proc/x.png"),
    ],
)
def test_write_errors_name_the_users_path(capsys, scratch, args):
    if "plot" in args:
        pytest.importorskip("matplotlib")
        fake_run("run")
    args = ["run" if a == "RUN" else a for a in args]
    code, _, err = run(capsys, *args)
    out = args[-1]
    assert code == 2
    assert len(err) == 1 and f"--out {out!r}" in err[0], err
    assert ".tmp" not in err[0] and "Errno" not in err[0]
    if os.geteuid() == 0:  # root may write /proc's folder: the write itself fails
        assert "cannot write there (No such file or directory)" in err[0]


def test_write_error_keeps_the_cause_for_the_exit_code(tmp_path):
    full = OSError(errno.ENOSPC, "No space left on device", "/x/.p.json.abc.tmp")
    e = safeio.write_error(full, "--out", "p")
    assert str(e) == "--out 'p': cannot write there (No space left on device)"
    assert safeio.exit_code(e) == safeio.EXIT_ENVIRONMENT  # a full disk: exit 3, not 2
    gone = FileNotFoundError(errno.ENOENT, "No such file or directory", "/t.tmp")
    e = safeio.write_error(gone, "--o", "q")
    assert safeio.exit_code(e) == safeio.EXIT_BAD_INPUT and "'q'" in safeio.one_line(e)
    # without an option: the same kind of error, about the final path
    denied = PermissionError(errno.EACCES, "Permission denied", "/d/.f.x.tmp")
    e = safeio.write_error(denied, None, "/d/f")
    assert isinstance(e, PermissionError) and e.filename == "/d/f"
    assert safeio.one_line(e) == "cannot write /d/f: permission denied"


def test_atomic_write_error_names_the_final_file(tmp_path):
    (tmp_path / "f.txt").mkdir()
    with pytest.raises(IsADirectoryError) as e:
        safeio.atomic_write(tmp_path / "f.txt", "x")
    assert e.value.filename == str(tmp_path / "f.txt") and e.value.filename2 is None
    with pytest.raises(safeio.WriteError, match=r"^--out '.*f\.txt': cannot write there"):
        safeio.atomic_write(tmp_path / "f.txt", "x", what="--out")
    assert tree(tmp_path) == ["f.txt"]


# ---------------------------------------------------------------------------------------
# render: --out checked before the episode; a video appears only when complete
# ---------------------------------------------------------------------------------------


@pytest.fixture
def no_episode(monkeypatch):
    """Fail the test if render gets as far as OpenGL or the simulation."""

    def never(*a, **k):
        raise AssertionError("the episode was simulated before --out was checked")

    monkeypatch.setattr(render, "record_episode", never)
    monkeypatch.setattr(render, "choose_gl_backend", never)


RENDER = ("render", POLICY, "--track", "0:2", "--seconds", "1")
RENDER_REFUSED = [
    ("d.gif", "'d.gif' is a folder"),
    ("d.gif/", "ends with '/'"),
    ("", "--out is empty"),
    ("missing/w.gif", "'missing' does not exist"),
    ("w.avi", "must end with .mp4 or .gif"),
]
if HAS_PROC:
    RENDER_REFUSED.append(("/proc/x.gif", "--out '/proc/x.gif'"))


@pytest.mark.parametrize("out, needle", RENDER_REFUSED)
def test_render_refuses_out_before_simulating(capsys, scratch, no_episode, out, needle):
    os.mkdir("d.gif")
    before = tree(".")
    code, _, err = run(capsys, *RENDER, "--out", out)
    assert code == 2
    assert len(err) == 1 and needle in err[0], err
    assert ".tmp" not in err[0] and "Errno" not in err[0]
    assert tree(".") == before


def frames(n, stop_after=None, log=None, size=(24, 32)):
    """n gray frames; KeyboardInterrupt after `stop_after` of them (as Ctrl-C would)."""
    try:
        for i in range(n):
            if stop_after is not None and i == stop_after:
                raise KeyboardInterrupt
            yield np.full((*size, 3), 10 * i, np.uint8)
    finally:
        if log is not None:
            log.append("closed")


EXTENSIONS = [".gif"]
if video.find_ffmpeg() is not None:
    EXTENSIONS.append(".mp4")


@pytest.mark.parametrize("ext", EXTENSIONS)
def test_interrupted_video_leaves_no_partial_file(tmp_path, ext):
    pytest.importorskip("PIL")
    out = tmp_path / f"walk{ext}"
    log = []
    with pytest.raises(KeyboardInterrupt):
        video.write_video(str(out), frames(10, stop_after=4, log=log), 32, 24, 10)
    assert tree(tmp_path) == []  # neither the final name nor a temporary file
    assert log == ["closed"]
    # an older video under the name stays as it was
    out.write_bytes(b"old video")
    with pytest.raises(KeyboardInterrupt):
        video.write_video(str(out), frames(10, stop_after=4), 32, 24, 10)
    assert tree(tmp_path) == [out.name] and out.read_bytes() == b"old video"


@pytest.mark.parametrize("ext", EXTENSIONS)
def test_video_is_complete_and_0644(tmp_path, umask022, ext):
    pytest.importorskip("PIL")
    out = tmp_path / f"walk{ext}"
    assert video.write_video(str(out), frames(5), 32, 24, 10) == 5
    assert tree(tmp_path) == [out.name] and mode(out) == 0o644
    head = out.read_bytes()[:12]
    if ext == ".gif":
        from PIL import Image

        assert head[:6] == b"GIF89a"
        with Image.open(out) as im:
            assert im.n_frames == 5 and im.size == (32, 24)
    else:
        assert head[4:8] == b"ftyp"


@pytest.mark.skipif(not HAS_PROC, reason="needs Linux's /proc (a folder that takes no files)")
def test_video_folder_is_tried_before_the_first_frame(tmp_path):
    log = []

    def lazy():
        log.append("asked")
        yield np.zeros((24, 32, 3), np.uint8)

    with pytest.raises(OSError) as e:
        video.write_video("/proc/x.gif", lazy(), 32, 24, 10)
    assert "--out '/proc/x.gif'" in str(e.value) and ".tmp" not in str(e.value)
    assert log == []  # the (long) episode would never have started


def test_a_failing_episode_leaves_no_file(tmp_path):
    def broken():
        yield np.zeros((24, 32, 3), np.uint8)
        raise RuntimeError("the simulation broke")

    with pytest.raises(RuntimeError, match="the simulation broke"):  # not masked by close
        video.write_video(str(tmp_path / "w.gif"), broken(), 32, 24, 10)
    assert tree(tmp_path) == []


def test_cli_subprocess_one_line_exit_2(tmp_path):
    """End to end: the real process, its exit code and its one line."""
    r = subprocess.run(
        [sys.executable, "-m", "lmpc_jax.cli", "export", POLICY, "--out", "sub/"],
        capture_output=True,
        text=True,
        timeout=60,
        cwd=tmp_path,
    )
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "'sub/' ends with '/'" in lines[0], r.stderr
    assert tree(tmp_path) == []
