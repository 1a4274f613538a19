"""Statistical evaluation: N episodes of one policy, each in its own seeded world, batched.

    from lmpc_jax import stats
    res = stats.evaluate_many(robot, params, n=200, seed=0, seconds=20,
                              random_tracks=(10.0, 1.0, 3.0))    # or track="0:1,11:3,0:3"
    res["success_rate"], res["success_ci95"], res["mean_distance_m"]

Worlds. Episode i of seed S (i = 0 .. n-1) gets its own random streams,
`numpy.random.default_rng([S, i, stream])`: stream 0 draws its initial joint offsets
(`world.start.seeded_joint_noise([S, i, 0])`), stream 1 its random track (with
`random_tracks`); stream 2 its draw of the randomised world (`randomize`: a preset name,
a JSON file or a spec dict, `lmpc_jax.world.randomize`).
A world depends only on (S, i), never on n or on the batch it runs in, so the first k
episodes of n = 100 are the episodes of n = k.

Random tracks (`RandomTracks`, CLI `--tracks random:SLOPE_MAX_DEG:SEG_MIN_M:SEG_MAX_M`): a
1 m flat run-up, then segments with slopes uniform in [-SLOPE_MAX, SLOPE_MAX] deg and
lengths uniform in [SEG_MIN, SEG_MAX] m (one slope, then one length, per segment) until
they cover COVER_SPEED_MPS x seconds + COVER_MARGIN_M of track (far more than either robot
walks), capped at terrain.MAX_SEGMENTS segments and terrain.MAX_TRACK_LENGTH_M metres (a
segment that would cross that length is cut there); flat beyond the last segment. With
very short segments and long walks the 64-segment cap can end a track before the walk.

Episodes run batched: MuJoCo C as `episode.cpu.Episodes.run` over a mujoco.batch of up to
C_CHUNK simulations per call (memory bounded whatever n), MJX as one jitted, vmapped
`episode.mjx.batched` call per MJX_CHUNK episodes (one call for n <= MJX_CHUNK). Every
episode's track is padded to the same segment count (fixed by the spec and the length of
the walk, not by n), so the results of an episode do not depend on its neighbours.

Success = the episode walked the whole time without falling (no other condition, e.g. on
the distance). The summary (`summarize`) has the single-run keys of `evaluate.evaluate`
as means over the episodes (`fell`: whether any episode fell), plus the episode count,
seed, success rate with its 95 % Wilson score interval, falls, and the distance's mean,
sample std and 95 % normal-approximation interval of the mean.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

import numpy as np

from lmpc_jax import terrain
from lmpc_jax.evaluate import BACKENDS, EVAL_METRICS, check_seconds
from lmpc_jax.world.pushes import MAX_PUSHES, push_rows
from lmpc_jax.world.start import seeded_joint_noise
from lmpc_jax.world.terrain_window import robot_bodies

#: most episodes one evaluation runs
MAX_EPISODES = 100_000
#: MuJoCo C simulations per `Episodes.run` call (bounds memory for large n)
C_CHUNK = 256
#: MJX episodes per jitted, vmapped call
MJX_CHUNK = 4096
#: random tracks: flat run-up (m) and the walk they must cover (speed m/s x s + margin m)
RUN_UP_M = 1.0
COVER_SPEED_MPS = 2.0
COVER_MARGIN_M = 5.0
#: the smallest rise=M of a random-track spec (m): its stairs rise M/2..M, never less than
#: terrain.MIN_RISE_M
MIN_RISE_MAX_M = 2 * terrain.MIN_RISE_M
#: the random streams of an episode: default_rng([seed, i, stream])
STREAM_JOINTS, STREAM_TRACK, STREAM_RANDOMIZE = 0, 1, 2

_SPEC_FORM = "random:SLOPE_MAX_DEG:SEG_MIN_M:SEG_MAX_M[:KEY=VALUE...]"
_KEYS_HELP = "keys: stairs=P, rough=P, roll=DEG, rise=M, run=M, steps=N, amp=M"
_NUM_RE = re.compile(r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?", re.ASCII)
_WS = " \t\n\r\f\v"
#: the optional keys of a random-track spec: RandomTracks field, default
_MIX_KEYS = {
    "stairs": ("stairs_share", 0.0),
    "rough": ("rough_share", 0.0),
    "roll": ("roll_max_deg", 0.0),
    "rise": ("rise_max_m", 0.04),
    "run": ("run_m", 0.3),
    "steps": ("steps_max", 10),
    "amp": ("amplitude_m", 0.02),
}
#: each part of a random-track spec, by RandomTracks field: its name in a refusal, the
#: range it allows and what the refusal says is allowed
_SEGMENTS_OK = (
    f"use {terrain.MIN_SEGMENT_M:g} <= SEG_MIN_M <= SEG_MAX_M <= {terrain.MAX_TRACK_LENGTH_M:g} m"
)
_SHARE_OK = "use a share 0 <= P <= 1 (stairs + rough <= 1)"
_PARTS = {
    "slope_max_deg": ("SLOPE_MAX_DEG ", 0.0, terrain.MAX_SLOPE_DEG),
    "seg_min_m": ("SEG_MIN_M ", terrain.MIN_SEGMENT_M, terrain.MAX_TRACK_LENGTH_M),
    "seg_max_m": ("SEG_MAX_M ", terrain.MIN_SEGMENT_M, terrain.MAX_TRACK_LENGTH_M),
    "stairs_share": ("stairs=", 0.0, 1.0),
    "rough_share": ("rough=", 0.0, 1.0),
    "roll_max_deg": ("roll=", 0.0, terrain.MAX_ROLL_DEG),
    "rise_max_m": ("rise=", MIN_RISE_MAX_M, terrain.MAX_RISE_M),
    "run_m": ("run=", terrain.MIN_RUN_M, terrain.MAX_RUN_M),
    "steps_max": ("steps=", 1, terrain.MAX_STEPS),
    "amplitude_m": ("amp=", 0.0, terrain.MAX_ROUGH_M),
}
_OK = {
    "slope_max_deg": f"use 0 <= SLOPE_MAX_DEG <= {terrain.MAX_SLOPE_DEG:g} deg",
    "seg_min_m": _SEGMENTS_OK,
    "seg_max_m": _SEGMENTS_OK,
    "stairs_share": _SHARE_OK,
    "rough_share": _SHARE_OK,
    "roll_max_deg": (
        f"use 0 <= DEG <= {terrain.MAX_ROLL_DEG:g} (cross-slopes of slope segments within +-DEG)"
    ),
    "rise_max_m": (
        f"use {MIN_RISE_MAX_M:g} <= M <= {terrain.MAX_RISE_M:g} m (stair rises of M/2..M)"
    ),
    "run_m": f"use {terrain.MIN_RUN_M:g} <= M <= {terrain.MAX_RUN_M:g} m (the stairs' treads)",
    "steps_max": f"use an integer 1 <= N <= {terrain.MAX_STEPS} (most steps of one stairs)",
    "amplitude_m": f"use 0 <= M <= {terrain.MAX_ROUGH_M:g} m (the rough ground's amplitude)",
}


def _refusal(v: dict, typed: dict | None = None) -> str | None:
    """Why the RandomTracks fields `v` (name -> value) are not allowed, naming the part of
    the spec, its value (as `typed` has it, else its repr) and what it allows; None when
    they are."""
    show = {f: repr(x) for f, x in v.items()} | (typed or {})
    for f, (name, lo, hi) in _PARTS.items():
        x = v[f]
        ok = isinstance(x, (int, float)) and math.isfinite(x) and lo <= x <= hi
        if not ok or (f == "steps_max" and not float(x).is_integer()):
            return f"{name}{show[f]} is not allowed; {_OK[f]}"
    if v["seg_max_m"] < v["seg_min_m"]:
        return (
            f"SEG_MAX_M {show['seg_max_m']} is below SEG_MIN_M {show['seg_min_m']}; {_SEGMENTS_OK}"
        )
    if v["stairs_share"] + v["rough_share"] > 1.0:
        return (
            f"stairs={show['stairs_share']} + rough={show['rough_share']} is not allowed; "
            "the shares sum to at most 1"
        )
    if v["rough_share"] > 0.0 and v["seg_max_m"] < terrain.ROUGH_FACET_M:
        return (
            f"rough={show['rough_share']} needs SEG_MAX_M >= {terrain.ROUGH_FACET_M:g} m (rough "
            f"ground is facets of {terrain.ROUGH_FACET_M:g} m), not {show['seg_max_m']}"
        )
    return None


class RandomTrackSpecError(terrain.TrackSpecError):
    """A malformed or out-of-range random-track specification."""


@dataclass(frozen=True)
class RandomTracks:
    """Random tracks: slopes uniform in +-slope_max_deg, lengths in [seg_min_m, seg_max_m]
    (see the module docstring); optionally a mix of segment types: each segment is stairs
    with probability stairs_share (1..steps_max steps of a rise of 0.5..1 x rise_max_m up
    or down, treads of run_m), rough ground with probability rough_share (a length in the
    segment range, amplitude_m), else a slope (with a cross-slope uniform in
    +-roll_max_deg). Without a mix the draws are exactly those of plain random tracks."""

    slope_max_deg: float
    seg_min_m: float
    seg_max_m: float
    stairs_share: float = 0.0
    rough_share: float = 0.0
    roll_max_deg: float = 0.0
    rise_max_m: float = 0.04
    run_m: float = 0.3
    steps_max: int = 10
    amplitude_m: float = 0.02

    def __post_init__(self):
        why = _refusal(vars(self))
        if why is not None:
            raise RandomTrackSpecError(f"--tracks {self.spec()!r}: {why}")

    @property
    def mixed(self) -> bool:
        return self.stairs_share > 0 or self.rough_share > 0 or self.roll_max_deg > 0

    def spec(self) -> str:
        out = f"random:{self.slope_max_deg:g}:{self.seg_min_m:g}:{self.seg_max_m:g}"
        for key, (name, default) in _MIX_KEYS.items():
            v = getattr(self, name)
            if v != default:
                out += f":{key}={v:g}"
        return out

    def cover_m(self, seconds: float) -> float:
        """Track length (m) the segments must reach for a walk of `seconds`."""
        return min(COVER_SPEED_MPS * float(seconds) + COVER_MARGIN_M, terrain.MAX_TRACK_LENGTH_M)

    def n_segments(self, seconds: float) -> int:
        """Most segments a track for `seconds` can have (run-up included): the padded
        segment count of every episode's track."""
        need = math.ceil(max(self.cover_m(seconds) - RUN_UP_M, 0.0) / self.seg_min_m) + 1
        if not self.mixed:
            return int(min(terrain.MAX_SEGMENTS, max(need, 2)))
        # stairs: two pieces (riser, tread) per run; rough: one per facet
        shortest = min(self.seg_min_m, self.run_m / 2, terrain.ROUGH_FACET_M)
        need = math.ceil(max(self.cover_m(seconds) - RUN_UP_M, 0.0) / shortest) + 2
        return int(min(terrain.MAX_PIECES, need + 2 * self.steps_max))

    def sample(self, rng: np.random.Generator, seconds: float) -> terrain.Track:
        """One random track for a walk of `seconds`, drawn from `rng`."""
        cover, k_max = self.cover_m(seconds), self.n_segments(seconds)
        if self.mixed:
            return self._sample_mixed(rng, cover, k_max)
        segs, total = [(0.0, RUN_UP_M)], RUN_UP_M
        while total < cover and len(segs) < k_max:
            slope = float(rng.uniform(-self.slope_max_deg, self.slope_max_deg)) + 0.0
            length = float(rng.uniform(self.seg_min_m, self.seg_max_m))
            length = min(length, terrain.MAX_TRACK_LENGTH_M - total)
            segs.append((slope, length))
            total += length
        return terrain.Track(tuple(segs))

    def _sample_mixed(self, rng, cover, k_max) -> terrain.Track:
        segs, rolls, total = [(0.0, RUN_UP_M)], [0.0], RUN_UP_M
        while total < cover:
            u = float(rng.uniform())
            if u < self.stairs_share:
                n = int(rng.integers(1, self.steps_max + 1))
                rise = (
                    float(rng.choice([-1.0, 1.0])) * self.rise_max_m * float(rng.uniform(0.5, 1.0))
                )
                new = terrain.stairs_segments(n, rise, self.run_m)
                length = n * (abs(rise) + self.run_m)
            elif u < self.stairs_share + self.rough_share:
                length = max(float(rng.uniform(self.seg_min_m, self.seg_max_m)), 0.25)
                seed = int(rng.integers(0, 2**31))
                new = terrain.rough_segments(length, self.amplitude_m, seed)
            else:
                slope = float(rng.uniform(-self.slope_max_deg, self.slope_max_deg)) + 0.0
                length = float(rng.uniform(self.seg_min_m, self.seg_max_m))
                roll = 0.0
                if self.roll_max_deg > 0:
                    roll = float(rng.uniform(-self.roll_max_deg, self.roll_max_deg)) + 0.0
                new, rolls_new = [(slope, length)], [roll]
            if len(new) > 1 or u < self.stairs_share + self.rough_share:
                rolls_new = [0.0] * len(new)
            if len(segs) + len(new) > k_max or total + length > terrain.MAX_TRACK_LENGTH_M:
                break
            segs += new
            rolls += rolls_new
            total += length
        has_roll = any(r != 0.0 for r in rolls)
        return terrain.Track(tuple(segs), tuple(rolls) if has_roll else ())


