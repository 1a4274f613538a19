"""The training loop: ARS iterations with progress, metrics, checkpoints and export.

Each run writes under its run folder: config.json, metrics.jsonl and metrics.csv (one
row per iteration), checkpoints/ (orbax), policy.json/.npz (the exported policy).
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import math
import os
import sys
import time

import numpy as np

from lmpc_jax import curriculum
from lmpc_jax.ars import ARSConfig
from lmpc_jax.curriculum import CurriculumConfig
from lmpc_jax.distributed import DEFAULT_TIMEOUT_S
from lmpc_jax.episode import resolve_backend
from lmpc_jax.iteration import (  # noqa: F401  (re-exported: the training's parts)
    make_iteration,
    randomize_of,
    seed_state,
    seed_state_template,
)
from lmpc_jax.runlog import MetricsLog, summary, validation_check  # noqa: F401
from lmpc_jax.tracks import TrackConfig
from lmpc_jax.world.sample import WorldConfig

#: most ARS iterations of a run (--iterations; also the largest --checkpoint-every)
MAX_ITERATIONS = 10**7
#: most seed rollouts of the observation statistics (--warmup-rollouts: one batch)
MAX_WARMUP_ROLLOUTS = 100_000
#: longest wait for a --distributed cluster to come up (s, --distributed-timeout): a day
MAX_DISTRIBUTED_TIMEOUT_S = 86_400


def _check_int(name: str, v, lo: int, hi: int) -> None:
    """ValueError (one line) unless v is an integer in [lo, hi]."""
    if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
        raise ValueError(f"{name}={v!r} is not allowed; use an integer in [{lo}, {hi}]")


@dataclasses.dataclass(frozen=True)
class TrainConfig:
    """ARS training of a linear policy from the seed, on tracks of inclines and declines."""

    robot: str = "rabbit"
    """robot to train: rabbit"""
    iterations: int = 40
    """ARS iterations (0..10**7)"""
    lr: float = 0.03
    """ARS learning rate (beta)"""
    noise: float = 0.04
    """ARS exploration noise (nu), in whitened units"""
    top_frac: float = 0.5
    """share of directions kept for the update (b / N)"""
    ars: ARSConfig = ARSConfig()
    tracks: TrackConfig = TrackConfig()
    world: WorldConfig = WorldConfig()
    curriculum: CurriculumConfig = CurriculumConfig()
    init: str | None = None
    """start from this exported policy (.json of the same robot: its gains, nominal action
    and normalisation) instead of the behaviour's seed: fine-tuning; the run keeps that
    file's controller constants (its `controller` section)"""
    randomize: str | None = None
    """randomised worlds in training: a preset (none, moderate, hard) or a JSON file of
    ranges (lmpc_jax.world.randomize); None: the nominal world"""
    behaviour: str = "forward"
    """what the seed and reward ask for: forward, backward or in_place (lmpc_jax.behaviours)"""
    seed: int = 0
    """PRNG seed of the run"""
    backend: str = "auto"
    """rollout backend: mjx (MJX, jitted whole iteration), mujoco (MuJoCo C on all CPU
    cores driving the numpy controller), auto (mujoco on a CPU-only machine, else mjx)"""
    run_dir: str = "runs/rabbit_slopes"
    """folder of this run (config, metrics, checkpoints, exported policy)"""
    checkpoint_every: int = 5
    """iterations between checkpoints (1..10**7; the last one is always saved)"""
    resume: bool = False
    """continue the run in run_dir from its newest checkpoint"""
    export: str | None = None
    """also export the final policy to this path (e.g. policies/rabbit_nominal.json)"""
    validation_episodes: int = 32
    """episodes of the closing check: the seed and the final policy on held-out validation
    worlds (random tracks up to the steepest training slope, the run's randomisation, the
    TUNE seed of lmpc_jax.protocol); 0: none"""
    warmup_rollouts: int = 16
    """seed rollouts that initialise the observation statistics (1..100000)"""
    progress: bool = True
    """show a progress bar"""
    mjx_impl: str = "auto"
    """MJX implementation of the mjx backend: jax, warp (NVIDIA GPU, the mujoco-warp
    package: pip install 'lmpc-jax[gpu]'), auto (warp where it can run, else jax)"""
    distributed: bool = False
    """join a multi-process run (jax.distributed): the cluster from LMPC_COORDINATOR,
    LMPC_NUM_PROCESSES, LMPC_PROCESS_ID or as JAX detects it (SLURM, ...); each process
    rolls out its share of the directions x tracks, the sums are gathered, process 0
    writes the run folder (docs/scaling.md)"""
    distributed_timeout: int = DEFAULT_TIMEOUT_S
    """with --distributed: seconds a process waits for the cluster to come up (the
    coordinator, process 0, for the others; every process for the rest to join) before it
    stops with one line, exit 3 (jax.distributed.initialize's initialization_timeout;
    1..86400)"""
    tensorboard: bool = False
    """also log metrics to TensorBoard (needs tensorboardX)"""

    def validate(self):
        from lmpc_jax import behaviours
        from lmpc_jax.robots import get_robot

        robot = get_robot(self.robot)
        behaviours.behaviour(robot.name, self.behaviour)
        if self.ars.mirror_symmetric and robot.mirror is None:
            raise ValueError(
                f"ars.mirror_symmetric: robot {robot.name!r} has no left-right mirror "
                "(a planar robot has nothing to mirror); drop the flag"
            )
        _check_int("iterations", self.iterations, 0, MAX_ITERATIONS)
        secs = self.ars.episode_seconds
        if secs < 1.0:  # fewer than one control step? (every robot's is < 1 s)
            dt = robot.control_dt(robot.load_model())
            if secs < dt:
                raise ValueError(
                    f"ars.episode_seconds={secs!r} is shorter than one control step of "
                    f"{robot.name} ({dt:g} s); give at least {dt:g}"
                )
        pushes = self.world.pushes
        if pushes.probability > 0 and pushes.start_s[0] >= secs:
            raise ValueError(
                f"world.pushes.start_s={pushes.start_s!r} starts at or after the episodes' end "
                f"(ars.episode_seconds={secs:g}): no push would act; start them earlier or "
                "set world.pushes.probability 0"
            )
        if pushes.probability > 0 and not any(pushes.fx_n):
            from lmpc_jax.robots.base import is_planar_model

            if is_planar_model(robot.load_model()):
                raise ValueError(
                    f"world.pushes.fx_n={pushes.fx_n!r} with world.pushes.probability "
                    f"{pushes.probability!r}: {robot.name} is planar (it moves in the x-z plane "
                    "only), so sideways pushes (fy) never act on it; give a nonzero fx range "
                    "or set world.pushes.probability 0"
                )
        for name in ("lr", "noise"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and 0 < v <= 10):
                raise ValueError(f"{name}={v!r} must be a finite number in (0, 10]")
        if (
            isinstance(self.seed, bool)
            or not isinstance(self.seed, int)
            or not (0 <= self.seed < 2**32)
        ):
            raise ValueError(f"--seed {self.seed!r} must be an integer in [0, 2**32) (seed)")
        if not (0 < self.top_frac <= 1):
            raise ValueError(f"top_frac={self.top_frac!r} must be in (0, 1]")
        _check_int("checkpoint_every", self.checkpoint_every, 1, MAX_ITERATIONS)
        from lmpc_jax.episode import BACKENDS

        if self.backend not in BACKENDS:
            raise ValueError(
                f"backend={self.backend!r} is unknown; choose one of: {', '.join(BACKENDS)}"
            )
        v = self.validation_episodes
        if not isinstance(v, int) or isinstance(v, bool) or not 0 <= v <= 10000:
            raise ValueError(f"validation_episodes={v!r} must be an integer in [0, 10000]")
        _check_int("warmup_rollouts", self.warmup_rollouts, 1, MAX_WARMUP_ROLLOUTS)
        _check_int("distributed_timeout", self.distributed_timeout, 1, MAX_DISTRIBUTED_TIMEOUT_S)
        from lmpc_jax._mjx import IMPLS

        if self.mjx_impl not in IMPLS:
            raise ValueError(
                f"--mjx-impl {self.mjx_impl!r} is unknown; choose one of: {', '.join(IMPLS)}"
            )
        from lmpc_jax.world import randomize

        randomize.load(self.randomize)
        if self.init is not None:
            from lmpc_jax.policy_file import load_policy

            pol = load_policy(self.init)
            if pol.robot != robot.name:
                raise ValueError(
                    f"--init {self.init!r} is a policy of robot {pol.robot!r}, not {robot.name!r}"
                )


