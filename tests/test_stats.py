"""Statistical evaluation (lmpc_jax.stats, `lmpc evaluate --episodes`): short walks, small N."""

import json
import math
import subprocess
import sys

import numpy as np
import pytest

from lmpc_jax import evaluate, policy, stats, terrain
from lmpc_jax.deploy import Runner
from lmpc_jax.policy_file import save_policy
from lmpc_jax.robots import get_robot

RABBIT = get_robot("rabbit")
PARAMS = policy.seed_params(RABBIT)
SPEC = "random:12:0.5:2"


def lmpc(*args):
    return subprocess.run(
        [sys.executable, "-m", "lmpc_jax.cli", *args], capture_output=True, text=True, timeout=120
    )


@pytest.fixture(scope="module")
def seed_file(tmp_path_factory):
    path, _ = save_policy(tmp_path_factory.mktemp("p") / "seed.json", RABBIT, PARAMS)
    return str(path)


@pytest.mark.parametrize(
    "k, n, low, high",
    [
        # hand-computed: centre (p + z^2/2n) / (1 + z^2/n),
        # half z / (1 + z^2/n) sqrt(p (1 - p) / n + z^2 / 4n^2), z = 1.96; 95/100:
        # centre 0.969208 / 1.038416 = 0.933352, half 1.887490 * 0.0238964 = 0.045104
        (0, 10, 0.0, 0.38416 / 1.38416),
        (10, 10, 1.0 / 1.38416, 1.0),
        (5, 10, 0.5 - 1.96 / 1.38416 * math.sqrt(0.025 + 0.009604), None),
        (95, 100, 0.888248, 0.978457),
    ],
)
def test_wilson_interval_matches_hand_computed_values(k, n, low, high):
    lo, hi = stats.wilson_interval(k, n)
    assert lo == pytest.approx(low, abs=2e-6)
    assert hi == pytest.approx(1.0 - low if high is None else high, abs=2e-6)
    assert 0.0 <= lo <= k / n <= hi <= 1.0


def test_wilson_interval_values_to_four_places():
    assert [round(v, 4) for v in stats.wilson_interval(0, 10)] == [0.0, 0.2775]
    assert [round(v, 4) for v in stats.wilson_interval(10, 10)] == [0.7225, 1.0]
    assert [round(v, 4) for v in stats.wilson_interval(5, 10)] == [0.2366, 0.7634]
    assert [round(v, 4) for v in stats.wilson_interval(95, 100)] == [0.8882, 0.9785]
    with pytest.raises(ValueError):
        stats.wilson_interval(11, 10)


def test_random_tracks_respect_the_spec():
    rt = stats.parse_random_tracks(SPEC)
    assert (rt.slope_max_deg, rt.seg_min_m, rt.seg_max_m) == (12.0, 0.5, 2.0)
    seconds = 6.0
    cover = stats.COVER_SPEED_MPS * seconds + stats.COVER_MARGIN_M
    slopes, lengths = [], []
    for i in range(40):
        tr = stats.episode_track(7, i, seconds, random_tracks=SPEC)
        assert tr.segments[0] == (0.0, stats.RUN_UP_M)  # the flat run-up
        assert cover <= tr.length < cover + rt.seg_max_m
        assert len(tr.segments) <= rt.n_segments(seconds) <= terrain.MAX_SEGMENTS
        slopes += [s for s, _ in tr.segments[1:]]
        lengths += [L for _, L in tr.segments[1:]]
        assert tr == stats.episode_track(7, i, seconds, random_tracks=(12, 0.5, 2))
    slopes, lengths = np.array(slopes), np.array(lengths)
    assert np.all(np.abs(slopes) <= 12.0) and np.all((lengths >= 0.5) & (lengths <= 2.0))
    # uniform draws: both signs, spread over the range
    assert slopes.min() < -9 and slopes.max() > 9 and lengths.min() < 0.7 and lengths.max() > 1.8
    # episodes differ, seeds differ
    a = stats.episode_track(7, 0, seconds, random_tracks=SPEC)
    assert a != stats.episode_track(7, 1, seconds, random_tracks=SPEC)
    assert a != stats.episode_track(8, 0, seconds, random_tracks=SPEC)
    # the segment cap: short segments, long walk
    short = stats.RandomTracks(5.0, 0.01, 0.02).sample(np.random.default_rng(0), 20.0)
    assert len(short.segments) == terrain.MAX_SEGMENTS