def parse_random_tracks(spec: str, where: str = "--tracks") -> RandomTracks:
    """`"random:SLOPE_MAX_DEG:SEG_MIN_M:SEG_MAX_M[:KEY=VALUE...]"` -> RandomTracks
    (RandomTrackSpecError otherwise: one line, `where` and the spec, naming the bad part
    and what it allows)."""

    def refuse(why: str):
        raise RandomTrackSpecError(f"{where} {spec!r}: {why}")

    head, *rest = spec.split(":") if isinstance(spec, str) else ("",)
    if head.strip(_WS) != "random":
        refuse(f"expected {_SPEC_FORM}")
    nums = [t.strip(_WS) for t in rest[:3]]
    if len(nums) < 3 or any("=" in t for t in nums):
        n = next((i for i, t in enumerate(nums) if "=" in t), len(nums))
        refuse(f"expected 3 numbers after 'random:', not {n} ({_SPEC_FORM})")
    v, typed = {f: d for f, d in _MIX_KEYS.values()}, {}
    for f, tok in zip(("slope_max_deg", "seg_min_m", "seg_max_m"), nums, strict=True):
        if not _NUM_RE.fullmatch(tok):
            refuse(f"{_PARTS[f][0]}{tok!r} is not a number; {_OK[f]}")
        v[f], typed[f] = float(tok), tok
    given = set()
    for item in rest[3:]:
        key, eq, tok = (t.strip(_WS) for t in item.partition("="))
        if not eq:
            refuse(f"{item.strip(_WS)!r} is not KEY=VALUE; {_KEYS_HELP}")
        if key not in _MIX_KEYS:
            refuse(f"key {key!r} is unknown; {_KEYS_HELP}")
        if key in given:
            refuse(f"key {key!r} is given twice")
        given.add(key)
        f = _MIX_KEYS[key][0]
        if not _NUM_RE.fullmatch(tok):
            refuse(f"{key}={tok!r} is not a number; {_OK[f]}")
        v[f], typed[f] = float(tok), tok
    why = _refusal(v, typed)
    if why is not None:
        refuse(why)
    return RandomTracks(**{**v, "steps_max": int(v["steps_max"])})


