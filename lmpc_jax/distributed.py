"""Multi-process training through `jax.distributed`: who this process is, its share of
an iteration's rollouts, and the collectives that put the shares back together.

A launch is `lmpc train ROBOT --distributed ...` in every process. The cluster comes from
`LMPC_COORDINATOR` (host:port of process 0), `LMPC_NUM_PROCESSES` and `LMPC_PROCESS_ID`
when they are set, otherwise from what `jax.distributed.initialize()` detects itself
(SLURM, Open MPI, Kubernetes indexed jobs with its variables, TPU pods).

Every process computes the whole `ars.ask` and the worlds (cheap, the same PRNG key),
rolls out only its contiguous share of the R = (2N+1) T rollouts (MJX on its local
devices, or MuJoCo C in `mujoco.batch`), and the per-rollout sums are all-gathered in
rollout order; each process then runs the same `ars.tell` on the full batch, and the
new state is broadcast from process 0 so processes can never drift apart. The update is
therefore the one of a single process with the same seed and settings.

Per iteration a process sends ceil(R / P) rows of (ret, steps, fell, distance, s1 (n),
s2 (n)), 4 bytes each: 4 (4 + 2 n) ceil(R / P) bytes, and receives P times that; plus the
broadcast state (a few KB). See docs/scaling.md.
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
import os
import re
import socket
import time

import numpy as np

from lmpc_jax.safeio import EnvironmentUnavailableError

ENV_COORDINATOR = "LMPC_COORDINATOR"
ENV_NUM_PROCESSES = "LMPC_NUM_PROCESSES"
ENV_PROCESS_ID = "LMPC_PROCESS_ID"
#: MuJoCo C threads of each process (default: the cores this process may use, shared
#: evenly by the training processes on its host)
ENV_THREADS = "LMPC_THREADS"
_MESSAGE_BYTES = 1024
#: how long (s) a process waits for its cluster to come up (`lmpc train
#: --distributed-timeout`): process 0's coordinator for the others, every process for the
#: rest to join; JAX's own default initialization_timeout
DEFAULT_TIMEOUT_S = 300
#: how often (s) a process looks for a coordinator that is not up yet
_POLL_S = 0.25


class ClusterTimeoutError(EnvironmentUnavailableError):
    """The cluster did not come up in time (no coordinator, a process missing): exit 3."""


@dataclasses.dataclass(frozen=True)
class Cluster:
    """This process's place: index in [0, count), processes in all, threads for MuJoCo C."""

    index: int = 0
    count: int = 1
    threads: int = 0
    """mujoco.batch threads of this process (0: all cores, the one-process default)"""

    @property
    def is_main(self) -> bool:
        """Process 0: the one that writes the run folder (config, metrics, checkpoints)."""
        return self.index == 0


def cluster_from_env(environ=None) -> dict | None:
    """`jax.distributed.initialize` arguments from the LMPC_* variables, or None (none set:
    let JAX detect the cluster). Raises ValueError (one line) on a bad or partial set."""
    env = os.environ if environ is None else environ
    names = (ENV_COORDINATOR, ENV_NUM_PROCESSES, ENV_PROCESS_ID)
    given = {n: env.get(n) for n in names if env.get(n) not in (None, "")}
    if not given:
        return None
    missing = [n for n in names if n not in given]
    if missing:
        raise ValueError(
            f"{', '.join(sorted(given))} set but {', '.join(missing)} not: set all three "
            f"of {', '.join(names)} (or none, to let JAX detect SLURM and the like)"
        )
    coord = given[ENV_COORDINATOR]
    if not re.fullmatch(r"[^\s:]+:\d{1,5}", coord) or not 0 < int(coord.rsplit(":", 1)[1]) < 65536:
        raise ValueError(
            f"{ENV_COORDINATOR}={coord!r} must be host:port (port 1-65535) of process 0"
        )
    ints = {}
    for n in (ENV_NUM_PROCESSES, ENV_PROCESS_ID):
        v = given[n]
        try:
            ints[n] = int(v)
        except ValueError:
            raise ValueError(f"{n}={v!r} must be an integer") from None
    count, index = ints[ENV_NUM_PROCESSES], ints[ENV_PROCESS_ID]
    if count < 1:
        raise ValueError(f"{ENV_NUM_PROCESSES}={count} must be >= 1")
    if not 0 <= index < count:
        raise ValueError(f"{ENV_PROCESS_ID}={index} must be in [0, {ENV_NUM_PROCESSES}={count})")
    return {"coordinator_address": coord, "num_processes": count, "process_id": index}


