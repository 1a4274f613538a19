"""Limits of the configs and the command line: every count, range and number has a documented
bound, and bad input is one line naming the option, the value as typed and what is allowed
(the configs raise ValueError; the CLI exits 2 with one stderr line and writes nothing)."""

import dataclasses
import math
import os

import pytest

from lmpc_jax import ars, cli, clikit, safeio, terrain, tracks, train
from lmpc_jax.ars import ARSConfig
from lmpc_jax.experiments.slope_sweep import SlopeSweepConfig
from lmpc_jax.tracks import TrackConfig, shortest_end_m
from lmpc_jax.world.pushes import PushSpecError, parse_push

# ---- training counts ----------------------------------------------------------------------


@pytest.mark.parametrize(
    "kw, says",
    [
        (
            {"n_directions": 4097},
            "ars.n_directions=4097 is not allowed; use an integer in [1, 4096]",
        ),
        ({"n_directions": 0}, "ars.n_directions=0 is not allowed"),
        ({"n_directions": True}, "ars.n_directions=True"),
        ({"tracks_per_direction": 257}, "ars.tracks_per_direction=257 is not allowed; use an "),
        ({"n_directions": 4096, "tracks_per_direction": 13}, "106509 episodes per iteration"),
        ({"episode_seconds": 601.0}, "ars.episode_seconds=601.0 is not allowed; use (0, 600]"),
        ({"episode_seconds": float("nan")}, "ars.episode_seconds=nan"),
    ],
)
def test_ars_counts_have_upper_limits(kw, says):
    with pytest.raises(ValueError) as e:
        ARSConfig(**kw)
    assert says in str(e.value) and "\n" not in str(e.value)


def test_ars_limits_themselves_are_allowed():
    assert ars.MAX_DIRECTIONS == 4096 and ars.MAX_TRACKS_PER_DIRECTION == 256
    assert ars.MAX_EPISODES_PER_ITERATION == 100_000
    ARSConfig(n_directions=4096, tracks_per_direction=12)  # 98,316 episodes
    ARSConfig(n_directions=1, tracks_per_direction=256)
    ARSConfig(n_directions=1024, tracks_per_direction=8)  # docs/scaling.md


@pytest.mark.parametrize(
    "field, value, says",
    [
        ("iterations", 10**7 + 1, "iterations=10000001 is not allowed; use an integer in [0, "),
        ("iterations", -1, "iterations=-1"),
        ("checkpoint_every", 0, "checkpoint_every=0 is not allowed; use an integer in [1, "),
        ("checkpoint_every", 10**8, "checkpoint_every=100000000"),
        ("warmup_rollouts", 10**8, "warmup_rollouts=100000000 is not allowed; use an integer "),
        ("warmup_rollouts", 0, "in [1, 100000]"),
    ],
)
def test_train_counts_have_upper_limits(field, value, says):
    cfg = dataclasses.replace(train.TrainConfig(), **{field: value})
    with pytest.raises(ValueError) as e:
        cfg.validate()
    assert says in str(e.value) and "\n" not in str(e.value)


def test_train_limits_themselves_are_allowed():
    assert train.MAX_ITERATIONS == 10**7 and train.MAX_WARMUP_ROLLOUTS == 100_000
    dataclasses.replace(
        train.TrainConfig(), iterations=10**7, checkpoint_every=10**7, warmup_rollouts=10**5
    ).validate()


# ---- training tracks ----------------------------------------------------------------------

NAN, INF = float("nan"), float("inf")