def as_random_tracks(random_tracks) -> RandomTracks | None:
    """RandomTracks from a RandomTracks, a (slope_max, seg_min, seg_max) tuple or a spec."""
    if random_tracks is None or isinstance(random_tracks, RandomTracks):
        return random_tracks
    if isinstance(random_tracks, str):
        return parse_random_tracks(random_tracks)
    return RandomTracks(*(float(v) for v in random_tracks))


def wilson_interval(successes: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """Wilson score interval (low, high) of a binomial proportion successes / n (z = 1.96:
    95 %); (0, 1) for n = 0."""
    if n < 0 or not 0 <= successes <= n:
        raise ValueError(f"wilson_interval needs 0 <= successes <= n, got {successes}/{n}")
    if n == 0:
        return 0.0, 1.0
    p, z2 = successes / n, z * z
    denom = 1.0 + z2 / n
    centre = (p + z2 / (2 * n)) / denom
    half = z / denom * math.sqrt(p * (1 - p) / n + z2 / (4 * n * n))
    return max(0.0, centre - half), min(1.0, centre + half)


def check_episodes(n) -> int:
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or not 1 <= n <= MAX_EPISODES:
        raise ValueError(f"--episodes {n!r} must be an integer in [1, {MAX_EPISODES}]")
    return int(n)


def check_seed(seed) -> int:
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"--seed {seed!r} must be an integer >= 0")
    return int(seed)


