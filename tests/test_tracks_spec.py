"""The extended track spec: cross-slopes, stairs, rough ground, --start-x; bad specs refused
in one line (also fuzzed)."""

import math
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from lmpc_jax import terrain

FAST = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def test_plain_specs_are_unchanged():
    t = terrain.parse_track("0:2,13:4,0:3")
    assert t.segments == ((0.0, 2.0), (13.0, 4.0), (0.0, 3.0)) and t.rolls == ()
    assert set(terrain.breakpoints(t)) == {"x", "z", "slope"}  # no roll key: same pytree


def test_stairs_are_risers_and_treads():
    t = terrain.parse_track("0:1,stairs:3:0.04:0.3,stairs:2:-0.05:0.25")
    bp = terrain.breakpoints(t)
    assert len(t.segments) == 1 + 6 + 4
    # heights on the treads: 0.04, 0.08, 0.12, then down 0.05 per step
    xs = np.array([0.5, 1.1, 1.4, 1.7, 2.05, 2.3, 2.6])
    want = [0.0, 0.04, 0.08, 0.12, 0.07, 0.02, 0.02]
    np.testing.assert_allclose(terrain.height(bp, xs), want, atol=1e-12)
    np.testing.assert_allclose(terrain.slope_at(bp, xs), 0.0)  # treads are flat
    # the riser is vertical: two breakpoints at the same x
    assert bp["x"][1] == bp["x"][2] == 1.0 and bp["z"][2] == pytest.approx(0.04)
    # a batch gives the same heights
    b = terrain.stack_tracks([t, terrain.parse_track("0:3")])
    np.testing.assert_allclose(terrain.height(b, np.stack([xs, xs]))[0], want, atol=1e-12)


def test_sole_over_a_step_edge_sees_the_riser():
    bp = terrain.breakpoints(terrain.parse_track("0:1,stairs:1:0.04:1"))
    pos, _, pitch = terrain.support_plane(bp, np.array([0.98]), 0.12)
    # heel (0.86) on z = 0, toe (1.10) on the tread at 0.04: the heel-toe chord, lifted
    # onto the step's edge (1.0, 0.04)
    s = 0.04 / 0.24
    assert float(pitch[0]) == pytest.approx(math.atan(s))
    assert float(pos[0, 2]) == pytest.approx(0.02 + (0.04 - 0.14 * s))


def test_rough_ground_is_deterministic_and_bounded():
    a = terrain.parse_track("rough:5:0.02:7")
    b = terrain.parse_track("rough:5:0.02:7")
    c = terrain.parse_track("rough:5:0.02:8")
    assert a == b and a != c
    bp = terrain.breakpoints(a)
    assert np.max(np.abs(bp["z"])) <= 0.02 + 1e-12 and np.max(np.abs(bp["z"])) > 0.005
    assert bp["z"][-1] == pytest.approx(0.0, abs=1e-12)
    assert bp["x"][-1] == pytest.approx(5.0)
    assert len(a.segments) == round(5 / terrain.ROUGH_FACET_M)


def test_rough_ground_of_any_allowed_amplitude_stays_within_the_slope_limit():
    """Rough ground up to MAX_ROUGH_M parses for every seed (draws that would make a facet
    steeper than MAX_SLOPE_DEG are moved towards the one before); below about 8.7 cm no
    draw is moved, so those tracks are the raw draws."""
    for seed in range(60):
        t = terrain.parse_track(f"rough:5:{terrain.MAX_ROUGH_M}:{seed}")
        slopes = np.array([sl for sl, _ in t.segments])
        assert np.all(np.abs(slopes) <= terrain.MAX_SLOPE_DEG)
        bp = terrain.breakpoints(t)
        assert np.max(np.abs(bp["z"])) <= terrain.MAX_ROUGH_M + 1e-12
        assert bp["z"][-1] == pytest.approx(0.0, abs=1e-12)
    n = round(5 / terrain.ROUGH_FACET_M)
    raw = np.random.default_rng(4).uniform(-0.08, 0.08, n + 1)
    raw[0] = raw[-1] = 0.0
    z = terrain.breakpoints(terrain.parse_track("rough:5:0.08:4"))["z"]
    np.testing.assert_allclose(z[: n + 1], raw, rtol=0, atol=1e-12)
    # the longest rough ground is its facets' share of the track's segments
    terrain.parse_track(f"rough:{terrain.MAX_ROUGH_LENGTH_M:g}:0.02:1")
    with pytest.raises(terrain.TrackSpecError, match=r"length 300.0 m is not allowed.*\.\.256 m"):
        terrain.parse_track("rough:300:0.02:1")