@pytest.mark.parametrize(
    "kw, says",
    [
        ({"start_range_m": (NAN, 1.0)}, "tracks.start_range_m=(nan, 1.0) is not allowed"),
        ({"start_range_m": (INF, INF)}, "tracks.start_range_m=(inf, inf)"),
        ({"start_range_m": (5.0, -5.0)}, "use finite -20 <= low <= high <= 1000 m"),
        ({"start_range_m": (-1e9, 1e9)}, "tracks.start_range_m=(-1000000000.0, 1000000000.0)"),
        ({"start_range_m": (-21.0, 0.0)}, "-20 <= low"),
        ({"seed": -1}, "tracks.seed=-1 is not allowed; use an integer in [0, 2**32)"),
        ({"seed": 2**32}, "tracks.seed=4294967296"),
        ({"run_up_m": -1.0}, "tracks.run_up_m=-1.0 is not allowed; use a finite length >= 0.01"),
        ({"run_up_m": NAN}, "tracks.run_up_m=nan"),
        ({"run_up_m": 990.0}, "exceed the maximum track length of 1000 m"),
        ({"slope_length_m": (1e-300, 1.0)}, "tracks.slope_length_m=(1e-300, 1.0) is not allowed"),
        ({"plateau_length_m": (2.0, 1.0)}, "use finite 0.01 <= low <= high m"),
        ({"variants": 1001}, "tracks.variants=1001 is not allowed; use an integer in [1, 1000]"),
        ({"slopes_deg": (5.0,) * 101}, "tracks.slopes_deg has 101 values; at most 100"),
        ({"slopes_deg": (5.0,) * 10, "variants": 501}, "the training pool would hold 10020"),
        # a no-op refused: random_count / random_cover_s without random tracks
        (
            {"random_count": 5},
            "tracks.random_count=5 does nothing without tracks.random_tracks; give "
            "--tracks.random-tracks random:SLOPE_MAX_DEG:SEG_MIN_M:SEG_MAX_M too, or leave it "
            "at its default 24",
        ),
        ({"random_cover_s": 3.0}, "tracks.random_cover_s=3.0 does nothing without"),
        # starts beyond the end of the shortest track (1.5 + 2 x 2 cos 13 deg + 1.5 + 20 m)
        (
            {"start_range_m": (-1.0, 30.0)},
            "tracks.start_range_m=(-1.0, 30.0) reaches beyond the training tracks; use "
            "-20 <= low <= high <= 26.897 m (the end of the shortest, from the run-up's "
            "beginning)",
        ),
        ({"start_range_m": (26.898, 26.898)}, "<= 26.897 m"),
        ({"slopes_deg": (), "include_flat": True, "start_range_m": (0.0, 50.5)}, "<= 50 m"),
        (
            {"random_tracks": "random:15:0.5:3", "random_cover_s": 1.0, "start_range_m": (0, 7)},
            "tracks.start_range_m=(0, 7) reaches beyond the training tracks; use "
            "-20 <= low <= high <= 6.932 m",
        ),
    ],
)
def test_track_config_ranges(kw, says):
    with pytest.raises(ValueError) as e:
        TrackConfig(**kw)
    assert says in str(e.value) and "\n" not in str(e.value)


def test_track_config_edges_are_allowed():
    # the start range's high end: where the shortest track can end, to the mm (0.01 m
    # run-up, 2 x 2 m of 13 deg, 1.5 m plateau, 20 m of flat: 25.407..)
    TrackConfig(start_range_m=(-20.0, 25.407), seed=2**32 - 1, run_up_m=0.01)
    longest = {
        "slopes_deg": (0.0,),
        "slope_length_m": (300, 300),
        "plateau_length_m": (378.5, 378.5),
    }
    assert shortest_end_m(TrackConfig(**longest)) == 1000.0
    TrackConfig(start_range_m=(-20.0, 1000.0), **longest)
    TrackConfig(slope_length_m=(0.01, 0.01), plateau_length_m=(0.01, 0.01), variants=1000)
    TrackConfig(start_range_m=(0.5, 0.5))  # one start position