# ---- worlds ---------------------------------------------------------------------------


def episode_rng(seed: int, i: int, stream: int) -> np.random.Generator:
    """The generator of episode i's `stream` (STREAM_JOINTS, STREAM_TRACK, ...)."""
    return np.random.default_rng([int(seed), int(i), int(stream)])


def episode_joint_noise(seed: int, i: int, nu: int) -> np.ndarray:
    """Initial joint offsets (nu,) of episode i (rad): `seeded_joint_noise` of the seed
    [seed, i, STREAM_JOINTS] (so `evaluate.evaluate(..., seed=[seed, i, 0])` is episode i
    on its own)."""
    return seeded_joint_noise([int(seed), int(i), STREAM_JOINTS], nu)


def episode_track(seed: int, i: int, seconds: float, track=None, random_tracks=None):
    """The track of episode i: `track` itself, or its own random track."""
    rt = as_random_tracks(random_tracks)
    if rt is None:
        return terrain.parse_track(track) if isinstance(track, str) else track
    return rt.sample(episode_rng(seed, i, STREAM_TRACK), seconds)


def _scenario(track, random_tracks, seconds):
    """(fixed Track or None, RandomTracks or None, padded segment count)."""
    if (track is None) == (random_tracks is None):
        raise ValueError("give exactly one of track and random_tracks")
    rt = as_random_tracks(random_tracks)
    if rt is not None:
        return None, rt, rt.n_segments(seconds)
    track = terrain.parse_track(track) if isinstance(track, str) else track
    return track, None, len(track.segments)


