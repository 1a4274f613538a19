"""Multi-process training (`lmpc train --distributed`): two processes on localhost give
the update of one process, only process 0 writes, and a resume goes on exactly.

Each process runs in its own working folder with the same relative --run-dir, as on
hosts without a shared file system: process 1's folder must stay empty.
"""

import concurrent.futures
import json
import os
import socket
import subprocess
import sys
import time

import numpy as np
import pytest

from lmpc_jax import distributed

# N = 2 directions x T = 2 tracks: R = (2N + 1) T = 10 rollouts, 5 a process (the
# warm-up's batch size, so each MJX process traces and compiles one episode program)
ARGS = [
    "--checkpoint-every",
    "1",
    "--ars.n-directions",
    "2",
    "--ars.tracks-per-direction",
    "2",
    "--ars.episode-seconds",
    "0.1",
    "--warmup-rollouts",
    "5",
    "--validation-episodes",
    "0",
    "--no-progress",
    "--seed",
    "5",
    "--run-dir",
    "run",
]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("localhost", 0))
        return s.getsockname()[1]


def _cmd(backend, iterations, *extra):
    return [
        sys.executable,
        "-m",
        "lmpc_jax.cli",
        "train",
        "rabbit",
        "--backend",
        backend,
        "--iterations",
        str(iterations),
        *ARGS,
        *extra,
    ]


def _env(**extra):
    env = {k: v for k, v in os.environ.items() if not k.startswith("LMPC_")}
    env.update(extra)
    return env