def test_random_count_and_cover_need_random_tracks():
    """Set without random tracks they did nothing (refused: test_track_config_ranges); at
    their defaults, or with random tracks, they are allowed and act."""
    TrackConfig(random_count=24, random_cover_s=12.0)  # the defaults, given explicitly
    cfg = TrackConfig(random_tracks="random:15:0.5:3", random_count=5, random_cover_s=3.0)
    pool = tracks.track_pool(cfg)
    assert pool["x"].shape[0] == 2 * 3 * 4 + 5
    # 3 s at 2 m/s + 5 m: the random tracks end at 11 m (horizontally a little less)
    ends = [t.end_x for t in tracks.training_tracks(cfg)[-5:]]
    assert all(9.0 < e <= 11.0 + 3.0 for e in ends), ends
    cmd, default = cli.command("train")
    for argv in (
        ["--tracks.random-count", "5", "--tracks.random-tracks", "random:15:0.5:3"],
        ["--tracks.random-tracks", "random:15:0.5:3", "--tracks.random-count", "5"],
    ):
        assert cmd.parse(["rabbit", *argv], default).tracks.random_count == 5


def test_start_range_ends_where_the_shortest_track_can_end():
    """The start range's high end may reach the end of the shortest track the pool can
    hold (to the mm, as the refusal prints it) and no further; every shipped recipe's is
    inside."""
    from lmpc_jax.experiments import defaults

    cfg = TrackConfig()
    end = 1.5 + 2 * 2.0 * math.cos(math.radians(13.0)) + 1.5 + 20.0
    assert shortest_end_m(cfg) == pytest.approx(end) and round(end, 3) == 26.897
    assert min(t.end_x for t in tracks.training_tracks(cfg)) >= end  # every draw is longer
    TrackConfig(start_range_m=(-20.0, 26.897))
    with pytest.raises(ValueError, match=r"<= 26\.897 m"):
        TrackConfig(start_range_m=(-20.0, 26.898))
    # random tracks as drawn: the pool's shortest is theirs
    rnd = TrackConfig(random_tracks="random:15:0.01:0.02", start_range_m=(0.0, 1.0))
    shortest = min(t.end_x for t in tracks.training_tracks(rnd))
    assert shortest_end_m(rnd) == shortest and 1.5 < shortest < 2.3
    for robot in ("rabbit", "digit"):
        defaults.train_config(robot).validate()
    assert defaults.train_config("digit").tracks.start_range_m == (-0.5, 0.8)


# ---- track and push specs -----------------------------------------------------------------


@pytest.mark.parametrize(
    "spec, says",
    [
        ("0:1e-300", "track segment 0 '0:1e-300': length 1e-300 m is not allowed; use 0.01..1000"),
        ("0:1,10:1e-12,0:3", "track segment 1 '10:1e-12': length 1e-12 m"),
        ("0:0.009", "length 0.009 m"),
        ("0:2000", "length 2000 m"),
        ("1e400:3", "slope 1e400 deg is not allowed"),
        ("0:1:1e400", "roll 1e400 deg"),
        (
            "rough:5:0.02:99999999999999999999",
            "seed 99999999999999999999 is not allowed; use 0..2^63",
        ),
        (
            "stairs:" + "9" * 5000 + ":0.04:0.3",
            "9999999999... (5000 characters) steps is not allowed",
        ),
    ],
)
def test_track_specs_name_the_value_as_typed(spec, says):
    with pytest.raises(terrain.TrackSpecError) as e:
        terrain.parse_track(spec)
    msg = str(e.value)
    assert says in msg and "\n" not in msg and len(msg) < 300
    assert "9223372036854775808" not in msg


def test_shortest_segment_and_internal_padding():
    assert terrain.MIN_SEGMENT_M == 0.01
    assert terrain.parse_track("0:0.01,5:0.01").segments == ((0.0, 0.01), (5.0, 0.01))
    assert len(terrain.parse_track("rough:5:0.02:0000000000000000000000007").segments) == 20
    # code (random tracks, padding) may still make shorter pieces: only specs are refused
    assert terrain.Track(((0.0, 1.0), (3.0, 1e-9))).length == pytest.approx(1.0)
    bp = terrain.breakpoints(terrain.parse_track("0:1"), 4)  # zero-length padding
    assert list(bp["x"]) == [0.0, 1.0, 1.0, 1.0, 1.0]


