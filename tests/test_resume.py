"""Exact resume: SIGKILL between checkpoints, --resume, same final M as an unbroken run."""

import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from lmpc_jax.policy_file import load_policy

ARGS = [
    "--iterations",
    "6",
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
    "--seed",
    "7",
]


def _train(run_dir, *extra):
    return [
        sys.executable,
        "-m",
        "lmpc_jax.cli",
        "train",
        "rabbit",
        "--run-dir",
        str(run_dir),
        *ARGS,
        *extra,
    ]


@pytest.mark.slow  # 16-35 s (the default suite's budget); .ci/run runs it
def test_sigkill_then_resume_is_bit_identical(tmp_path):
    ref = subprocess.run(_train(tmp_path / "ref"), capture_output=True, text=True, timeout=300)
    assert ref.returncode == 0, ref.stderr[-2000:]

    run = tmp_path / "run"
    proc = subprocess.Popen(
        _train(run), stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True
    )
    ckpt = run / "checkpoints"
    deadline = time.time() + 240
    # kill it once a checkpoint exists and before the run ends
    while time.time() < deadline:
        steps = [d for d in os.listdir(ckpt) if d.isdigit()] if ckpt.exists() else []
        if steps or proc.poll() is not None:
            break
        time.sleep(0.05)
    assert proc.poll() is None, "the run finished before it could be killed"
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait(timeout=30)
    done = sorted(int(d) for d in os.listdir(ckpt) if d.isdigit())
    assert done and done[-1] < 6

    res = subprocess.run(_train(run, "--resume"), capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr[-2000:]
    assert "resumed" in res.stdout + res.stderr
    a = load_policy(tmp_path / "ref" / "policy.json").params
    b = load_policy(run / "policy.json").params
    for k in a:
        np.testing.assert_array_equal(a[k], b[k])
    # the metrics file holds each iteration once
    lines = (run / "metrics.jsonl").read_text().splitlines()
    assert [int(__import__("json").loads(ln)["iteration"]) for ln in lines] == list(range(1, 7))


@pytest.mark.slow  # a whole training first (about 33 s); .ci/run runs it
def test_existing_run_needs_resume(tmp_path):
    r1 = subprocess.run(_train(tmp_path / "r"), capture_output=True, text=True, timeout=300)
    assert r1.returncode == 0, r1.stderr[-2000:]
    r2 = subprocess.run(_train(tmp_path / "r"), capture_output=True, text=True, timeout=300)
    assert r2.returncode == 2 and "--resume" in r2.stderr


@pytest.mark.slow  # 16-35 s (the default suite's budget); .ci/run runs it
def test_train_a_backward_behaviour(tmp_path):
    import json

    r = subprocess.run(
        _train(tmp_path / "b", "--behaviour", "backward", "--iterations", "1"),
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert r.returncode == 0, r.stderr[-2000:]
    doc = json.loads((tmp_path / "b" / "policy.json").read_text())
    assert doc["meta"]["behaviour"] == "backward"
    from lmpc_jax.deploy import Runner

    walk = Runner.from_file(str(tmp_path / "b" / "policy.json")).run("0:10", 4.0)
    assert not walk.fell and walk.distance_m < -0.5  # it walks backwards
    bad = subprocess.run(
        _train(tmp_path / "c", "--behaviour", "moonwalk"),
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert bad.returncode == 2 and "moonwalk" in bad.stderr