def _one(folder, backend, iterations, env=None):
    """A one-process run in folder/run (environment variables `env` added); returns its
    exported policy arrays."""
    folder.mkdir(parents=True, exist_ok=True)
    done = subprocess.run(
        _cmd(backend, iterations),
        cwd=folder,
        env=_env(**(env or {})),
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert done.returncode == 0, done.stderr[-2000:]
    return _policy(folder)


def _policy(folder) -> dict:
    """The arrays of folder/run/policy.json (read as JSON: the numbers themselves)."""
    with open(folder / "run" / "policy.json") as f:
        doc = json.load(f)["policy"]
    return {k: np.asarray(v, float) for k, v in doc.items() if isinstance(v, list)}


def _checkpoint_m(folder, step):
    """M of checkpoint `step` of folder/run."""
    import orbax.checkpoint as ocp

    path = folder / "run" / "checkpoints" / str(step) / "default"
    tree = ocp.StandardCheckpointer().restore(str(path))
    return np.asarray(tree["params"]["M"], float)


def _two(folder, backend, iterations, *extra, expect=0):
    """Two processes of one run, each in folder/p<i>; returns their (rc, output)."""
    port = _free_port()
    procs, logs = [], []
    for i in range(2):
        cwd = folder / f"p{i}"
        cwd.mkdir(parents=True, exist_ok=True)
        env = _env(
            LMPC_COORDINATOR=f"localhost:{port}",
            LMPC_NUM_PROCESSES="2",
            LMPC_PROCESS_ID=str(i),
            LMPC_THREADS="1",
        )
        logs.append(open(folder / f"log{i}", "w"))  # a file: no pipe to fill up and stall
        procs.append(
            subprocess.Popen(
                _cmd(backend, iterations, "--distributed", *extra),
                cwd=cwd,
                env=env,
                stdout=logs[-1],
                stderr=subprocess.STDOUT,
                text=True,
            )
        )
    outs = []
    try:
        for i, p in enumerate(procs):
            p.wait(timeout=600)
            logs[i].close()
            outs.append((p.returncode, (folder / f"log{i}").read_text()))
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
    for rc, out in outs:
        assert rc == expect, out[-3000:]
    return outs


def _steps(folder):
    ckpt = folder / "run" / "checkpoints"
    return sorted(int(d) for d in os.listdir(ckpt) if d.isdigit())


def _two_processes_train_as_one_and_resume(tmp_path, backend, ref_env=None):
    # the one-process reference (checkpoints 1, 2, 3 and the final policy) runs beside the
    # two-process run: the two processes wait for each other, and their cores would idle
    with concurrent.futures.ThreadPoolExecutor(1) as pool:
        reference = pool.submit(_one, tmp_path / "ref", backend, 3, ref_env)
        outs = _two(tmp_path / "dist", backend, 2)
        ref = reference.result()
    assert "process 0 of 2" in outs[0][1] and "process 1 of 2" in outs[1][1]
    p0, p1 = tmp_path / "dist" / "p0", tmp_path / "dist" / "p1"
    np.testing.assert_allclose(
        _policy(p0)["M"], _checkpoint_m(tmp_path / "ref", 2), rtol=0, atol=1e-6
    )
    assert _steps(p0) == [1, 2]
    assert os.listdir(p1) == []  # process 1 wrote nothing: no run folder, no checkpoint

    # resume: process 0 restores step 2 and broadcasts it; process 1 has no files at all
    outs = _two(tmp_path / "dist", backend, 3, "--resume")
    assert "resumed run at iteration 2" in outs[0][1]
    got = _policy(p0)
    for k in ref:
        np.testing.assert_allclose(got[k], ref[k], rtol=0, atol=1e-6, err_msg=k)
    assert _steps(p0) == [1, 2, 3]
    assert os.listdir(p1) == []


@pytest.mark.slow  # about 1 min on 2 cores; .ci/run runs the slow set after the default
def test_two_processes_train_as_one_and_resume_mujoco(tmp_path):
    _two_processes_train_as_one_and_resume(tmp_path, "mujoco")
    # process 0 refuses a run folder with checkpoints (no --resume): both stop, one line
    outs = _two(tmp_path / "dist", "mujoco", 3, expect=2)
    assert "already holds checkpoints; pass --resume" in outs[0][1]
    assert "process 0 stopped the run: FileExistsError: run_dir 'run'" in outs[1][1]


@pytest.mark.slow  # MJX compiles: about 2 min on 2 CPU cores
def test_two_processes_train_as_one_and_resume_mjx(tmp_path, monkeypatch):
    # one compile cache for the two-process runs: process 0 of the resumed run reuses the
    # programs of the first (process 1 cannot: its device is another, and JAX writes the
    # cache from process 0 only). The reference, running beside them, keeps its own.
    monkeypatch.setenv("JAX_COMPILATION_CACHE_DIR", str(tmp_path / "jax_cache"))
    monkeypatch.setenv("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0")
    monkeypatch.setenv("JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES", "-1")
    # every run compiles with LLVM's optimisations off (about 40 % less compile time); the
    # runs still compare like with like: all of them use the same flags
    flags = os.environ.get("XLA_FLAGS", "")
    monkeypatch.setenv("XLA_FLAGS", f"{flags} --xla_backend_optimization_level=0".strip())
    ref_env = {"JAX_COMPILATION_CACHE_DIR": str(tmp_path / "jax_cache_ref")}
    _two_processes_train_as_one_and_resume(tmp_path, "mjx", ref_env)


@pytest.mark.slow  # about 40 s on 2 cores
def test_a_sigterm_to_one_process_stops_every_process_at_the_same_iteration(tmp_path):
    """SIGTERM to process 1 (a scheduler's notice): JAX's preemption notifier tells both,
    both stop at the same iteration (its preemption sync point), process 0 saves that
    iteration (no regular checkpoint falls on it here) and releases the lock, each ends
    with 'interrupted', exit 130; `--resume` goes on from there. (JAX's notifier used to
    swallow the SIGTERM: the run went on until it was killed.)"""
    import signal

    port = _free_port()
    folder = tmp_path / "dist"
    cmd = _cmd("mujoco", 100000, "--distributed")
    cmd[cmd.index("--checkpoint-every") + 1] = "100000"
    procs, logs = [], []
    for i in range(2):
        cwd = folder / f"p{i}"
        cwd.mkdir(parents=True)
        env = _env(
            LMPC_COORDINATOR=f"localhost:{port}",
            LMPC_NUM_PROCESSES="2",
            LMPC_PROCESS_ID=str(i),
            LMPC_THREADS="1",
        )
        logs.append(folder / f"log{i}")
        with open(logs[-1], "w") as f:
            procs.append(
                subprocess.Popen(cmd, cwd=cwd, env=env, stdout=f, stderr=subprocess.STDOUT)
            )
    try:
        deadline = time.monotonic() + 300
        while "iter 3:" not in logs[0].read_text() and time.monotonic() < deadline:
            assert all(p.poll() is None for p in procs), logs[0].read_text()[-3000:]
            time.sleep(0.05)
        procs[1].send_signal(signal.SIGTERM)
        rcs = [p.wait(timeout=120) for p in procs]
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
    outs = [log.read_text() for log in logs]
    for rc, out in zip(rcs, outs, strict=True):
        assert rc == 130, out[-3000:]
        assert out.rstrip().splitlines()[-1] == "lmpc train: interrupted", out[-3000:]
        assert "Traceback" not in out
    done = [ln.split()[1] for ln in outs[0].splitlines() if ln.startswith("iter ")]
    last = int(done[-1].rstrip(":"))  # the iterations both processes ran
    assert _steps(folder / "p0") == [last]
    assert not (folder / "p0" / "run" / ".lock").exists()
    assert os.listdir(folder / "p1") == []

    outs = _two(folder, "mujoco", last + 1, "--resume")
    assert f"resumed run at iteration {last}" in outs[0][1]
    assert _steps(folder / "p0") == [last, last + 1]


def test_cluster_from_env():
    assert distributed.cluster_from_env({}) is None
    got = distributed.cluster_from_env(
        {"LMPC_COORDINATOR": "node1:1234", "LMPC_NUM_PROCESSES": "4", "LMPC_PROCESS_ID": "3"}
    )
    assert got == {"coordinator_address": "node1:1234", "num_processes": 4, "process_id": 3}
    bad = [
        ({"LMPC_NUM_PROCESSES": "2"}, "LMPC_COORDINATOR, LMPC_PROCESS_ID not"),
        (
            {"LMPC_COORDINATOR": "node1", "LMPC_NUM_PROCESSES": "2", "LMPC_PROCESS_ID": "0"},
            "host:port",
        ),
        (
            {"LMPC_COORDINATOR": "n:1", "LMPC_NUM_PROCESSES": "two", "LMPC_PROCESS_ID": "0"},
            "'two' must be an integer",
        ),
        (
            {"LMPC_COORDINATOR": "n:1", "LMPC_NUM_PROCESSES": "2", "LMPC_PROCESS_ID": "2"},
            "LMPC_PROCESS_ID=2 must be in [0, LMPC_NUM_PROCESSES=2)",
        ),
    ]
    for env, msg in bad:
        with pytest.raises(ValueError) as e:
            distributed.cluster_from_env(env)
        assert msg in str(e.value)


def test_shares_cover_the_rollouts_in_order():
    for n in (1, 5, 7, 33):
        for count in (1, 2, 3, 8):
            parts = [distributed.share(n, i, count) for i in range(count)]
            rows = np.concatenate([np.arange(n)[s] for s in parts])
            np.testing.assert_array_equal(rows, np.arange(n))
            sizes = [s.stop - s.start for s in parts]
            assert max(sizes) - min(sizes) <= 1


def test_bad_cluster_variables_are_one_line(tmp_path, monkeypatch, capsys):
    from lmpc_jax import cli

    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("LMPC_COORDINATOR", "localhost:1")
    monkeypatch.setenv("LMPC_NUM_PROCESSES", "2")
    monkeypatch.setenv("LMPC_PROCESS_ID", "7")
    argv = ["train", "rabbit", "--backend", "mujoco", "--distributed", *ARGS]
    assert cli.main(argv) == 2
    lines = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert len(lines) == 1, lines
    assert "LMPC_PROCESS_ID=7 must be in [0, LMPC_NUM_PROCESSES=2)" in lines[0]
    assert not (tmp_path / "run").exists()


def test_mjx_impl_choice():
    from lmpc_jax import _mjx
    from lmpc_jax.train import TrainConfig

    warp = _mjx.warp_available()
    assert _mjx.resolve_impl("auto") == ("warp" if warp else "jax")
    assert _mjx.resolve_impl("jax") == "jax"
    if not warp:  # this machine: a one-line refusal, not a crash inside MJX
        with pytest.raises(ValueError, match="--mjx-impl warp needs an NVIDIA GPU"):
            _mjx.resolve_impl("warp")
    with pytest.raises(ValueError, match="--mjx-impl 'fast' is unknown; choose one of: auto"):
        TrainConfig(mjx_impl="fast").validate()


def _cluster_env(port: int, index: int) -> dict:
    return {
        "LMPC_COORDINATOR": f"localhost:{port}",
        "LMPC_NUM_PROCESSES": "2",
        "LMPC_PROCESS_ID": str(index),
    }


def _no_jax_initialize(monkeypatch, error=None) -> list:
    """jax.distributed.initialize replaced: records its arguments, raises `error`."""
    import jax

    calls = []

    def fake(**kwargs):
        calls.append(kwargs)
        if error is not None:
            raise error

    monkeypatch.setattr(jax.distributed, "initialize", fake)
    return calls


def test_a_worker_without_its_coordinator_stops_after_the_timeout(monkeypatch):
    """A process other than 0 says what it waits for, then stops in one line (exit 3)
    when nothing listens at LMPC_COORDINATOR within the timeout; JAX is never asked (it
    would abort the process with a C++ trace)."""
    from lmpc_jax import safeio

    calls = _no_jax_initialize(monkeypatch)
    port, said = _free_port(), []
    t0 = time.monotonic()
    with pytest.raises(distributed.ClusterTimeoutError) as e:
        distributed.initialize(_cluster_env(port, 1), timeout_s=0.3, log=said.append)
    assert 0.3 <= time.monotonic() - t0 < 1.5
    assert said == [f"waiting for the coordinator at localhost:{port} (up to 0.3 s)"]
    assert str(e.value) == (
        f"--distributed: no coordinator at localhost:{port} within 0.3 s "
        "(--distributed-timeout); start process 0 there, or set LMPC_COORDINATOR to its "
        "host:port"
    )
    assert safeio.exit_code(e.value) == safeio.EXIT_ENVIRONMENT == 3 and calls == []


def test_a_worker_joins_once_its_coordinator_listens(monkeypatch):
    calls = _no_jax_initialize(monkeypatch)
    with socket.socket() as server:
        server.bind(("localhost", 0))
        server.listen()
        port = server.getsockname()[1]
        cluster = distributed.initialize(_cluster_env(port, 1), timeout_s=30, log=lambda m: None)
    assert cluster.count == 1  # (the fake joined nothing)
    (kw,) = calls
    assert kw["coordinator_address"] == f"localhost:{port}" and kw["process_id"] == 1
    assert 1 <= kw["initialization_timeout"] <= 30  # what is left of the 30 s


def test_cluster_timeouts_are_one_line_exit_3_on_the_command_line(tmp_path, monkeypatch, capsys):
    """`lmpc train --distributed --distributed-timeout N`: process 0 whose partners never
    join (JAX's DEADLINE_EXCEEDED) and a worker without a coordinator (a fake clock: no
    real wait) each end with one line on stderr, exit 3, no run folder."""
    import jax

    from lmpc_jax import cli

    monkeypatch.chdir(tmp_path)
    argv = ["train", "rabbit", "--backend", "mujoco", "--distributed", *ARGS]
    argv += ["--distributed-timeout", "7"]
    port = _free_port()
    jax_says = "DEADLINE_EXCEEDED: Deadline Exceeded\n\nRPC: /xla.coordination.Coordination"
    calls = _no_jax_initialize(monkeypatch, jax.errors.JaxRuntimeError(jax_says))
    for k, v in _cluster_env(port, 0).items():
        monkeypatch.setenv(k, v)
    assert cli.main(argv) == 3
    out, err = capsys.readouterr()
    assert out == f"coordinating at localhost:{port}: waiting for 1 other process(es) (up to 7 s)\n"
    assert err == (
        f"lmpc train: error: --distributed: the other 1 process(es) did not join the "
        f"coordinator at localhost:{port} within 7 s (--distributed-timeout); start them "
        f"with LMPC_COORDINATOR=localhost:{port}\n"
    )
    assert calls[0]["initialization_timeout"] == 7

    now = [0.0]
    monkeypatch.setattr(distributed, "_clock", lambda: now[0])
    monkeypatch.setattr(distributed, "_sleep", lambda s: now.__setitem__(0, now[0] + s))
    monkeypatch.setenv("LMPC_PROCESS_ID", "1")
    assert cli.main(argv) == 3
    out, err = capsys.readouterr()
    assert out == f"waiting for the coordinator at localhost:{port} (up to 7 s)\n"
    assert err.count("\n") == 1 and "Traceback" not in err
    assert err.startswith(f"lmpc train: error: --distributed: no coordinator at localhost:{port}")
    assert len(calls) == 1 and os.listdir(tmp_path) == []
    assert cli.main([*argv[:-1], "0"]) == 2  # 1..86400 s
    assert "distributed_timeout=0 is not allowed; use an integer in [1, 86400]" in (
        capsys.readouterr().err
    )
