"""Headless rendering of the CPU runtime's episode: frames, video files, CLI errors."""

import os
import subprocess
import sys

import numpy as np
import pytest

from lmpc_jax import deploy, policy, render, terrain
from lmpc_jax.policy_file import save_policy
from lmpc_jax.robots import get_robot
from lmpc_jax.world.pushes import Push

ROBOT = get_robot("rabbit")
TRACK = terrain.parse_track("0:0.5,10:2")
W, H = 160, 96


@pytest.fixture(scope="module")
def gl():
    try:
        return render.choose_gl_backend()
    except render.RenderUnavailableError as e:
        pytest.skip(str(e))


@pytest.fixture(scope="module")
def seed_file(tmp_path_factory):
    path, _ = save_policy(
        tmp_path_factory.mktemp("p") / "seed.json", ROBOT, policy.seed_params(ROBOT)
    )
    return path


@pytest.fixture(scope="module")
def episode(gl):
    model = render.render_model(ROBOT, TRACK, W, H)
    pushes = (Push(t=0.5, fx=40.0, dur=0.2),)
    ep = render.record_episode(ROBOT, policy.seed_params(ROBOT), TRACK, 1.2, pushes, 10, model)
    return model, pushes, ep


def test_episode_is_the_runtimes_episode(episode):
    """The visual track changes no physics: the sampled episode is Runner.run's."""
    _, pushes, ep = episode
    ref = deploy.Runner(ROBOT, policy.seed_params(ROBOT)).run(TRACK, 1.2, pushes=pushes)
    assert ep.result.distance_m == ref.distance_m
    np.testing.assert_allclose(ep.t, np.arange(len(ep.t)) / 10.0, atol=2e-3)
    assert len(ep.t) == 12  # t = 0, 0.1, ..., 1.1 s
    # the torso walks forward between samples
    assert ep.qpos[-1, 0] - ep.qpos[0, 0] > 0.3


def test_frames_show_the_robot_moving(episode):
    model, pushes, ep = episode
    fr = render.FrameRenderer(ROBOT, model, TRACK, pushes, W, H)
    try:
        frames = [fr.sample(ep, i) for i in (0, 3, 6)]
    finally:
        fr.close()
    for f in frames:
        assert f.shape == (H, W, 3) and f.dtype == np.uint8
        assert f.std() > 10  # not blank
        assert len(np.unique(f.reshape(-1, 3), axis=0)) > 50
    # the camera follows the torso, so the robot stays put while the legs and the
    # ground move: consecutive frames differ
    assert np.abs(frames[1].astype(int) - frames[0]).mean() > 1.0
    assert np.abs(frames[2].astype(int) - frames[1]).mean() > 1.0


def _red(frame):
    f = frame.astype(int)
    return int(np.sum((f[..., 0] > 150) & (f[..., 1] < 90) & (f[..., 2] < 90)))


def test_push_arrow_only_while_the_push_acts(episode):
    model, pushes, ep = episode
    fr = render.FrameRenderer(ROBOT, model, TRACK, pushes, W, H)
    try:
        i_push = int(np.argmin(np.abs(ep.t - 0.6)))
        i_free = int(np.argmin(np.abs(ep.t - 0.3)))
        pushed = fr.sample(ep, i_push)
        free = fr.sample(ep, i_free)
    finally:
        fr.close()
    assert _red(pushed) > 20 * max(1, _red(free))


def test_push_arrow_geometry():
    start, end = render.push_arrow((30.0, 0.0), [1.0, 0.0, 1.0])
    np.testing.assert_allclose(start, [1.0, 0.0, 1.0])
    np.testing.assert_allclose(end, [1.0 + 30 * render.PUSH_ARROW_M_PER_N, 0.0, 1.0])
    assert render.push_arrow((0.0, 0.0), [0, 0, 0]) is None
    s, e = render.push_arrow((0.0, -1e4), [0, 0, 0])
    assert np.linalg.norm(e - s) == pytest.approx(render.PUSH_ARROW_MAX)