def _threads(environ, per_host: int) -> int:
    v = environ.get(ENV_THREADS)
    if v not in (None, ""):
        try:
            n = int(v)
        except ValueError:
            n = -1
        if n < 1:
            raise ValueError(f"{ENV_THREADS}={v!r} must be an integer >= 1")
        return n
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        cores = os.cpu_count() or 1
    return max(1, cores // per_host)


def _reachable(address: str, seconds: float) -> bool:
    """Whether something accepts TCP connections at host:port within `seconds`."""
    host, port = address.rsplit(":", 1)
    try:
        with socket.create_connection((host, int(port)), timeout=max(seconds, 0.01)):
            return True
    except OSError:  # refused, unreachable, unknown host (not yet in DNS), timed out
        return False


# the clock and the pause of `wait_for_coordinator` (tests replace them)
_clock, _sleep = time.monotonic, time.sleep


def wait_for_coordinator(address: str, timeout_s: float) -> float:
    """Wait until the coordinator at host:port accepts connections; the seconds left of
    `timeout_s`. Raises ClusterTimeoutError (one line) when it does not within them."""
    deadline = _clock() + timeout_s
    while True:
        left = deadline - _clock()
        if left <= 0:
            raise ClusterTimeoutError(timeout_message(address, timeout_s))
        if _reachable(address, min(left, 2.0)):
            return deadline - _clock()
        _sleep(max(0.0, min(_POLL_S, deadline - _clock())))


def timeout_message(address: str | None, timeout_s: float, others: int | None = None) -> str:
    """The one line of a cluster that did not come up within `timeout_s`: no coordinator at
    `address` (a process other than 0), or `others` processes that did not join process 0's
    (None: a worker; address None: the cluster JAX detected)."""
    wait = f"{timeout_s:g} s (--distributed-timeout)"
    if address is None:
        return f"--distributed: the cluster JAX detected did not come up within {wait}"
    if others is not None:
        return (
            f"--distributed: the other {others} process(es) did not join the coordinator at "
            f"{address} within {wait}; start them with {ENV_COORDINATOR}={address}"
        )
    return (
        f"--distributed: no coordinator at {address} within {wait}; start process 0 "
        f"there, or set {ENV_COORDINATOR} to its host:port"
    )


def _timed_out(e: BaseException) -> bool:
    """Whether jax.distributed.initialize's error says its wait ran out (the
    DEADLINE_EXCEEDED of XLA's coordination service)."""
    text = str(e).lower()
    return "deadline_exceeded" in text or "deadline exceeded" in text or "timed out" in text


def initialize(environ=None, timeout_s: float = DEFAULT_TIMEOUT_S, log=print) -> Cluster:
    """Join the cluster (`jax.distributed.initialize`) and return this process's place.

    Says in one line (`log`) what it waits for and for how long (`timeout_s`, JAX's
    initialization_timeout). A process other than 0 first waits for its coordinator to
    accept connections (`wait_for_coordinator`): JAX 0.10 ends a process whose wait runs
    out with an abort and a C++ stack trace, not an exception (older versions raise
    DEADLINE_EXCEEDED, turned into the same one line here), so a missing coordinator is
    found before JAX waits. Raises ValueError (one line) on bad LMPC_* variables or when
    no cluster is found, ClusterTimeoutError (one line, exit 3) when the cluster does not
    come up in `timeout_s`."""
    import jax

    env = os.environ if environ is None else environ
    kwargs = cluster_from_env(env)
    address = None if kwargs is None else kwargs["coordinator_address"]
    is_main = kwargs is not None and kwargs["process_id"] == 0
    if kwargs is None:
        log(f"joining the cluster JAX detects (up to {timeout_s:g} s for it to come up)")
    elif is_main:
        others = kwargs["num_processes"] - 1
        log(
            f"coordinating at {address}: waiting for {others} other process(es) "
            f"(up to {timeout_s:g} s)"
        )
    else:
        log(f"waiting for the coordinator at {address} (up to {timeout_s:g} s)")
    left = timeout_s
    if kwargs is not None and not is_main:
        left = wait_for_coordinator(address, timeout_s)
    try:
        jax.distributed.initialize(**(kwargs or {}), initialization_timeout=max(1, math.ceil(left)))
    except (ValueError, RuntimeError) as e:
        if _timed_out(e):
            others = kwargs["num_processes"] - 1 if is_main else None
            raise ClusterTimeoutError(timeout_message(address, timeout_s, others)) from None
        first = " ".join(str(e).split())[:200]
        raise ValueError(
            f"--distributed: could not join a cluster ({first}); set {ENV_COORDINATOR}, "
            f"{ENV_NUM_PROCESSES} and {ENV_PROCESS_ID}, or launch under SLURM"
        ) from None
    index, count = jax.process_index(), jax.process_count()
    # processes on this host share its cores: count them by a hash of the host name
    host = int.from_bytes(hashlib.sha1(socket.gethostname().encode()).digest()[:3], "big")
    hosts = all_gather(np.array([host], np.int32), count) if count > 1 else np.array([[host]])
    per_host = int(np.sum(np.asarray(hosts).reshape(-1) == host))
    return Cluster(index=index, count=count, threads=_threads(env, per_host) if count > 1 else 0)


def share(n_rows: int, index: int, count: int) -> slice:
    """The contiguous rows [lo, hi) of n_rows that process `index` of `count` rolls out
    (the first n_rows % count processes take one more)."""
    base, extra = divmod(n_rows, count)
    lo = index * base + min(index, extra)
    return slice(lo, lo + base + (1 if index < extra else 0))


def all_gather(x, count: int):
    """process_allgather: (count, ...) of every process's x (the same shape in each)."""
    from jax.experimental import multihost_utils

    return np.asarray(multihost_utils.process_allgather(x))


def gather_rows(part: dict, n_rows: int, cluster: Cluster) -> dict:
    """Every process's share (dict of numpy (rows of its share, ...)) -> the full batch
    (n_rows, ...) in rollout order, on every process. Floats travel as float32 (what the
    update uses), integers as int32, booleans as int32 and come back boolean."""
    from jax.experimental import multihost_utils

    width = -(-n_rows // cluster.count)
    sent, kinds = {}, {}
    for k, v in part.items():
        v = np.asarray(v)
        kinds[k] = v.dtype.kind
        v = v.astype(np.float32 if v.dtype.kind == "f" else np.int32)
        pad = width - v.shape[0]  # equal shapes for the collective; padding dropped below
        sent[k] = np.concatenate([v, np.zeros((pad,) + v.shape[1:], v.dtype)]) if pad else v
    got = multihost_utils.process_allgather(sent)
    full = {}
    for k, v in got.items():
        v = np.asarray(v)
        rows = [
            v[p, : share(n_rows, p, cluster.count).stop - share(n_rows, p, cluster.count).start]
            for p in range(cluster.count)
        ]
        cat = np.concatenate(rows, axis=0)
        full[k] = cat.astype(bool) if kinds[k] == "b" else cat
    return full


def broadcast(tree):
    """Process 0's pytree of arrays on every process (others pass one of the same
    structure, shapes and dtypes)."""
    import jax
    from jax.experimental import multihost_utils

    out = multihost_utils.broadcast_one_to_all(tree)
    return jax.tree_util.tree_map(lambda a, b: jax.numpy.asarray(a, b.dtype), out, tree)


def preempted(step: int) -> bool:
    """Whether the run stops before its iteration `step` (counted from 0 where this launch
    began: the same on every process), on every process: once any process got a SIGTERM
    (caught by the preemption notifier that jax.distributed.initialize installs), JAX's
    preemption sync point is the first step that no process has reached yet, and this is
    True there on all of them (`multihost_utils.reached_preemption_sync_point`; every
    process must call it at every step, from 0: a resumed run's own iteration numbers
    would miss a SIGTERM that comes before its first step). False when JAX's preemption
    service is off (jax_enable_preemption_service): then SIGTERM ends a process at once."""
    from jax.experimental import multihost_utils

    try:
        return bool(multihost_utils.reached_preemption_sync_point(step))
    except RuntimeError as e:
        if "not been initialized" in str(e):  # (the preemption service is off)
            return False
        raise


def agree(error: str | None) -> str | None:
    """Process 0's check result on every process: None (go on) or its one-line error
    (every process then stops with it, instead of waiting for a partner that left)."""
    from jax.experimental import multihost_utils

    buf = np.zeros(_MESSAGE_BYTES, np.int32)
    if error is not None:
        data = error.encode()[: _MESSAGE_BYTES - 1] or b"?"
        buf[: len(data)] = np.frombuffer(data, np.uint8)
    got = np.asarray(multihost_utils.broadcast_one_to_all(buf))
    if not got.any():
        return None
    return bytes(got[got > 0].astype(np.uint8)).decode(errors="replace")
