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
import os
import re
import socket

import numpy as np

ENV_COORDINATOR = "LMPC_COORDINATOR"
ENV_NUM_PROCESSES = "LMPC_NUM_PROCESSES"
ENV_PROCESS_ID = "LMPC_PROCESS_ID"
#: MuJoCo C threads of each process (default: the cores this process may use, shared
#: evenly by the training processes on its host)
ENV_THREADS = "LMPC_THREADS"
_MESSAGE_BYTES = 1024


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


def initialize(environ=None) -> Cluster:
    """Join the cluster (`jax.distributed.initialize`) and return this process's place.

    Raises ValueError (one line) on bad LMPC_* variables or when no cluster is found."""
    import jax

    env = os.environ if environ is None else environ
    kwargs = cluster_from_env(env)
    try:
        if kwargs is None:
            jax.distributed.initialize()
        else:
            jax.distributed.initialize(**kwargs)
    except (ValueError, RuntimeError) as e:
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