def test_overlay_writes_in_the_corner():
    blank = np.full((H, W, 3), 128, np.uint8)
    out = render.overlay_text(blank, ["t = 1.00 s", "slope +10.0 deg"])
    changed = np.any(out != blank, axis=-1)
    assert changed[: H // 3, : W // 2].mean() > 0.3  # text box top-left
    assert not changed[H // 2 :, W // 2 :].any()  # nothing elsewhere


def test_no_backend_names_the_packages(monkeypatch):
    from lmpc_jax import glbackend

    monkeypatch.setattr(glbackend, "_chosen_backend", None)
    monkeypatch.delenv("MUJOCO_GL", raising=False)
    monkeypatch.setattr(glbackend, "_probe_backend", lambda name, timeout=60.0: False)
    with pytest.raises(render.RenderUnavailableError) as e:
        render.choose_gl_backend()
    msg = str(e.value)
    assert "libosmesa6" in msg and "libegl1" in msg and "\n" not in msg


def _lmpc(*args, env=None):
    return subprocess.run(
        [sys.executable, "-m", "lmpc_jax.cli", *args],
        capture_output=True,
        text=True,
        timeout=120,
        env=env,
    )


def test_cli_render_gif(gl, seed_file, tmp_path):
    from PIL import Image

    out = tmp_path / "walk.gif"
    r = _lmpc(
        "render", seed_file, "--track", "0:1,8:2", "--seconds", "0.8", "--push",
        "t=0.3,fx=20,dur=0.2", "--fps", "10", "--width", "96", "--height", "64",
        "--out", str(out),
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    with Image.open(out) as im:
        assert im.size == (96, 64)
        assert im.n_frames == 8  # t = 0, 0.1, ..., 0.7 s (states before each step)
        im.seek(0)
        first = np.asarray(im.convert("RGB"))
        im.seek(7)
        last = np.asarray(im.convert("RGB"))
    assert np.abs(first.astype(int) - last).mean() > 1.0


@pytest.mark.skipif(render.find_ffmpeg() is None, reason="no ffmpeg (pip install imageio-ffmpeg)")
def test_cli_render_mp4(gl, seed_file, tmp_path):
    out = tmp_path / "walk.mp4"
    r = _lmpc(
        "render", seed_file, "--track", "0:2", "--seconds", "0.6", "--fps", "10",
        "--width", "96", "--height", "64", "--out", str(out),
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    head = out.read_bytes()[:12]
    assert head[4:8] == b"ftyp" and out.stat().st_size > 1000


@pytest.mark.parametrize(
    "args",
    [
        ("--track", "0:2", "--out", "walk.avi"),
        ("--track", "0:2", "--out", "no/such/folder/walk.mp4"),
        ("--track", "0:x", "--out", "walk.gif"),
        ("--track", "0:2", "--seconds", "-1", "--out", "walk.gif"),
    ],
)
def test_cli_render_bad_input(seed_file, tmp_path, args):
    r = _lmpc("render", seed_file, *args)
    assert r.returncode == 2, r.stderr
    assert len(r.stderr.strip().splitlines()) == 1


def test_cli_view_headless_is_one_line(seed_file):
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    r = _lmpc("view", seed_file, "--track", "0:2", env=env)
    assert r.returncode == 3  # the environment lacks a display (lmpc --help: exit codes)
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "desktop" in lines[0] and "lmpc render" in lines[0]


# --- a render stopped by SIGTERM or Ctrl-C ------------------------------------------------
# `lmpc render` in a fresh Python with a frame source that needs no OpenGL: the episode
# and the renderer are stand-ins that yield a small frame every 10 ms for ever (the real
# ones: test_cli_render_stopped_by_sigterm). The first frame touches the file argv[1], so
# the test knows the temporary video file exists; the rest of argv is `lmpc`'s.
_FAKE_FRAMES_RENDER = r"""
import sys, time
import numpy as np
from lmpc_jax import cli, render

ready = sys.argv[1]

class Renderer:
    def __init__(self, *args, **kwargs):
        self.n = 0

    def sample(self, ep, i, note=""):
        if self.n == 0:
            open(ready, "w").close()
        self.n += 1
        time.sleep(0.01)
        return np.full((64, 96, 3), i % 256, np.uint8)

    def close(self):
        pass

class Result:
    fell = False

    def summary(self):
        return {}

def record_episode(*args, **kwargs):
    t = np.zeros(10**6)
    return render.Episode(t=t, qpos=t, mocap_pos=t, mocap_quat=t, result=Result())

render.choose_gl_backend = lambda: "none"
render.render_model = lambda *args, **kwargs: None
render.FrameRenderer = Renderer
render.record_episode = record_episode
sys.exit(cli.main(sys.argv[2:]))
"""

VIDEO_EXTS = [".gif"] + ([".mp4"] if render.find_ffmpeg() is not None else [])


def _stop_when(proc, ready, sig, timeout=90.0):
    """Send `sig` to `proc` once ready() holds; (returncode, stderr)."""
    import time

    deadline = time.monotonic() + timeout
    try:
        while not ready():
            if proc.poll() is not None:
                pytest.fail(f"ended before the signal: {proc.communicate()[1][-3000:]}")
            assert time.monotonic() < deadline, "never got ready"
            time.sleep(0.05)
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=timeout)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    return proc.returncode, err


def _temporary_files(folder):
    return [p.name for p in folder.iterdir() if p.name.startswith(".") and p.suffix == ".tmp"]


@pytest.mark.parametrize("sig", ["SIGTERM", "SIGINT"])
@pytest.mark.parametrize("ext", VIDEO_EXTS)
def test_a_stopped_render_leaves_no_temporary_file_and_one_line(seed_file, tmp_path, sig, ext):
    """SIGTERM (a supervisor, `timeout`, `kill`) used to end the process on the spot,
    leaving the empty hidden temporary file beside --out; now it is removed as on Ctrl-C,
    an older video under the name stays as it was, and the command ends with one line,
    exit 130."""
    import signal

    pytest.importorskip("PIL")
    folder = tmp_path / "videos"
    folder.mkdir()
    out = folder / f"walk{ext}"
    out.write_bytes(b"old video")
    ready = tmp_path / "ready"
    argv = ["render", str(seed_file), "--track", "0:2", "--seconds", "5", "--fps", "10"]
    argv += ["--width", "96", "--height", "64", "--out", str(out)]
    proc = subprocess.Popen(
        [sys.executable, "-c", _FAKE_FRAMES_RENDER, str(ready), *argv],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    seen = []

    def frames_flow():  # the temporary file is there while the frames come
        if ready.exists():
            seen.extend(_temporary_files(folder))
            return True
        return False

    code, err = _stop_when(proc, frames_flow, getattr(signal, sig))
    assert len(seen) == 1, seen
    assert err.strip().splitlines() == ["lmpc render: interrupted"], err[-3000:]
    assert code == 130
    assert sorted(p.name for p in folder.iterdir()) == [out.name]
    assert out.read_bytes() == b"old video"


def test_cli_render_stopped_by_sigterm(gl, seed_file, tmp_path):
    """The real thing (OpenGL, the episode, the encoder): SIGTERM once the temporary file
    exists (the GL probe or the episode runs then) leaves nothing and says one line."""
    import signal

    pytest.importorskip("PIL")
    out = tmp_path / "walk.gif"
    argv = ["render", str(seed_file), "--track", "0:2", "--seconds", "60", "--fps", "10"]
    argv += ["--width", "96", "--height", "64", "--out", str(out)]
    proc = subprocess.Popen(
        [sys.executable, "-m", "lmpc_jax.cli", *argv],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    code, err = _stop_when(proc, lambda: bool(_temporary_files(tmp_path)), signal.SIGTERM)
    assert err.strip().splitlines() == ["lmpc render: interrupted"], err[-3000:]
    assert code == 130
    assert os.listdir(tmp_path) == []