@pytest.mark.parametrize("spec", ["t=0.5", "t=0.5,dur=1", "t=1,fx=0,fy=-0", "t=1,fx=0.0"])
def test_a_push_without_force_is_refused(spec):
    with pytest.raises(PushSpecError, match="has no force") as e:
        parse_push(spec)
    assert "\n" not in str(e.value)


def test_pushes_with_force_are_taken():
    assert parse_push("t=0.5,fy=-3").fy == -3.0 and parse_push("t=0.5,fx=1e-3").fx == 1e-3


# ---- the slope sweep's grid ---------------------------------------------------------------


@pytest.mark.parametrize(
    "kw, says",
    [
        (
            {"slope_step": 1e-9},
            "slope_step=1e-09 makes 4e+10 slopes from -20 to 20 deg; at most ",
        ),
        ({"slope_step": 1e-320}, "makes inf slopes"),
        ({"slope_step": 0.01}, "a step of at least 0.04004 deg"),
        ({"run_ups": (0.5, NAN)}, "run_ups: nan m is not allowed; use 0 (start on the slope) or"),
        ({"run_ups": (0.001,)}, "run_ups: 0.001 m"),
        ({"run_ups": (1.0,) * 101}, "run_ups has 101 values; give 1..100 of them"),
        ({"slope_step": 0.1, "run_ups": (1.0,) * 25}, "401 slopes x 25 run-ups is 10025 walks"),
        ({"slope_length_m": 1e-5}, "slope_length_m=1e-05 is not allowed; use 0.01..500 m"),
    ],
)
def test_slope_sweep_grid_is_bounded(kw, says):
    cfg = SlopeSweepConfig(robot="rabbit", **kw)
    with pytest.raises(ValueError) as e:
        cfg.validate()
    assert says in str(e.value) and "\n" not in str(e.value)


def test_slope_sweep_counts_slopes_before_listing_them():
    with pytest.raises(ValueError, match="more than 1000 slopes"):
        SlopeSweepConfig(robot="rabbit", slope_step=1e-9).resolved().slopes()
    cfg = SlopeSweepConfig(robot="rabbit", slope_step=40 / 999)
    cfg.validate()
    assert len(cfg.resolved().slopes()) == 1000


# ---- the command line's numbers and lists -------------------------------------------------


@dataclasses.dataclass(frozen=True)
class _Inner:
    rate: float = 1.0
    """a rate"""

    def __post_init__(self):
        if not 0 < self.rate <= 10:
            raise ValueError(f"--inner.rate {self.rate!r} is not allowed; use (0, 10]")


@dataclasses.dataclass(frozen=True, kw_only=True)
class _Cfg:
    count: int = 1
    """a count"""
    seconds: float = 1.0
    """a time"""
    seed: int | None = None
    """a seed"""
    run_ups: tuple[float, ...] = (0.5,)
    """some lengths"""
    span: tuple[float, float] = (0.0, 1.0)
    """a range"""
    push: tuple[str, ...] = clikit.repeated()
    """one per --push"""
    inner: _Inner = _Inner()

    def validate(self):
        if not 0 <= self.count <= 100:
            raise ValueError(f"--count {self.count!r} is not allowed; use an integer in [0, 100]")
        if self.seed is not None and not 0 <= self.seed < 2**32:
            raise ValueError(f"--seed {self.seed!r} must be an integer in [0, 2**32)")


CMD = clikit.Command(_Cfg, prog="cfg")


def _error(capsys, argv) -> str:
    with pytest.raises(SystemExit) as e:
        CMD.parse(argv)
    assert e.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("cfg: error: "), err
    return err.strip()