def test_cross_slope_roll_reaches_the_planes_and_the_sensors():
    t = terrain.parse_track("0:1,5:2:10,0:1")
    bp = terrain.breakpoints(t)
    np.testing.assert_allclose(
        terrain.roll_at(bp, np.array([0.5, 2.0, 3.5])), [0, math.radians(10), 0]
    )
    pos, quat = terrain.patch_pose(bp, np.array([2.0]))
    # the plane's normal: tilted back by the pitch, toward -y by the roll (+y side higher)
    w, x, y, z = quat[0]
    n = np.array([2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)])
    a, r = math.radians(5), math.radians(10)
    np.testing.assert_allclose(
        n, [-math.cos(r) * math.sin(a), -math.sin(r), math.cos(r) * math.cos(a)], atol=1e-12
    )
    # the surface height 0.2 m to the left is higher by 0.2 tan(r) / cos(a)
    h = terrain.surface_height(bp, np.array(2.0), np.array(0.2), np.array(a), np.array(0.0))
    assert float(h) == pytest.approx(0.2 * math.tan(r) / math.cos(a))
    from lmpc_jax.robots import get_robot
    from lmpc_jax.world import sensors

    digit = get_robot("digit")
    qpos = np.zeros(digit.load_model().nq)
    qpos[0], qpos[2], qpos[3] = 2.0, 1.0, 1.0
    reading = sensors.terrain_reading(digit, bp, qpos, np.zeros(len(qpos) - 1), np.zeros((2, 3)))
    assert float(reading["roll"]) == pytest.approx(r)


def test_start_x_shifts_the_track():
    t = terrain.parse_track("0:1,10:2").starting_at(1.5)
    bp = terrain.breakpoints(t)
    np.testing.assert_allclose(bp["x"][:2], [-1.5, -0.5])
    with pytest.raises(terrain.TrackSpecError, match="--start-x 9"):
        terrain.parse_track("0:1,10:2").starting_at(9.0)
    with pytest.raises(terrain.TrackSpecError, match="--start-x -25"):
        terrain.parse_track("0:1").starting_at(-25.0)


def test_start_x_at_the_track_end_as_printed_is_allowed():
    # 10 treads of 0.3 m end at 2.9999999999999996 m: "--start-x 3" (the end the refusal
    # message prints) starts there instead of being refused with "use ... <= 3 m"
    t = terrain.parse_track("stairs:10:0.04:0.3")
    assert t.end_x < 3.0
    s = t.starting_at(3.0)
    assert s.start_x == t.end_x
    assert terrain.breakpoints(s)["x"][-1] == pytest.approx(0.0, abs=1e-12)
    with pytest.raises(terrain.TrackSpecError, match="--start-x 3.001"):
        t.starting_at(3.001)


@pytest.mark.parametrize(
    "spec,match",
    [
        ("stairs:0:0.04:0.3", "steps is not allowed"),
        ("stairs:3:0.5:0.3", "rise 0.5"),
        ("stairs:3:0:0.3", "rise 0"),
        ("stairs:3:0.04:0.01", "run 0.01"),
        ("stairs:2.5:0.04:0.3", "malformed"),
        ("rough:5:0.5:1", "amplitude 0.5"),
        ("rough:0.1:0.02:1", "length 0.1"),
        ("rough:5:0.02:-1", "malformed"),
        ("0:1:40", "roll 40"),
        ("0:1:nan", "malformed"),
        ("90:0.1", "slope 90"),
        ("stairs:1000:0.01:0.3", "steps is not allowed"),
        ("rough:999:0.01:1,rough:999:0.01:2", "at most"),
    ],
)
def test_bad_specs_name_the_value_and_what_is_allowed(spec, match):
    with pytest.raises(terrain.TrackSpecError, match=match) as e:
        terrain.parse_track(spec)
    assert "\n" not in str(e.value)


item = st.one_of(
    st.tuples(st.floats(-40, 40), st.floats(-1, 20)).map(lambda t: f"{t[0]}:{t[1]}"),
    st.tuples(st.floats(-40, 40), st.floats(-1, 5), st.floats(-40, 40)).map(
        lambda t: f"{t[0]}:{t[1]}:{t[2]}"
    ),
    st.tuples(st.integers(-2, 120), st.floats(-0.5, 0.5), st.floats(-0.1, 2)).map(
        lambda t: f"stairs:{t[0]}:{t[1]}:{t[2]}"
    ),
    st.tuples(st.floats(-1, 30), st.floats(-0.05, 0.15), st.integers(-3, 10**20)).map(
        lambda t: f"rough:{t[0]}:{t[1]}:{t[2]}"
    ),
    st.text(st.sampled_from(list("stairough:0123456789.-,")), max_size=20),
)