def episode_tracks(seed: int, indices, seconds: float, track=None, random_tracks=None) -> dict:
    """Stacked track breakpoints (n, K+1) of the episodes `indices` of `seed`, padded to
    the spec's segment count (`episode_worlds`' "track")."""
    fixed, rt, k = _scenario(track, random_tracks, seconds)
    tracks = [
        fixed if rt is None else rt.sample(episode_rng(seed, int(i), STREAM_TRACK), seconds)
        for i in indices
    ]
    return terrain.stack_tracks(tracks, k)


def episode_worlds(
    nu: int,
    seed: int,
    indices,
    seconds: float,
    track=None,
    random_tracks=None,
    pushes=(),
    randomize=None,
    push_rows_n: int | None = None,
    dt: float | None = None,
    n_body: int | None = None,
) -> dict:
    """Stacked worlds of the episodes `indices` of `seed` (as `episode.mjx` / `episode.cpu`
    take them): track breakpoints (n, K+1) padded to the spec's segment count, joint_noise
    (n, nu), and pushes (n, P, 4) when there are any (P = push_rows_n or len(pushes)).

    randomize: a validated spec (`world.randomize.load`): adds "rand", each episode's draw
    from its stream 2 (dt: control period, n_body: the model's bodies).
    """
    idx = [int(i) for i in indices]
    worlds = {
        "track": episode_tracks(seed, idx, seconds, track, random_tracks),
        "joint_noise": np.stack([episode_joint_noise(seed, i, nu) for i in idx]),
    }
    pushes = tuple(pushes)
    if pushes or push_rows_n is not None:
        rows = push_rows(pushes, push_rows_n)
        worlds["pushes"] = np.broadcast_to(rows, (len(idx),) + rows.shape).copy()
    if randomize:
        from lmpc_jax.world.randomize import sample_numpy

        rngs = [episode_rng(seed, i, STREAM_RANDOMIZE) for i in idx]
        worlds["rand"] = sample_numpy(randomize, rngs, dt, n_body)
    return worlds