@pytest.mark.parametrize(
    "argv, says",
    [
        (["--count", "1_0"], "--count '1_0' is not an integer (plain ASCII digits"),
        (["--count", "\u0661"], "--count '\u0661' is not an integer"),  # Arabic-Indic 1
        (["--count", "\uff15"], "is not an integer"),  # fullwidth 5
        (["--seconds", "1_0"], "--seconds '1_0' is not a number (plain ASCII decimal"),
        (["--seconds", "\u0661"], "--seconds '\u0661' is not a number"),
        (["--seconds", "0x10"], "is not a number"),
        (["--seed", "1_0"], "--seed '1_0' is not an integer or None (plain ASCII digits"),
        (["--count", "x" * 5000], "--count 'xxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxx'... (5000 "),
    ],
)
def test_numbers_are_plain_ascii_decimal(capsys, argv, says):
    err = _error(capsys, argv)
    assert says in err and len(err) < 200, err


@pytest.mark.parametrize(
    "argv, says",
    [
        # the field's own range, with the value as typed (not the parser's stand-in)
        (["--seed", "9" * 5000], "--seed 9999999999999999999999999999999999999999... (5000"),
        (["--seed", "9" * 5000], "characters) must be an integer in [0, 2**32)"),
        (["--seed", "99999999999999999999"], "--seed 99999999999999999999 must be an integer in"),
        (["--count", "-99999999999999999999"], "--count -99999999999999999999 is not allowed; use"),
        (["--inner.rate", "1e400"], "--inner.rate 1e400 is not allowed; use (0, 10]"),
        (["--inner.rate", "-1e400"], "--inner.rate -1e400 is not allowed"),
        # a field without an upper bound: the parser's own range
        (["--seconds", "1e400"], "--seconds '1e400' is out of range: numbers are within +-1.8e308"),
        (["--span", "0", "1e999"], "--span '1e999' is out of range"),
    ],
)
def test_huge_numbers_are_shown_as_typed_with_the_allowed_range(capsys, argv, says):
    err = _error(capsys, argv)
    assert says in err and len(err) < 200, err
    assert "9223372036854775808" not in err and "1.797" not in err and " inf " not in err


def test_numbers_that_parse():
    cfg = CMD.parse(["--count", "+7", "--seconds", " 2.5e-3 ", "--seed", "007", "--seed", "None"])
    assert cfg.count == 7 and cfg.seconds == 0.0025 and cfg.seed is None
    assert CMD.parse(["--span", "-inf", "1e-400"]).span == (-float("inf"), 0.0)  # underflow: 0
    assert CMD.parse(["--seed", "4294967295"]).seed == 2**32 - 1


def test_a_list_option_given_twice_is_refused_a_scalar_takes_the_last(capsys):
    err = _error(capsys, ["--run-ups", "0.5", "--run-ups", "nan"])
    assert "--run-ups is given twice; give all its values after one --run-ups" in err
    assert CMD.parse(["--run-ups", "0.5", "1", "2"]).run_ups == (0.5, 1.0, 2.0)
    cfg = CMD.parse(["--count", "3", "--count", "4", "--span", "1", "2", "--span", "3", "4"])
    assert cfg.count == 4 and cfg.span == (3.0, 4.0)
    assert CMD.parse(["--push", "a", "--push", "b"]).push == ("a", "b")  # repeated(): adds


# ---- the lmpc command line (in process) ---------------------------------------------------


def _lmpc(capsys, *argv) -> str:
    assert cli.main(list(argv)) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1, err
    return err.strip()