@FAST
@given(st.lists(item, min_size=1, max_size=6))
def test_extended_specs_parse_or_refuse_in_one_line(items):
    spec = ",".join(items)
    try:
        track = terrain.parse_track(spec)
    except terrain.TrackSpecError as e:
        assert "\n" not in str(e).strip()
        return
    bp = terrain.breakpoints(track)
    assert np.all(np.diff(bp["x"]) >= 0) and np.all(np.isfinite(bp["z"]))
    for (s, L), r in zip(track.segments, track.rolls or (0.0,) * len(track.segments), strict=True):
        assert (abs(s) <= terrain.MAX_SLOPE_DEG or abs(s) == 90.0) and L > 0
        assert abs(r) <= terrain.MAX_ROLL_DEG
    assert terrain.parse_track(track.spec()) == track


@pytest.mark.parametrize(
    "args,says",
    [
        (["--track", "0:1,10:2", "--start-x", "9"], "--start-x 9"),
        (["--track", "0:1,stairs:3:0.5:0.3"], "rise 0.5 m is not allowed"),
        (["--tracks", "random:10:1:2:foo=1", "--episodes", "2"], "key 'foo' is unknown; keys:"),
        (["--tracks", "random:15:0.5:3:run=100", "--episodes", "2"], "run=100 is not allowed"),
        (["--track", "0:1", "--terrain", "geometry"], "needs --episodes"),
    ],
)
def test_cli_refuses_bad_terrain_input_in_one_line(args, says):
    r = subprocess.run(
        [sys.executable, "-m", "lmpc_jax.cli", "evaluate", "policies/rabbit_nominal.json"]
        + args
        + ["--seconds", "1"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 2, r.stderr
    assert says in r.stderr and "Traceback" not in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1


def test_random_track_mix_of_segment_types():
    from lmpc_jax import stats

    plain = stats.parse_random_tracks("random:10:1:3")
    assert not plain.mixed and plain.spec() == "random:10:1:3"
    rt = stats.parse_random_tracks("random:10:0.25:2:stairs=0.3:rough=0.3:roll=8:rise=0.05")
    assert rt.mixed and stats.parse_random_tracks(rt.spec()) == rt
    k = rt.n_segments(20.0)
    kinds = {"riser": 0, "roll": 0, "facet": 0}
    for i in range(6):
        t = rt.sample(np.random.default_rng([9001, i, 1]), 20.0)
        assert len(t.segments) <= k and t.length >= rt.cover_m(20.0) - 3.0
        for (s, L), r in zip(t.segments, t.rolls or (0.0,) * len(t.segments), strict=True):
            kinds["riser"] += abs(s) == 90.0 and 0.025 <= L <= 0.05
            kinds["roll"] += r != 0.0 and abs(r) <= 8.0
            kinds["facet"] += L < 0.26 and abs(s) < 90.0
    assert min(kinds.values()) > 0, kinds
    # a batch of mixed tracks is one pytree of fixed shapes (roll included)
    w = stats.episode_worlds(4, 9001, range(3), 20.0, random_tracks=rt)
    assert {n: v.shape for n, v in w["track"].items()} == {
        "x": (3, k + 1),
        "z": (3, k + 1),
        "slope": (3, k),
        "roll": (3, k),
    }


KEYS = "keys: stairs=P, rough=P, roll=DEG, rise=M, run=M, steps=N, amp=M"


@pytest.mark.parametrize(
    "spec,says",
    [
        ("random:10:1:2:stairs=2", "stairs=2 is not allowed; use a share 0 <= P <= 1"),
        ("random:10:1:2:foo=1", f"key 'foo' is unknown; {KEYS}"),
        ("random:10:1:2:steps=2.5", "steps=2.5 is not allowed; use an integer 1 <= N <= 100"),
        (
            "random:10:1:2:stairs=0.5:rough=0.6",
            "stairs=0.5 + rough=0.6 is not allowed; the shares sum to at most 1",
        ),
        ("random:10:1:2:roll=40", "roll=40 is not allowed; use 0 <= DEG <= 25"),
        ("random:10:1:2:rise=0.5", "rise=0.5 is not allowed; use 0.002 <= M <= 0.3 m"),
        ("random:10:1:2:stairs=0.1:stairs=0.2", "key 'stairs' is given twice"),
    ],
)
def test_bad_random_mix_is_refused_in_one_line(spec, says):
    from lmpc_jax import stats

    with pytest.raises(stats.RandomTrackSpecError) as e:
        stats.parse_random_tracks(spec)
    assert str(e.value).startswith(f"--tracks {spec!r}: {says}"), str(e.value)
    assert "\n" not in str(e.value)


FORM = "random:SLOPE_MAX_DEG:SEG_MIN_M:SEG_MAX_M[:KEY=VALUE...]"


@pytest.mark.parametrize(
    "spec,says",
    [
        ("random:15:0.5:3:bogus=1", f"key 'bogus' is unknown; {KEYS}"),
        (
            "random:15:0.5:3:run=100",
            "run=100 is not allowed; use 0.05 <= M <= 10 m (the stairs' treads)",
        ),
        (
            "random:15:0.5:3:run=0.01",
            "run=0.01 is not allowed; use 0.05 <= M <= 10 m (the stairs' treads)",
        ),
        (
            "random:9:0.1:0.2:rough=0.5",
            "rough=0.5 needs SEG_MAX_M >= 0.25 m (rough ground is facets of 0.25 m), not 0.2",
        ),
        ("random:40:1:2", "SLOPE_MAX_DEG 40 is not allowed; use 0 <= SLOPE_MAX_DEG <= 35 deg"),
        (
            "random:1e999:1:2",
            "SLOPE_MAX_DEG 1e999 is not allowed; use 0 <= SLOPE_MAX_DEG <= 35 deg",
        ),
        ("random:15:0.5", f"expected 3 numbers after 'random:', not 2 ({FORM})"),
        ("random:15:0.5:stairs=1", f"expected 3 numbers after 'random:', not 2 ({FORM})"),
        ("rand:15:0.5:3", f"expected {FORM}"),
        ("random:15:0.5:3:4", f"'4' is not KEY=VALUE; {KEYS}"),
        (
            "random:15:0.5:3:amp=x",
            "amp='x' is not a number; use 0 <= M <= 0.1 m (the rough ground's amplitude)",
        ),
        (
            "random:15:0.5:3:amp=0.2",
            "amp=0.2 is not allowed; use 0 <= M <= 0.1 m (the rough ground's amplitude)",
        ),
        (
            "random:15:0.5:3:steps=1e400",
            "steps=1e400 is not allowed; use an integer 1 <= N <= 100 (most steps of one stairs)",
        ),
        (
            "random:15:0.5:3:roll=-1",
            "roll=-1 is not allowed; use 0 <= DEG <= 25 "
            "(cross-slopes of slope segments within +-DEG)",
        ),
    ],
)
def test_random_track_refusals_name_the_part_and_what_it_allows(spec, says):
    """One line: the spec, its bad part with its value, and what that part allows (before:
    the whole 430-character grammar for every mistake); training names its own option."""
    from lmpc_jax import stats, tracks

    with pytest.raises(stats.RandomTrackSpecError) as e:
        stats.parse_random_tracks(spec)
    assert str(e.value) == f"--tracks {spec!r}: {says}"
    with pytest.raises(stats.RandomTrackSpecError) as e:
        tracks.TrackConfig(random_tracks=spec)
    assert str(e.value) == f"tracks.random_tracks {spec!r}: {says}"


def test_random_track_key_limits_are_allowed():
    from lmpc_jax import stats

    for run in ("0.05", "10"):
        rt = stats.parse_random_tracks(f"random:10:0.5:1:stairs=1:run={run}:steps=2")
        assert rt.run_m == float(run)
        treads = {L for s, L in rt.sample(np.random.default_rng(0), 2.0).segments[1:] if s == 0}
        assert treads == {float(run)}
    rt = stats.parse_random_tracks("random:10:0.25:0.25:rough=1:amp=0.1")
    assert rt.rough_share == 1.0 and rt.seg_max_m == terrain.ROUGH_FACET_M
    assert stats.parse_random_tracks(" random : 10 : 1 : 2 : stairs = 0.5 ").stairs_share == 0.5


part = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.integers(-5, 2000).map(str),
    st.text(st.sampled_from(list("0123456789.-e=x :")), max_size=6),
)
key = st.tuples(
    st.sampled_from(["stairs", "rough", "roll", "rise", "run", "steps", "amp", "foo", ""]),
    st.sampled_from(["=", "", "=="]),
    part,
).map("".join)


@FAST
@given(st.lists(part, max_size=4), st.lists(key, max_size=4))
def test_random_specs_parse_or_name_one_bad_part(nums, keys):
    from lmpc_jax import stats

    spec = ":".join(["random", *nums, *keys])
    try:
        rt = stats.parse_random_tracks(spec)
    except stats.RandomTrackSpecError as e:
        msg = str(e)
        prefix = f"--tracks {spec!r}: "
        assert msg.startswith(prefix) and "\n" not in msg
        why = msg[len(prefix) :]
        # one part, not the whole grammar: at most the key list or the spec's form
        assert len(why) < 150, why
        assert why.startswith(("expected", "SLOPE_MAX_DEG ", "SEG_M", "key '", "'")) or (
            why.split("=", 1)[0] in ("stairs", "rough", "roll", "rise", "run", "steps", "amp")
        ), why
        return
    assert stats.parse_random_tracks(rt.spec()) == rt


def test_training_pool_samples_keep_the_roll():
    import jax

    from lmpc_jax import tracks

    cfg = tracks.TrackConfig(random_tracks="random:8:1:2:roll=10", random_count=3)
    pool = tracks.track_pool(cfg)
    assert "roll" in pool
    out = tracks.sample_tracks(jax.random.PRNGKey(0), pool, (4,), cfg.start_range_m)
    assert (
        set(out) == {"x", "z", "slope", "roll"}
        and out["roll"].shape == (4,) + pool["roll"].shape[1:]
    )


def test_stair_rises_below_a_millimetre_are_refused_in_one_line(capsys):
    """A rise of 1e-9 m is no step: parse_track, stairs_segments and a Track's own
    segments refuse |rise| < terrain.MIN_RISE_M; exactly MIN_RISE_M (up or down) is a step."""
    from lmpc_jax import cli

    with pytest.raises(terrain.TrackSpecError) as e:
        terrain.parse_track("0:1,stairs:3:1e-9:0.3")
    assert str(e.value) == (
        "track segment 1 'stairs:3:1e-9:0.3': rise 1e-09 m is not allowed; use "
        "0.001 <= |rise| <= 0.3 m (negative: down)"
    )
    with pytest.raises(terrain.TrackSpecError, match=r"^stairs: rise -0\.0009 m is not allowed"):
        terrain.stairs_segments(2, -0.0009, 0.3)
    with pytest.raises(terrain.TrackSpecError) as e:
        terrain.Track(((0.0, 1.0), (90.0, 1e-9), (0.0, 1.0)))
    assert str(e.value) == "segment 1: a riser of 1e-09 m is not allowed; rises are 0.001..0.3 m"
    for rise in (terrain.MIN_RISE_M, -terrain.MIN_RISE_M):
        t = terrain.parse_track(f"0:1,stairs:2:{rise!r}:0.3")
        assert t.segments[1] == (math.copysign(90.0, rise), terrain.MIN_RISE_M)
        assert terrain.parse_track(terrain.Track(t.segments).spec()) == terrain.Track(t.segments)
    argv = ["evaluate", "policies/rabbit_nominal.json", "--track", "0:1,stairs:3:1e-9:0.3"]
    assert cli.main([*argv, "--seconds", "1"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err
    assert err.startswith("lmpc evaluate: error: track segment 1 'stairs:3:1e-9:0.3': rise 1e-09")


def test_random_tracks_never_draw_a_rise_below_the_minimum():
    """Random stairs rise M/2..M (rise=M): M below 2 x MIN_RISE_M is refused, in a spec
    and in a training config, and the smallest M allowed draws rises of at least MIN_RISE_M."""
    from lmpc_jax import stats, tracks

    assert stats.MIN_RISE_MAX_M == 2 * terrain.MIN_RISE_M
    for spec in ("random:10:1:2:stairs=1:rise=1e-9", "random:10:1:2:stairs=1:rise=0.0019"):
        with pytest.raises(stats.RandomTrackSpecError) as e:
            stats.parse_random_tracks(spec)
        rise = spec.rsplit("=", 1)[1]
        assert str(e.value) == (
            f"--tracks {spec!r}: rise={rise} is not allowed; use 0.002 <= M <= 0.3 m "
            "(stair rises of M/2..M)"
        )
        with pytest.raises(stats.RandomTrackSpecError, match="0.002 <= M <= 0.3"):
            tracks.TrackConfig(random_tracks=spec)
    with pytest.raises(stats.RandomTrackSpecError, match="0.002 <= M <= 0.3"):
        stats.RandomTracks(10.0, 1.0, 2.0, stairs_share=1.0, rise_max_m=1e-9)
    rt = stats.parse_random_tracks("random:10:0.5:1:stairs=1:rise=0.002:steps=3")
    rises = [
        L
        for i in range(20)
        for s, L in rt.sample(np.random.default_rng([1, i, 1]), 5.0).segments
        if abs(s) == 90.0
    ]
    assert rises and min(rises) >= terrain.MIN_RISE_M and max(rises) <= 0.002
