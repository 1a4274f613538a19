"""The sweep notebook runs (small size) and the vmapped sweep trains each configuration."""

import json
import os

import numpy as np
import pytest

HERE = os.path.dirname(os.path.abspath(__file__))
NOTEBOOK = os.path.join(HERE, "..", "experiments", "sweep.ipynb")


@pytest.mark.slow  # executes the notebook (about 25 s): .ci/run runs it
def test_sweep_notebook_executes(tmp_path, monkeypatch):
    monkeypatch.setenv("LMPC_SWEEP_SMALL", "1")
    out = tmp_path / "curves.png"
    monkeypatch.setenv("LMPC_SWEEP_OUT", str(out))
    nb = json.load(open(NOTEBOOK))
    code = "\n\n".join("".join(c["source"]) for c in nb["cells"] if c["cell_type"] == "code")
    ns = {}
    exec(compile(code, NOTEBOOK, "exec"), ns)
    res = ns["res"]
    assert len(res["configs"]) == 4
    r = res["metrics"]["reward_policy"]
    assert r.shape == (4, 2) and np.all(np.isfinite(r))
    M = res["params"]["M"]
    assert M.shape == (4, 3, 3) and np.all(np.isfinite(M))
    # configurations with different noise took different steps from the same seed state
    assert not np.allclose(M[0], M[1])
    assert out.exists() and out.stat().st_size > 1000