def test_lmpc_train_refuses_bad_limits_before_making_the_run_folder(capsys, tmp_path):
    run = tmp_path / "t5"
    for argv, says in (
        (["--tracks.run-up-m", "-1"], "tracks.run_up_m=-1.0 is not allowed"),
        (["--ars.n-directions", "100000000"], "ars.n_directions=100000000 is not allowed"),
        (["--tracks.start-range-m", "nan", "1"], "tracks.start_range_m=(nan, 1.0)"),
        (["--tracks.random-count", "5"], "tracks.random_count=5 does nothing without"),
        (["--tracks.random-cover-s", "30"], "tracks.random_cover_s=30.0 does nothing without"),
        (
            ["--tracks.start-range-m", "0", "40"],
            "tracks.start_range_m=(0.0, 40.0) reaches beyond the training tracks; use "
            "-20 <= low <= high <= 26.897 m",
        ),
        (
            ["--tracks.random-tracks", "random:15:0.5:3:run=100"],
            "tracks.random_tracks 'random:15:0.5:3:run=100': run=100 is not allowed; use "
            "0.05 <= M <= 10 m",
        ),
        (["--seed", "9" * 5000], "--seed 9999999999999999999999999999999999999999... (5000"),
    ):
        err = _lmpc(capsys, "train", "rabbit", *argv, "--run-dir", str(run))
        assert err.startswith("lmpc train: error: ") and says in err and len(err) < 250, err
        assert not run.exists()


def test_lmpc_experiment_and_evaluate_refuse_in_one_line(capsys, tmp_path):
    err = _lmpc(capsys, "experiment", "slope_sweep", "--slope-step", "1e-9")
    assert "slope_step=1e-09 makes 4e+10 slopes" in err and "at most 1000" in err
    err = _lmpc(capsys, "evaluate", "p.json", "--track", "0:1", "--seconds", "1e400")
    assert "--seconds 1e400 must be a finite number in (0, " in err
    err = _lmpc(capsys, "evaluate", "p.json", "--track", "0:1", "--seconds", "1_0")
    assert "--seconds '1_0' is not a number" in err
    err = _lmpc(capsys, "evaluate", "p.json", "--track", "0:1", "--seconds", "2", "--push", "t=0.5")
    assert "has no force" in err


def test_export_paths_are_checked_before_training(tmp_path):
    """--export: an empty path, a folder (or a path ending in a separator) are refused
    before anything runs; a missing parent folder is made at the end (accepted here)."""
    from lmpc_jax.train import check_export

    (tmp_path / "adir").mkdir()
    for bad, why in (
        ("", "is empty"),
        (str(tmp_path / "adir") + "/", "is a folder"),
        (str(tmp_path / "adir"), "is a folder"),
    ):
        with pytest.raises(ValueError, match=why):
            check_export(bad)
    assert check_export(str(tmp_path / "x")) == str(tmp_path / "x.json")
    assert check_export(str(tmp_path / "new" / "y.json")) == str(tmp_path / "new" / "y.json")
    assert not (tmp_path / "new").exists()


# ---------------------------------------------------------------------------------------
# one check of an output path whose missing folders are made later (safeio.check_output_path)
# ---------------------------------------------------------------------------------------

PREFIX_NOTE = ": the results are PREFIX.json, .md and .png"
SHARED_REFUSALS = [  # path, then the message of --export, an experiment's --out, plot's --out
    (
        "",
        "--export is empty; give a file path (e.g. policies/my_policy.json)",
        "--out is empty; give a path prefix (e.g. results/my_run)",
        "--out is empty; give a file path (e.g. curves.png)",
    ),
    (
        "adir/",
        "--export 'adir/' ends with '/': that is a folder; give a file path in it "
        "(e.g. adir/my_policy.json)",
        "--out 'adir/' ends with '/': that is a folder; give a path prefix in it "
        "(e.g. adir/my_run)" + PREFIX_NOTE,
        "--out 'adir/' ends with '/': that is a folder; give a file path in it "
        "(e.g. adir/curves.png)",
    ),
    (
        "adir",
        "--export 'adir' is a folder; give a file path in it (e.g. adir/my_policy.json)",
        "--out 'adir' is a folder; give a path prefix in it (e.g. adir/my_run)" + PREFIX_NOTE,
        "--out 'adir' is a folder; give a file path in it (e.g. adir/curves.png)",
    ),
    (
        "afile/deeper/x.png",
        "--export 'afile/deeper/x.png': 'afile' is a file, not a folder",
        "--out 'afile/deeper/x.png': 'afile' is a file, not a folder",
        "--out 'afile/deeper/x.png': 'afile' is a file, not a folder",
    ),
]