@pytest.mark.parametrize(
    "spec,says",
    [
        ("random:x:1:2", "SLOPE_MAX_DEG 'x' is not a number; use 0 <= SLOPE_MAX_DEG <= 35 deg"),
        ("random:40:1:2", "SLOPE_MAX_DEG 40 is not allowed; use 0 <= SLOPE_MAX_DEG <= 35 deg"),
        ("random:-1:1:2", "SLOPE_MAX_DEG -1 is not allowed"),
        ("random:10:0:1", "SEG_MIN_M 0 is not allowed; use 0.01 <= SEG_MIN_M <= SEG_MAX_M <= 1000"),
        ("random:10:2:1", "SEG_MAX_M 1 is below SEG_MIN_M 2; use 0.01 <= SEG_MIN_M <= SEG_MAX_M"),
        ("0:1", "expected random:SLOPE_MAX_DEG:SEG_MIN_M:SEG_MAX_M[:KEY=VALUE...]"),
    ],
)
def test_bad_random_track_specs(spec, says):
    with pytest.raises(terrain.TrackSpecError) as e:
        stats.parse_random_tracks(spec)
    assert str(e.value).startswith(f"--tracks {spec!r}: {says}"), str(e.value)


def test_episodes_are_reproducible_and_independent_of_n():
    kw = {"seconds": 1.0, "random_tracks": SPEC}
    five = stats.run_episodes(RABBIT, PARAMS, 5, 11, **kw)
    again = stats.run_episodes(RABBIT, PARAMS, 5, 11, chunk=2, **kw)  # other batches
    three = stats.run_episodes(RABBIT, PARAMS, 3, 11, **kw)
    for key in ("fell", "time_s", "distance_m", "max_abs_pitch_deg"):
        np.testing.assert_array_equal(five[key], again[key])
        np.testing.assert_array_equal(five[key][:3], three[key])
    assert len(set(five["distance_m"].tolist())) == 5  # every episode its own world
    other = stats.run_episodes(RABBIT, PARAMS, 3, 12, **kw)
    assert not np.array_equal(other["distance_m"], three["distance_m"])


def test_one_episode_equals_the_single_run():
    track, seconds = "0:1,7:2,0:3", 2.0
    many = stats.evaluate_many(RABBIT, PARAMS, 1, 4, seconds, track=track)
    runner = Runner(RABBIT, PARAMS)
    noise = stats.episode_joint_noise(4, 0, runner.model.nu)
    direct = runner.run(track, seconds, joint_noise=noise).summary()
    single = evaluate.evaluate(RABBIT, PARAMS, track, seconds, seed=[4, 0, 0])
    assert single == direct
    for key, value in single.items():
        assert many[key] == value, key
    assert many["distance_m"] == single["distance_m"] > 0.3
    assert many["episodes"] == 1 and many["falls"] == 0 and many["success_rate"] == 1.0


def test_summary_statistics():
    eps = {
        "fell": np.array([False, True, False, False]),
        "time_s": np.array([2.0, 1.0, 2.0, 2.0]),
        "distance_m": np.array([1.0, 0.2, 1.2, 1.0]),
        "mean_speed_mps": np.array([0.5, 0.2, 0.6, 0.5]),
        "max_abs_pitch_deg": np.array([2.0, 30.0, 3.0, 1.0]),
        "max_abs_roll_deg": np.zeros(4),
    }
    s = stats.summarize(RABBIT, "mujoco", eps, seed=9)
    assert s["episodes"] == 4 and s["falls"] == 1 and s["fell"] is True and s["seed"] == 9
    assert s["success_rate"] == 0.75
    assert s["success_ci95"] == [round(v, 6) for v in stats.wilson_interval(3, 4)]
    assert s["mean_distance_m"] == s["distance_m"] == 0.85
    std = float(np.std([1.0, 0.2, 1.2, 1.0], ddof=1))
    assert s["distance_std_m"] == round(std, 4)
    assert s["mean_distance_ci95_m"] == [round(0.85 - 0.98 * std, 4), round(0.85 + 0.98 * std, 4)]
    assert s["time_s"] == 1.75 and s["max_abs_pitch_deg"] == 9.0