# ---- episodes -------------------------------------------------------------------------


def run_episodes(
    robot,
    params,
    n: int,
    seed: int,
    seconds: float,
    track=None,
    random_tracks=None,
    pushes=(),
    backend: str = "mujoco",
    randomize=None,
    chunk: int | None = None,
    terrain_mode: str = "patches",
) -> dict:
    """Per-episode results of episodes 0 .. n-1 of `seed` (numpy, shape (n,)): fell
    (bool), time_s, distance_m, mean_speed_mps, max_abs_pitch_deg, max_abs_roll_deg;
    plus "dt" (s, the control step). chunk: episodes per batched call (default C_CHUNK
    in MuJoCo C, MJX_CHUNK in MJX). terrain_mode: "patches" (support patches under the
    feet) or "geometry" (the track's real pieces, every body colliding:
    `world.terrain_window`)."""
    if backend not in BACKENDS:
        raise ValueError(f"backend {backend!r} is unknown; choose one of: {', '.join(BACKENDS)}")
    n, seed, seconds = check_episodes(n), check_seed(seed), check_seconds(seconds)
    pushes = tuple(pushes)
    _scenario(track, random_tracks, seconds)  # checks the scenario before any work
    from lmpc_jax.world.randomize import load

    randomize = load(randomize)
    if terrain_mode not in ("patches", "geometry"):
        raise ValueError(f"terrain {terrain_mode!r} is not allowed; use patches or geometry")
    runner = _run_mjx if backend == "mjx" else _run_cpu
    default = MJX_CHUNK if backend == "mjx" else C_CHUNK
    chunk = default if chunk is None else max(1, int(chunk))
    world_kw = {"track": track, "random_tracks": random_tracks, "pushes": pushes}
    out, dt = runner(robot, params, n, seed, seconds, chunk, world_kw, randomize, terrain_mode)
    steps = out["steps"].astype(np.int64)
    t = steps * dt
    dist = out["distance"].astype(np.float64)
    return {
        "fell": out["fell"].astype(bool),
        "time_s": t,
        "distance_m": dist,
        "mean_speed_mps": np.where(t > 0, dist / np.where(t > 0, t, 1.0), 0.0),
        "max_abs_pitch_deg": np.degrees(out["max_abs_pitch"].astype(np.float64)),
        "max_abs_roll_deg": np.degrees(out["max_abs_roll"].astype(np.float64)),
        "dt": dt,
    }


def _chunks(n: int, size: int):
    for lo in range(0, n, size):
        yield np.arange(lo, min(n, lo + size))


def _concat(parts):
    return {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}


def _run_cpu(robot, params, n, seed, seconds, chunk, world_kw, randomize, terrain_mode):
    from lmpc_jax.episode.cpu import Episodes

    eps = Episodes(robot, terrain=terrain_mode)
    n_steps = max(1, int(round(seconds / eps.dt)))
    p1 = {k: np.asarray(v, np.float64) for k, v in params.items()}
    parts = []
    for idx in _chunks(n, chunk):
        worlds = episode_worlds(
            eps.nu,
            seed,
            idx,
            seconds,
            randomize=randomize,
            dt=eps.dt,
            n_body=robot_bodies(eps.model),
            **world_kw,
        )
        p = {k: np.broadcast_to(v, (len(idx),) + v.shape) for k, v in p1.items()}
        out = eps.run(p, worlds, n_steps, EVAL_METRICS)
        parts.append({k: np.asarray(out[k]) for k in ("fell", *EVAL_METRICS)})
    return _concat(parts), eps.dt