@pytest.mark.parametrize("path, export_says, prefix_says, file_says", SHARED_REFUSALS)
def test_export_prefix_and_file_outputs_share_one_check(
    tmp_path, monkeypatch, path, export_says, prefix_says, file_says
):
    """train's --export, an experiment's --out prefix and plot's --out file are refused by
    the same checks (`safeio.check_output_path`), each with its own hint, creating nothing."""
    from lmpc_jax.experiments._common import check_results_prefix
    from lmpc_jax.plots import check_out

    monkeypatch.chdir(tmp_path)
    (tmp_path / "adir").mkdir()
    (tmp_path / "afile").write_text("")
    for check, says in (
        (train.check_export, export_says),
        (check_results_prefix, prefix_says),
        (lambda p: check_out(p, "--out"), file_says),
        (lambda p: safeio.check_output_path(p, "--out", "curves.png"), file_says),
    ):
        with pytest.raises(ValueError) as e:
            check(path)
        assert str(e.value) == says
    assert sorted(os.listdir(tmp_path)) == ["adir", "afile"]  # nothing made


def test_output_paths_whose_folders_are_made_later_are_accepted(tmp_path, monkeypatch):
    from lmpc_jax.experiments._common import check_results_prefix

    monkeypatch.chdir(tmp_path)
    (tmp_path / "x.json").mkdir()  # 'x' becomes x.json: a folder, refused
    with pytest.raises(ValueError, match=r"^--export 'x.json' is a folder; give a file path"):
        train.check_export("x")
    assert safeio.check_output_path("new/deeper/out", "--out", "o") == "new/deeper/out"
    assert train.check_export("new/deeper/p") == "new/deeper/p.json"
    check_results_prefix("new/deeper/run")
    assert os.listdir(tmp_path) == ["x.json"]


def test_experiment_prefix_under_a_file_is_one_line_exit_2(capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "afile").write_text("")
    err = _lmpc(capsys, "experiment", "push_recovery", "--out", "afile/run")
    assert err.endswith(": error: --out 'afile/run': 'afile' is a file, not a folder"), err
    assert "Traceback" not in err and os.listdir(tmp_path) == ["afile"]


def test_random_track_segments_are_at_least_the_minimum_length():
    from lmpc_jax.stats import RandomTrackSpecError, parse_random_tracks

    parse_random_tracks(f"random:10:{terrain.MIN_SEGMENT_M}:1")
    with pytest.raises(RandomTrackSpecError) as e:
        parse_random_tracks("random:5:1e-9:1e-9")
    assert str(e.value) == (
        "--tracks 'random:5:1e-9:1e-9': SEG_MIN_M 1e-9 is not allowed; use "
        "0.01 <= SEG_MIN_M <= SEG_MAX_M <= 1000 m"
    )


def test_experiment_result_prefixes_are_checked_before_any_walk(tmp_path):
    """An experiment's --out is a path prefix (OUT.json, .md, .png): empty, a folder, one
    ending in a separator or one under a file is refused by its config, before the walks
    (an hour-long robustness run used to fail only when it saved)."""
    from lmpc_jax.experiments._common import check_results_prefix
    from lmpc_jax.experiments.push_recovery import PushRecoveryConfig
    from lmpc_jax.experiments.robustness import RobustnessConfig

    (tmp_path / "d").mkdir()
    (tmp_path / "f").write_text("x")
    for bad, why in (
        ("", "is empty"),
        (str(tmp_path / "d"), "is a folder"),
        (str(tmp_path / "d") + "/", "is a folder"),
        (str(tmp_path / "f" / "x"), "is a file, not a folder"),
    ):
        with pytest.raises(ValueError, match=why):
            check_results_prefix(bad)
        for cfg in (SlopeSweepConfig(out=bad), PushRecoveryConfig(out=bad)):
            with pytest.raises(ValueError, match=why):
                cfg.validate()
        with pytest.raises(ValueError, match=why):
            RobustnessConfig(out=bad, seed=9001).validate()
    check_results_prefix(None)
    check_results_prefix(str(tmp_path / "new" / "run"))  # its folders are made when saving
    assert not (tmp_path / "new").exists()


