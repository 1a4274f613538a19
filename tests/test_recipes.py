"""The shipped recipes reproduce the shipped policy files (slow set: .ci/run runs it)."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest

ROOT = os.path.join(os.path.dirname(__file__), "..")


@pytest.mark.slow  # the whole Digit recipe: 30 iterations (about 3 min on 2 quiet cores)
def test_the_digit_recipe_reproduces_the_shipped_policy_bit_for_bit(tmp_path):
    out = tmp_path / "digit.json"
    cmd = [
        sys.executable,
        "-m",
        "experiments.digit_slopes",
        "--train.run-dir",
        str(tmp_path / "run"),
        "--train.export",
        str(out),
        "--train.no-progress",
        "--train.validation-episodes",
        "0",
        "--no-check",
    ]
    r = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=1800)
    assert r.returncode == 0, r.stderr[-2000:]
    got = json.loads(out.read_text())
    with open(os.path.join(ROOT, "policies", "digit_nominal.json")) as f:
        shipped = json.load(f)
    np.testing.assert_array_equal(got["policy"]["M"], shipped["policy"]["M"])
    for key in ("mean", "std"):
        np.testing.assert_array_equal(got["observation"][key], shipped["observation"][key])
    assert got["action"]["nominal"] == shipped["action"]["nominal"]
    assert got["controller"] == shipped["controller"]
