"""The slope curriculum: the sampler honours the limit, the limit widens on success only,
its levels are logged and a resumed run goes on with the same levels and the same M."""

import json
import math

import jax
import numpy as np
import pytest

from lmpc_jax import curriculum, tracks
from lmpc_jax.curriculum import CurriculumConfig


def _pool():
    return tracks.track_pool(tracks.TrackConfig(slopes_deg=(5.0, 10.0, 20.0), variants=2))


def test_sampler_draws_only_tracks_within_the_limit():
    pool = _pool()
    steep = np.degrees(tracks.steepest(pool))
    np.testing.assert_allclose(sorted(set(np.round(steep, 6))), [5.0, 10.0, 20.0])
    key = jax.random.PRNGKey(3)
    for limit_deg, allowed in ((12.0, {5.0, 10.0}), (5.0, {5.0}), (1.0, {5.0}), (90.0, None)):
        got = tracks.sample_tracks(key, pool, (400,), (0.0, 0.0), math.radians(limit_deg))
        drawn = set(np.round(np.degrees(np.max(np.abs(np.asarray(got["slope"])), -1)), 3))
        # below the gentlest track: the gentlest are drawn, never nothing
        assert drawn == (allowed or {5.0, 10.0, 20.0}), (limit_deg, drawn)


def test_sampler_without_a_limit_draws_as_before():
    pool = _pool()
    key = jax.random.PRNGKey(11)
    got = tracks.sample_tracks(key, pool, (3, 4), (-1.0, 1.0))
    k1, k2 = jax.random.split(key)
    idx = np.asarray(jax.random.randint(k1, (3, 4), 0, pool["x"].shape[0]))
    np.testing.assert_array_equal(np.asarray(got["slope"]), pool["slope"][idx].astype(np.float32))


def test_limit_widens_only_after_a_successful_iteration():
    cfg = CurriculumConfig(start_deg=6.0, step_deg=3.0, success=0.8)
    assert curriculum.first_limit(cfg) == 6.0
    assert curriculum.next_limit(cfg, 6.0, {"falls_perturbed": 0.2}) == 9.0  # 0.8 succeed
    assert curriculum.next_limit(cfg, 6.0, {"falls_perturbed": 0.25}) == 6.0
    assert curriculum.next_limit(cfg, 89.0, {"falls_perturbed": 0.0}) == 90.0
    assert curriculum.next_limit(cfg, 19.0, {"falls_perturbed": 0.0}, cap_deg=20.0) == 20.0
    # a resumed run: the last logged level, widened or not by its outcome
    rows = [{"slope_limit_deg": 6.0, "falls_perturbed": 0.0}]
    held = rows + [{"slope_limit_deg": 9.0, "falls_perturbed": 0.5}]
    assert curriculum.first_limit(cfg, held) == 9.0
    assert curriculum.first_limit(cfg, rows) == 9.0
    off = CurriculumConfig()
    assert not off.on and curriculum.first_limit(off, rows) == math.inf


@pytest.mark.parametrize(
    "kw, msg",
    [
        ({"start_deg": -1.0}, "curriculum.start_deg=-1.0 must be a number in [0, 90]"),
        ({"start_deg": float("nan")}, "curriculum.start_deg=nan"),
        ({"step_deg": 0.0}, "curriculum.step_deg=0.0 must be in (0, 90]"),
        ({"success": 1.5}, "curriculum.success=1.5 must be in (0, 1]"),
    ],
)
def test_bad_settings_are_refused(kw, msg):
    with pytest.raises(ValueError, match=msg.replace("[", r"\[").replace("(", r"\(")):
        CurriculumConfig(**kw)


def _cfg(run_dir, iterations, resume=False):
    from lmpc_jax.ars import ARSConfig
    from lmpc_jax.train import TrainConfig

    return TrainConfig(
        robot="rabbit",
        iterations=iterations,
        backend="mujoco",
        run_dir=str(run_dir),
        resume=resume,
        checkpoint_every=1,
        warmup_rollouts=2,
        validation_episodes=0,
        progress=False,
        seed=4,
        ars=ARSConfig(n_directions=2, tracks_per_direction=1, episode_seconds=0.2),
        tracks=tracks.TrackConfig(slopes_deg=(7.0, 11.0, 13.0), variants=1),
        curriculum=CurriculumConfig(start_deg=7.0, step_deg=2.5, success=0.9),
    )


def _rows(run_dir):
    with open(run_dir / "metrics.jsonl") as f:
        return [json.loads(line) for line in f]


@pytest.mark.slow  # three short trainings (about 25 s); .ci/run runs the slow set too
def test_training_logs_the_levels_and_resumes_exactly(tmp_path):
    from lmpc_jax.policy_file import load_policy
    from lmpc_jax.train import train

    quiet = lambda *a, **k: None  # noqa: E731
    train(_cfg(tmp_path / "ref", 3), log=quiet)
    ref = _rows(tmp_path / "ref")
    # 0.2 s episodes never fall: every iteration succeeds and the limit widens
    assert [r["slope_limit_deg"] for r in ref] == [7.0, 9.5, 12.0]
    meta = load_policy(str(tmp_path / "ref" / "policy.json")).meta
    # never past the pool's steepest track (13 deg)
    assert meta["final_slope_limit_deg"] == pytest.approx(13.0)
    assert meta["curriculum"]["start_deg"] == 7.0

    train(_cfg(tmp_path / "run", 2), log=quiet)
    train(_cfg(tmp_path / "run", 3, resume=True), log=quiet)
    got = _rows(tmp_path / "run")
    assert [r["slope_limit_deg"] for r in got] == [7.0, 9.5, 12.0]
    m_ref = load_policy(str(tmp_path / "ref" / "policy.json")).params["M"]
    m_got = load_policy(str(tmp_path / "run" / "policy.json")).params["M"]
    np.testing.assert_array_equal(m_got, m_ref)