def test_experiment_grids_are_capped_before_any_walk(capsys):
    """The push sweep (directions x durations x phases x forces) and the robustness run
    (conditions x policies x episodes) may imply at most MAX_GRID_WALKS walks: a bigger
    grid is one line giving the total, the cap and the options, before anything walks."""
    from lmpc_jax.experiments import _common, _push_sweep
    from lmpc_jax.experiments.push_recovery import PushRecoveryConfig, sweep
    from lmpc_jax.experiments.robustness import RobustnessConfig
    from lmpc_jax.robots import get_robot

    assert _common.MAX_GRID_WALKS == 200_000
    forces = tuple(float(f) for f in range(1, 3126))  # 2 x 4 x 8 x 3125 + 1 = 200001
    grid = {"directions": ("+x", "-x"), "durations": (0.1, 0.2, 0.3, 0.4), "phases": 8}
    big = PushRecoveryConfig(robot="rabbit", forces=forces, **grid)
    with pytest.raises(ValueError) as e:
        big.validate()
    assert str(e.value) == (
        "the push sweep runs up to 1 + 2 directions x 4 durations x 8 phases x 3125 forces "
        "= 200001 walks; at most 200000 are allowed (fewer --directions, --durations, "
        "--phases or --forces)"
    )
    robot = get_robot("rabbit")
    walks = []
    with pytest.raises(ValueError, match="= 200001 walks; at most 200000"):
        sweep(robot, None, big, simulate=lambda *a: walks.append(a), log=lambda m: None)
    assert walks == []  # not even the unpushed walk
    ok = dataclasses.replace(big, forces=forces[:-1])  # 2 x 4 x 8 x 3124 + 1 = 199937
    assert _push_sweep.check_sweep_size(robot, ok) == 199_937
    ok.validate()
    dataclasses.replace(big, sweep=False).validate()  # no sweep: no walks to count
    PushRecoveryConfig().validate()  # the robots' own grids are far below the cap

    # nominal + latency 0.01, 0.02, 0.03 + presets moderate, hard: 6 conditions x 1 policy
    grid = {"factors": ("latency_s",), "grid": ("latency_s=0,0.01,0.02,0.03",)}
    cfg = RobustnessConfig(robot="rabbit", policies=("seed",), episodes=40_000, **grid)
    with pytest.raises(ValueError) as e:
        cfg.validate()
    assert str(e.value) == (
        "the robustness run walks 6 conditions x 1 policy x 40000 episodes = 240000 "
        "episodes; at most 200000 are allowed (fewer --episodes, --policies, --factors, "
        "--grid values or --presets)"
    )
    dataclasses.replace(cfg, episodes=33_333).validate()  # 199998: allowed
    RobustnessConfig().validate()  # the default plan: far below the cap

    # on the command line: exit 2, that one line, no traceback
    argv = ["--directions", "+x", "-x", "--durations", "0.1", "0.2", "0.3", "0.4"]
    argv += ["--phases", "8", "--forces", *map(str, forces)]
    err = _lmpc(capsys, "experiment", "push_recovery", *argv)
    assert err.endswith(": error: " + str(_refusal(big.validate))), err
    argv = ["--factors", "latency_s", "--grid", "latency_s=0,0.01,0.02,0.03"]
    argv += ["--policies", "seed", "--episodes", "40000", "--dry-run"]
    err = _lmpc(capsys, "experiment", "robustness", *argv)
    assert err.endswith(": error: " + str(_refusal(cfg.validate))), err
    assert "Traceback" not in err


def _refusal(validate) -> ValueError:
    with pytest.raises(ValueError) as e:
        validate()
    return e.value