def test_randomize_hook_and_bad_arguments():
    kw = {"seconds": 1.0, "track": "0:3"}
    with pytest.raises(ValueError, match="randomi"):
        stats.run_episodes(RABBIT, PARAMS, 1, 0, randomize={"mass": 0.1}, **kw)
    with pytest.raises(ValueError, match="episodes"):
        stats.run_episodes(RABBIT, PARAMS, 0, 0, **kw)
    with pytest.raises(ValueError, match="seed"):
        stats.run_episodes(RABBIT, PARAMS, 1, -1, **kw)
    with pytest.raises(ValueError, match="exactly one"):
        stats.run_episodes(RABBIT, PARAMS, 1, 0, seconds=1.0)
    with pytest.raises(ValueError, match="exactly one"):
        stats.run_episodes(RABBIT, PARAMS, 1, 0, random_tracks=SPEC, **kw)


KEYS = {
    "robot",
    "backend",
    "fell",
    "time_s",
    "distance_m",
    "mean_speed_mps",
    "max_abs_pitch_deg",
    "max_abs_roll_deg",
    "episodes",
    "seed",
    "success_rate",
    "success_ci95",
    "falls",
    "mean_distance_m",
    "distance_std_m",
    "mean_distance_ci95_m",
    "track",
}


def test_cli_prints_one_json_line_with_the_statistics(seed_file):
    args = ["evaluate", seed_file, "--tracks", SPEC, "--episodes", "4", "--seconds", "1"]
    args += ["--seed", "2", "--push", "t=0.5,fx=5,dur=0.1", "--json"]
    r = lmpc(*args)
    assert r.returncode == 0, r.stderr
    lines = r.stdout.strip().splitlines()
    assert len(lines) == 1
    out = json.loads(lines[0])
    assert set(out) == KEYS
    assert out["episodes"] == 4 and out["seed"] == 2 and out["track"] == SPEC
    assert out["falls"] + round(out["success_rate"] * 4) == 4
    lo, hi = out["success_ci95"]
    assert 0 <= lo <= out["success_rate"] <= hi <= 1
    assert out == json.loads(lmpc(*args).stdout)  # same seed, same JSON


@pytest.mark.parametrize(
    "args, needle",
    [
        (
            ["--tracks", "random:x:1:2", "--episodes", "2"],
            "--tracks 'random:x:1:2': SLOPE_MAX_DEG 'x' is not a number",
        ),
        (
            ["--tracks", "random:10:3:1", "--episodes", "2"],
            "SEG_MAX_M 1 is below SEG_MIN_M 3; use 0.01 <= SEG_MIN_M <= SEG_MAX_M",
        ),
        (["--track", "0:2", "--episodes", "0"], "--episodes 0 must be an integer in [1, 100000]"),
        (["--track", "0:2", "--episodes", "100001"], "--episodes 100001"),
        (["--track", "0:2", "--tracks", "random:5:1:2", "--episodes", "2"], "mutually exclusive"),
        (["--tracks", "random:5:1:2"], "needs --episodes"),
        (["--episodes", "2"], "missing required option --track"),
        (["--track", "0:2", "--episodes", "2", "--seed", "-3"], "--seed -3"),
    ],
)
def test_cli_bad_input_one_line_exit_2(capsys, seed_file, args, needle):
    from lmpc_jax import cli

    assert cli.main(["evaluate", seed_file, "--seconds", "1", *args]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and needle in err, err
    assert "Traceback" not in err
