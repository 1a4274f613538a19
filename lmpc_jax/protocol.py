"""The evaluation protocol: which seeds may be used for what (train / tune / test).

Every random scenario of this project comes from a seed, so the scenario sets are split
by seed, and a seed's set fixes what it may be used for:

TRAIN (`TRAIN_SEEDS`: 0 .. 999)
    What training samples: the jax PRNG seed of a run (`train.TrainConfig.seed`, which
    draws the ARS directions, the tracks taken from the pool, start positions, pushes and
    randomised worlds) and the numpy seed of the training track pool
    (`tracks.TrackConfig.seed`, default `TRACK_POOL_SEED`). Evaluations with these seeds
    are in-sample.
TUNE (`TUNE_SEEDS`: 1000 .. 8999; the canonical one `TUNE_SEED` = 1001)
    The evaluation seeds (`stats.evaluate_many(..., seed=)`, `lmpc evaluate --episodes N
    --seed S`) of every choice that is made by looking at results: controller constants,
    hyperparameters (learning rate, noise, directions, curricula, randomisation ranges),
    and which run, PRNG seed or checkpoint is shipped. Figures made with these seeds are
    in-sample too (the choices were fitted to them).
TEST (`TEST_SEEDS`: 9000 and above; the canonical one `TEST_SEED` = 9001)
    Held-out evaluation seeds: they are only ever used to report, never to choose. A
    figure presented as held-out must use one of them (`assert_held_out`), and once a
    test result has been looked at, nothing it could change (constants, hyperparameters,
    the shipped run) may be changed because of it without moving to a fresh test seed and
    saying so.

Rules, in short: train on TRAIN, choose on TUNE, report on TEST. The hand-made fixed
scenarios of the experiments (acceptance tracks, the paper's pushes, slope sweeps) are not
seeded and are in-sample when they were used to tune (as Digit's controller constants
were), which the README must say next to each such figure.

The seed numbers of an evaluation (`stats`: episode i of seed S draws from
`numpy.random.default_rng([S, i, stream])`) and of training (jax PRNG keys, the pool's
`default_rng(seed)`) are different generators, so the sets are disjoint by construction;
the ranges keep them apart by number as well, so that a seed's role is read off its value.
"""

from __future__ import annotations

import numbers

#: seeds of training: TrainConfig.seed (jax PRNG) and TrackConfig.seed (numpy track pool)
TRAIN_SEEDS = range(0, 1000)
#: the numpy seed of the training track pool (tracks.TrackConfig.seed's default)
TRACK_POOL_SEED = 0
#: evaluation seeds of every choice (constants, hyperparameters, the run/seed shipped)
TUNE_SEEDS = range(1000, 9000)
TUNE_SEED = 1001
#: held-out evaluation seeds: reported, never used for a choice (no upper bound)
TEST_SEED_MIN = 9000
TEST_SEED = 9001

TRAIN, TUNE, TEST = "train", "tune", "test"


class ProtocolError(ValueError):
    """A seed used outside its set (e.g. a tuning seed for a held-out figure)."""


def _check(seed) -> int:
    if isinstance(seed, bool) or not isinstance(seed, numbers.Integral) or seed < 0:
        raise ProtocolError(f"seed {seed!r} must be an integer >= 0")
    return int(seed)


def role(seed) -> str:
    """The set of `seed`: "train", "tune" or "test"."""
    seed = _check(seed)
    if seed in TRAIN_SEEDS:
        return TRAIN
    if seed in TUNE_SEEDS:
        return TUNE
    return TEST


def train_seeds(n: int = 1) -> list[int]:
    """The first n training PRNG seeds (TrainConfig.seed)."""
    if not 0 < n <= len(TRAIN_SEEDS):
        raise ProtocolError(f"n={n!r} must be in [1, {len(TRAIN_SEEDS)}]")
    return list(TRAIN_SEEDS[:n])


def tune_seed() -> int:
    """The evaluation seed of every choice (TUNE_SEED)."""
    return TUNE_SEED


def test_seed() -> int:
    """The held-out evaluation seed of reported figures (TEST_SEED)."""
    return TEST_SEED


test_seed.__test__ = False  # not a pytest test


def is_held_out(seed) -> bool:
    """True when `seed` is a TEST seed."""
    return role(seed) == TEST


def assert_held_out(seed, what: str = "a held-out figure") -> int:
    """`seed` when it is a TEST seed; ProtocolError (one line) for a TRAIN or TUNE seed."""
    r = role(seed)
    if r != TEST:
        raise ProtocolError(
            f"seed {seed} is a {r.upper()} seed ({describe_range(r)}): {what} needs a held-out "
            f"TEST seed (>= {TEST_SEED_MIN}, e.g. {TEST_SEED})"
        )
    return int(seed)


def describe_range(r: str) -> str:
    if r == TRAIN:
        return f"{TRAIN_SEEDS.start}..{TRAIN_SEEDS.stop - 1}, used by training"
    if r == TUNE:
        return f"{TUNE_SEEDS.start}..{TUNE_SEEDS.stop - 1}, used for tuning choices"
    return f">= {TEST_SEED_MIN}, held out"


def note(seed) -> str:
    """A sentence for a results file: the seed's set and what that means for its figures."""
    r = role(seed)
    if r == TEST:
        return (
            f"seed {seed} is a held-out TEST seed (>= {TEST_SEED_MIN}): never used for "
            "training or for any choice (constants, hyperparameters, shipped run)"
        )
    return (
        f"seed {seed} is a {r.upper()} seed ({describe_range(r)}): these figures are "
        "in-sample, not held-out"
    )


def summary(seed) -> dict:
    """The protocol facts of an evaluation seed, for a results JSON."""
    r = role(seed)
    return {"seed": int(seed), "set": r, "held_out": r == TEST, "note": note(seed)}