def _run_mjx(robot, params, n, seed, seconds, chunk, world_kw, randomize, terrain_mode):
    import jax
    import jax.numpy as jnp

    from lmpc_jax.env import LmpcEnv
    from lmpc_jax.episode import mjx as episode

    pushes = world_kw["pushes"]
    if len(pushes) > MAX_PUSHES:
        raise ValueError(f"the mjx backend takes at most {MAX_PUSHES} pushes, got {len(pushes)}")
    if terrain_mode == "patches":
        env = LmpcEnv.create(robot)
    else:  # boxes enough for the shortest pieces of all the episodes' tracks
        tracks = episode_tracks(
            seed, range(n), seconds, world_kw.get("track"), world_kw.get("random_tracks")
        )
        env = LmpcEnv.create_geometry(robot, tracks=tracks)
    n_steps = max(1, int(round(seconds / env.dt)))
    p = jax.tree_util.tree_map(lambda x: jnp.asarray(x, jnp.float32), params)
    run = jax.jit(
        lambda p, w: episode.batched(env, p, w, n_steps, EVAL_METRICS, shared_params=True)
    )
    size = min(chunk, n)
    parts = []
    for idx in _chunks(n, size):
        # the last chunk is padded (repeating its last episode) so one compilation serves all
        padded = np.concatenate([idx, np.full(size - len(idx), idx[-1])])
        w = episode_worlds(
            env.nu,
            seed,
            padded,
            seconds,
            randomize=randomize,
            push_rows_n=MAX_PUSHES,
            dt=env.dt,
            n_body=robot_bodies(env.model),
            **world_kw,
        )
        out = jax.device_get(run(p, jax.tree_util.tree_map(jnp.asarray, w)))
        parts.append({k: np.asarray(out[k])[: len(idx)] for k in ("fell", *EVAL_METRICS)})
    return _concat(parts), float(env.dt)


# ---- the summary ----------------------------------------------------------------------


def summarize(robot, backend: str, episodes: dict, seed: int, z: float = 1.96) -> dict:
    """The summary of `run_episodes` results (see the module docstring for the keys)."""
    fell = np.asarray(episodes["fell"], bool)
    n = int(fell.size)
    falls = int(fell.sum())
    dist = np.asarray(episodes["distance_m"], np.float64)
    std = float(dist.std(ddof=1)) if n > 1 else 0.0
    mean_d = float(dist.mean())
    half = z * std / math.sqrt(n)
    lo, hi = wilson_interval(n - falls, n, z)

    def mean(key, digits):
        return round(float(np.mean(episodes[key])), digits)

    return {
        "robot": robot.name,
        "backend": backend,
        "fell": falls > 0,
        "time_s": mean("time_s", 4),
        "distance_m": round(mean_d, 4),
        "mean_speed_mps": mean("mean_speed_mps", 4),
        "max_abs_pitch_deg": mean("max_abs_pitch_deg", 3),
        "max_abs_roll_deg": mean("max_abs_roll_deg", 3),
        "episodes": n,
        "seed": int(seed),
        "success_rate": round((n - falls) / n, 6),
        "success_ci95": [round(lo, 6), round(hi, 6)],
        "falls": falls,
        "mean_distance_m": round(mean_d, 4),
        "distance_std_m": round(std, 4),
        "mean_distance_ci95_m": [round(mean_d - half, 4), round(mean_d + half, 4)],
    }


def evaluate_many(
    robot,
    params,
    n: int,
    seed: int,
    seconds: float,
    track=None,
    random_tracks=None,
    pushes=(),
    backend: str = "mujoco",
    randomize=None,
    chunk: int | None = None,
    terrain_mode: str = "patches",
) -> dict:
    """Statistics of n episodes of `params` (see the module docstring): exactly one of
    `track` (Track or spec string: every episode on it) and `random_tracks` (RandomTracks,
    (slope_max_deg, seg_min_m, seg_max_m) or "random:..." spec: one random track per
    episode); `pushes` (tuple of Push) act in every episode; terrain_mode as in
    `run_episodes`. Adds "track" (the spec) and, with real geometry, "terrain"."""
    res = run_episodes(
        robot,
        params,
        n,
        seed,
        seconds,
        track,
        random_tracks,
        pushes,
        backend,
        randomize,
        chunk,
        terrain_mode,
    )
    out = summarize(robot, backend, res, seed)
    rt = as_random_tracks(random_tracks)
    out["track"] = rt.spec() if rt is not None else _scenario(track, None, seconds)[0].spec()
    if terrain_mode != "patches":  # (the default's output keeps its keys)
        out["terrain"] = terrain_mode
    return out