def _to_jsonable(obj):
    if dataclasses.is_dataclass(obj):
        return {f.name: _to_jsonable(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, (list, tuple)):
        return [_to_jsonable(x) for x in obj]
    return obj


def _warn(msg):
    print(msg, file=sys.stderr, flush=True)


def _progress(msg):
    from lmpc_jax.progress import progress

    progress(msg)


def check_run(cfg: TrainConfig, locked: bool = False) -> dict | None:
    """Every check of a training request that needs no computation, before anything is
    written: the config, the run folder (a writable folder; with checkpoints only with
    --resume; resumed only with its own robot and optimizer), the --export path. Returns the
    existing run's config.json (None if there is none). Raises ValueError-family errors
    (one line, bad input)."""
    from lmpc_jax import checkpoint, runlock, safeio

    cfg.validate()
    if cfg.mjx_impl == "warp" and resolve_backend(cfg.backend) == "mjx":
        from lmpc_jax._mjx import resolve_impl

        resolve_impl(cfg.mjx_impl)  # warp where it cannot run: one line, before writing
    run_dir = cfg.run_dir
    if not str(run_dir).strip():
        raise ValueError("--run-dir is empty; give the folder of the run (e.g. runs/my_run)")
    held = None if locked else runlock.holder(run_dir)
    if held is not None:
        raise runlock.RunLockedError(held)
    if os.path.exists(run_dir) and not os.path.isdir(run_dir):
        raise ValueError(f"--run-dir {run_dir!r} is a file, not a folder")
    safeio.check_writable_folder(run_dir, "--run-dir")
    if cfg.export is not None:
        check_export(cfg.export)
    if cfg.tensorboard:
        import importlib.util

        if importlib.util.find_spec("tensorboardX") is None:
            raise safeio.EnvironmentUnavailableError(
                "--tensorboard needs tensorboardX: pip install tensorboardX"
            )
    existing = None
    cfg_path = os.path.join(run_dir, "config.json")
    if os.path.exists(cfg_path):
        existing = safeio.read_json(cfg_path, "run config", ValueError)
        if not isinstance(existing, dict):
            raise ValueError(f"run config {cfg_path!r} is not a JSON object")
    ckpt_dir = os.path.join(run_dir, "checkpoints")
    has_checkpoints = checkpoint.latest_step(ckpt_dir) is not None
    if has_checkpoints and not cfg.resume:
        raise FileExistsError(
            f"run_dir {run_dir!r} already holds checkpoints; pass --resume "
            "to continue it or choose another --run-dir"
        )
    if cfg.resume and existing is not None and has_checkpoints:
        was = existing.get("robot", "rabbit")
        if was != cfg.robot:
            raise ValueError(
                f"--run-dir {run_dir!r} is a {was} run; it cannot be resumed as {cfg.robot} "
                f"(resume it with `lmpc train {was} --resume` or choose another --run-dir)"
            )
        was_opt = (existing.get("ars") or {}).get("optimizer", "sgd")
        if was_opt != cfg.ars.optimizer:
            raise ValueError(
                f"--run-dir {run_dir!r} was trained with --ars.optimizer {was_opt}; it "
                f"cannot be resumed with {cfg.ars.optimizer}"
            )
        changed = resumed_changes(existing, cfg)
        if changed and not locked:  # (said once: check_run runs again under the lock)
            shown = "; ".join(changed[:6]) + (
                f"; {len(changed) - 6} more" if len(changed) > 6 else ""
            )
            _warn(
                f"warning: resuming {run_dir!r} with settings other than its config.json's: "
                f"{shown} (the rest of the run uses them; it is not the run it would have been)"
            )
    return existing


#: settings a resumed run may change without changing what it computes
_RESUME_FREE = frozenset(
    {
        "iterations",
        "resume",
        "progress",
        "export",
        "checkpoint_every",
        "tensorboard",
        "distributed",
        "distributed_timeout",
        "run_dir",
        "validation_episodes",
    }
)


def resumed_changes(existing: dict, cfg: TrainConfig) -> list[str]:
    """'--flag was -> now' for each setting of `cfg` that differs from a run's config.json
    (`existing`), leaving out those that do not change what the iterations compute."""
    now = _to_jsonable(cfg)
    out = []

    def walk(a, b, path):
        if isinstance(a, dict) and isinstance(b, dict):
            for key in b:
                if not path and key in _RESUME_FREE:
                    continue
                if key in a:
                    walk(a[key], b[key], path + (key,))
            return
        if a != b:
            flag = "--" + ".".join(path).replace("_", "-")
            out.append(f"{flag} {json.dumps(a)} -> {json.dumps(b)}")

    walk(existing, now, ())
    return out


def check_export(export) -> str:
    """The .json path --export writes (`_json_path`), or ValueError (one line): an empty
    path, one ending in a path separator, a folder (given or with .json added) or one under
    a file is refused before training (`safeio.check_output_path`: its missing parent
    folders are made at the end, as `policy_file.save_policy` does)."""
    from lmpc_jax import safeio

    raw = str(export)
    hint = {"example": "my_policy.json", "empty_example": "policies/my_policy.json"}
    safeio.check_output_path(raw, "--export", **hint)
    path = _json_path(raw)
    if path != raw:  # 'x' where x.json is a folder
        safeio.check_output_path(path, "--export", **hint)
    if os.path.isdir(os.path.dirname(path) or "."):
        safeio.check_writable_file(path, "--export")
    return path


def _json_path(path: str) -> str:
    path = str(path)
    return path if path.endswith(".json") else path + ".json"


def training_env(robot, terrain: str, backend: str, pool, impl: str = "jax"):
    """The environment a run trains in: support patches, or the tracks' real geometry
    (world.terrain_window) with boxes enough for the pool's shortest pieces, in the
    layout of the backend (MJX: per geom; MuJoCo C: the window around the torso)."""
    from lmpc_jax.env import LmpcEnv

    if terrain != "geometry":
        return LmpcEnv.create(robot, impl=impl)
    per_geom = None if backend == "mjx" else 0
    return LmpcEnv.create_geometry(robot, per_geom=per_geom, tracks=pool, impl=impl)


def train(cfg: TrainConfig, log=print):
    """Run (or resume) a training. Returns (final ARSState, path of the exported policy;
    None on processes other than 0 of a distributed run).

    Checks everything first (`check_run`), then locks the run folder (`runlock`) and only
    then writes: config.json and the metrics atomically, checkpoints through orbax. A
    damaged newest checkpoint is set aside and the run resumes from the one before it.

    With `distributed`, every process joins the cluster (`lmpc_jax.distributed`); only
    process 0 checks, locks and writes the run folder (the others need none: on resume
    process 0 restores and broadcasts the state), and its verdict stops them all.

    Ctrl-C stops it as KeyboardInterrupt (the lock released, the steps saved before
    kept): one landing in a garbage-collector callback is raised again, not dropped
    (`safeio.keep_interrupts`); one while a checkpoint is written is raised once the step
    is complete (`checkpoint.save`). SIGTERM (what a cluster scheduler such as SLURM
    sends before it kills a job) does the same: it is raised as `safeio.Terminated`, a
    KeyboardInterrupt (`safeio.terminate_as_interrupt`: in the main thread, unless
    SIGTERM already has a handler of its own), and `--resume` goes on from the last step.

    With `distributed`, SIGTERM is left to the preemption notifier that
    jax.distributed.initialize installs: a SIGTERM to any process stops every process at
    the same iteration (JAX's preemption sync point, `distributed.preempted`), where
    process 0 saves that step; all then end as interrupted (`safeio.Terminated`). (One
    process leaving alone would leave the others waiting for it in a collective.)"""
    from lmpc_jax import safeio

    safeio.keep_interrupts()
    if cfg.distributed:
        return _train(cfg, log)
    with safeio.terminate_as_interrupt():
        return _train(cfg, log)


def _train(cfg: TrainConfig, log):
    from lmpc_jax import runlock, safeio

    cfg.validate()
    cluster = None
    if cfg.distributed:  # first: every process must join before anyone computes
        import jax

        from lmpc_jax import distributed

        cluster = distributed.initialize(timeout_s=cfg.distributed_timeout, log=log)
        log(
            f"process {cluster.index} of {cluster.count}, {jax.device_count()} devices in "
            f"all" + (f", {cluster.threads} MuJoCo thread(s)" if cluster.count > 1 else "")
        )
    main = cluster is None or cluster.is_main
    lock, error = None, None
    made = main and not os.path.exists(cfg.run_dir)  # removed again if the run writes nothing
    try:
        if main:
            try:
                check_run(cfg)
                _make_run_dir(cfg.run_dir)
                lock = runlock.RunLock.acquire(cfg.run_dir, warn=_warn)
            except (ValueError, OSError, safeio.EnvironmentUnavailableError) as e:
                if cluster is None or cluster.count == 1:
                    raise
                error = f"{type(e).__name__}: {e}"
                distributed.agree(error)  # the others stop with it
                raise
        if cluster is not None and cluster.count > 1:
            if main:
                distributed.agree(None)
            else:
                error = distributed.agree(None)
                if error is not None:
                    raise ValueError(f"process 0 stopped the run: {error}")
        return _train_locked(cfg, log, cluster)
    finally:
        if lock is not None:
            lock.release()
        if made and os.path.isdir(cfg.run_dir) and not os.listdir(cfg.run_dir):
            # a run that stopped before writing anything leaves no empty folder
            with contextlib.suppress(OSError):
                os.rmdir(cfg.run_dir)


def _make_run_dir(run_dir: str) -> None:
    from lmpc_jax import safeio

    try:
        os.makedirs(run_dir, exist_ok=True)
    except OSError as e:
        from lmpc_jax.safeio import os_error_message

        if e.errno in safeio.ENVIRONMENT_ERRNOS:
            raise safeio.EnvironmentUnavailableError(
                os_error_message(e, run_dir, "creating")
            ) from None
        raise ValueError(f"--run-dir: {os_error_message(e, run_dir, 'creating')}") from None


def _train_locked(cfg: TrainConfig, log, cluster=None):
    import jax
    import jax.numpy as jnp

    from lmpc_jax import ars, behaviours, checkpoint, distributed, policy_file, safeio, tracks
    from lmpc_jax.robots import get_robot
    from lmpc_jax.world import sample as world_sample

    many = cluster is not None and cluster.count > 1
    main = cluster is None or cluster.is_main  # only process 0 writes the run folder
    if main:
        check_run(cfg, locked=True)  # again, under the lock: nothing changes the run now
    t_start = time.time()
    robot = behaviours.apply(get_robot(cfg.robot), cfg.behaviour)
    if cfg.init is not None:  # a fine-tune keeps its policy file's controller constants
        robot = dataclasses.replace(robot, controller=policy_file.load_policy(cfg.init).controller)
    backend = resolve_backend(cfg.backend)
    impl = "jax"
    if backend == "mjx":
        from lmpc_jax._mjx import resolve_impl

        impl = resolve_impl(cfg.mjx_impl)
    pool = tracks.track_pool(cfg.tracks)
    env = training_env(robot, cfg.tracks.terrain, backend, pool, impl)
    sample_worlds = world_sample.sampler(
        pool,
        cfg.tracks.start_range_m,
        cfg.world.pushes,
        env.nu,
        randomize_of(cfg, env),
        curriculum=cfg.curriculum.on,
    )
    hyper = ars.ARSHyper.create(cfg.lr, cfg.noise, cfg.top_frac)
    ckpt_dir = os.path.join(cfg.run_dir, "checkpoints")

    key = jax.random.PRNGKey(cfg.seed)
    t0 = time.time()
    state, start = None, 0
    if cfg.resume and main:
        restored, step = checkpoint.restore(
            ckpt_dir,
            seed_state_template(robot, cfg.ars.optimizer),
            log=_warn,
            set_aside_damaged=True,
        )
        if restored is None:
            log(f"no checkpoint in {ckpt_dir}: starting from the seed")
        else:
            state, start = restored, int(step)
            log(f"resumed {cfg.run_dir} at iteration {start}")
    say = _progress if cfg.progress else (lambda msg: None)
    if state is None:
        say(
            f"warming up: {cfg.warmup_rollouts} episodes of the seed policy for the "
            "observation statistics" + (" (compiling them first)..." if backend == "mjx" else "...")
        )
    if many:  # the others learn from process 0 whether and where it resumed
        start = int(distributed.broadcast(np.array([start], np.int32))[0])
    if state is None and not (many and start > 0):
        state = seed_state(env, robot, cfg, pool, key, backend)
    if many:  # every process goes on from process 0's state (restored or seeded)
        if state is None:
            template = seed_state_template(robot, cfg.ars.optimizer)
            state = jax.tree_util.tree_map(lambda a: jnp.zeros(a.shape, a.dtype), template)
        state = distributed.broadcast(state)
    # every check passed: now the run folder is written (by process 0 only)
    metrics_log = None
    if main:
        safeio.atomic_write(
            os.path.join(cfg.run_dir, "config.json"), json.dumps(_to_jsonable(cfg), indent=2)
        )
        metrics_log = MetricsLog(cfg.run_dir, start if cfg.resume else None)
    floor = jnp.asarray(robot.obs_std_floor, jnp.float32)
    step_fn = make_iteration(env, cfg, sample_worlds, floor, backend, cluster)
    writer = None
    if cfg.tensorboard and main:
        from tensorboardX import SummaryWriter

        writer = SummaryWriter(os.path.join(cfg.run_dir, "tb"))
    bar = None
    if cfg.progress and main:
        from tqdm.auto import tqdm

        bar = tqdm(total=cfg.iterations, initial=start, desc=f"ARS {robot.name}", unit="it")
    wall = float(metrics_log.rows[-1]["wall_s"]) if main and metrics_log.rows else 0.0
    t_setup = time.time() - t0
    log(
        f"training {robot.name} on the {backend} backend"
        + (f" ({impl} MJX)" if backend == "mjx" else "")
        + f" ({jax.default_backend()} JAX, "
        f"{jax.device_count()} device(s))"
    )
    if backend == "mjx" and start < cfg.iterations:
        say("compiling the MJX iteration (about 30-60 s on a CPU, less on a GPU)...")
    # the slope curriculum's limit (deg; inf without one), from the log when resuming
    cap = float(np.degrees(np.max(tracks.steepest(pool))))  # the pool's steepest track
    limit = curriculum.first_limit(cfg.curriculum, metrics_log.rows if main else (), cap)
    if many and cfg.curriculum.on:  # the others take process 0's (they have no log)
        limit = float(distributed.broadcast(np.array([limit], np.float64))[0])
    for it in range(start, cfg.iterations):
        if cluster is not None and distributed.preempted(it - start):
            # a SIGTERM reached some process; every process is here, at iteration `it`
            if main and it > start and checkpoint.latest_step(ckpt_dir) != it:
                checkpoint.save(ckpt_dir, state)
            raise safeio.Terminated(f"terminated (SIGTERM) at iteration {it}")
        t = time.time()
        if cfg.curriculum.on:
            hyper = hyper.replace(slope_limit=jnp.asarray(math.radians(limit), jnp.float32))
        state, m = step_fn(state, hyper)
        m = {k: float(v) for k, v in jax.device_get(m).items()}
        dt = time.time() - t
        wall += dt
        row = {
            "iteration": it + 1,
            "wall_s": round(wall, 3),
            "iter_s": round(dt, 3),
            **{k: round(v, 5) for k, v in m.items()},
            "env_steps_per_s": round(m["env_steps"] / dt, 1),
            "physics_steps_per_s": round(m["env_steps"] * robot.n_substeps / dt, 1),
        }
        if cfg.curriculum.on:
            row["slope_limit_deg"] = round(limit, 6)
            limit = curriculum.next_limit(cfg.curriculum, limit, row, cap)
        if not main:
            continue
        metrics_log.append(row)
        if writer is not None:
            for k, v in row.items():
                writer.add_scalar(k, v, it + 1)
        if bar is not None:
            bar.update(1)
            bar.set_postfix(
                R=f"{m['reward_policy']:.0f}",
                d=f"{m['distance_policy']:.2f}",
                falls=f"{m['falls_policy']:.2f}",
                sps=f"{row['env_steps_per_s']:.0f}",
            )
        else:
            log(
                f"iter {it + 1}: reward {m['reward_policy']:.1f} distance "
                f"{m['distance_policy']:.2f} m falls {m['falls_policy']:.2f} "
                f"({row['env_steps_per_s']:.0f} env-steps/s)"
            )
        if (it + 1) % cfg.checkpoint_every == 0 or it + 1 == cfg.iterations:
            checkpoint.save(ckpt_dir, state)
    if bar is not None:
        bar.close()
    if writer is not None:
        writer.close()
    if not main:
        log(f"process {cluster.index}: done (process 0 writes {cfg.run_dir})")
        return state, None
    if (cfg.iterations == 0 or start == cfg.iterations) and checkpoint.latest_step(ckpt_dir) != int(
        state.iteration
    ):
        checkpoint.save(ckpt_dir, state)
    params = jax.tree_util.tree_map(np.asarray, state.params)
    meta = {
        "iterations": int(state.iteration),
        "seed": cfg.seed,
        "lr": cfg.lr,
        "noise": cfg.noise,
        "top_frac": cfg.top_frac,
        "n_directions": cfg.ars.n_directions,
        "tracks_per_direction": cfg.ars.tracks_per_direction,
        "episode_seconds": cfg.ars.episode_seconds,
        "training_slopes_deg": list(cfg.tracks.slopes_deg),
        **(
            {"curriculum": dataclasses.asdict(cfg.curriculum), "final_slope_limit_deg": limit}
            if cfg.curriculum.on
            else {}
        ),
        "train_wall_s": round(wall, 1),
        "setup_s": round(t_setup, 1),
        "run_dir": cfg.run_dir,
        "behaviour": cfg.behaviour,
    }
    path, _ = policy_file.save_policy(
        os.path.join(cfg.run_dir, "policy.json"),
        robot,
        params,
        name=os.path.basename(os.path.normpath(cfg.run_dir)),
        meta=meta,
        model=env.model,
    )
    if cfg.export:
        with safeio.writing("--export", cfg.export):  # one line naming --export, its path
            path, _ = policy_file.save_policy(cfg.export, robot, params, meta=meta, model=env.model)
    check = None
    if cfg.validation_episodes > 0:
        from lmpc_jax import policy

        seed_params = policy.seed_params(robot)
        check = {
            k: validation_check(cfg, robot, p)
            for k, p in (("seed", seed_params), ("final", params))
        }
    log(summary(cfg, metrics_log.rows, path, time.time() - t_start, check))
    return state, path
