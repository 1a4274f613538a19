import json
import subprocess
import sys

import pytest

from lmpc_jax import policy
from lmpc_jax.policy_file import save_policy
from lmpc_jax.robots import get_robot


def lmpc(*args):
    return subprocess.run(
        [sys.executable, "-m", "lmpc_jax.cli", *args], capture_output=True, text=True, timeout=120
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
        (["train", "digit", "--ars.pushes.probability", "2"], "probability=2.0"),
        (["train", "digit", "--ars.pushes.fx-n", "10", "-10"], "fx_n=(10.0, -10.0)"),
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
    v2 = dict(doc, format_version=2)
    (tmp_path / "v2.json").write_text(json.dumps(v2))
    shape = json.loads(json.dumps(doc))
    shape["policy"]["M"] = [[0.0] * 8] * 10
    (tmp_path / "shape.json").write_text(json.dumps(shape))
    for name, needle in (("v2.json", "format_version"), ("shape.json", "shape")):
        for cmd in (
            ["evaluate", str(tmp_path / name), "--track", "0:2", "--seconds", "1"],
            ["export", str(tmp_path / name), "--format", "c", "--out", str(tmp_path / "c")],
        ):
            r = lmpc(*cmd)
            assert r.returncode == 2 and needle in r.stderr, (cmd, r.stderr[-800:])
    (tmp_path / "unreadable.json").write_bytes(b"\xff\xfe\x00garbage")
    r = lmpc("evaluate", str(tmp_path / "unreadable.json"), "--track", "0:2", "--seconds", "1")
    assert r.returncode == 2 and "Traceback" not in r.stderr
