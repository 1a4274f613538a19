"""lmpc_jax.clikit, the command-line framework of `lmpc` and the experiments, on a small config."""

import dataclasses
from typing import Literal

import pytest

from lmpc_jax import clikit, config_cli


@dataclasses.dataclass(frozen=True)
class _Sub:
    """Deepest settings."""

    level: int = 1
    """a level"""


@dataclasses.dataclass(frozen=True)
class _Inner:
    """Inner settings."""

    gain: float = 1.0
    """a gain"""
    span: tuple[float, float] = (0.0, 1.0)
    """a range"""
    on: bool = True
    """a switch"""
    sub: _Sub = _Sub()

    def __post_init__(self):
        if self.gain < 0:
            raise ValueError(f"gain={self.gain!r} must be >= 0")


@dataclasses.dataclass(frozen=True, kw_only=True)
class _Outer:
    """A small config."""

    path: str = clikit.positional(default="a.json", metavar="PATH")
    """where it reads"""
    count: int = 3
    """how many"""
    limit: int | None = None
    """an optional cap"""
    names: tuple[str, ...] = ("a",)
    """some names"""
    mode: Literal["fast", "slow"] = "fast"
    """speed"""
    inner: _Inner = _Inner()
    flag: bool = False
    """a flag"""
    push: tuple[str, ...] = clikit.repeated()
    """one per --push"""

    def validate(self):
        if self.count > 100:
            raise ValueError(f"--count {self.count} must be <= 100")


OUTER = clikit.Command(_Outer, prog="outer")


def test_parser_reads_nested_flags_tuples_none_and_negative_values():
    cfg = OUTER.parse(
        ["x.json", "--count", "-2", "--limit", "None", "--inner.gain=2.5"]
        + ["--inner.span", "-1", "1e3", "--names", "b", "-c", "d", "--mode", "slow"]
        + ["--flag", "--inner.no-on", "--inner.sub.level", "-7", "--push", "p", "--push=-q"]
    )
    assert cfg.path == "x.json" and cfg.count == -2 and cfg.limit is None
    assert cfg.inner.gain == 2.5 and cfg.inner.span == (-1.0, 1000.0)
    assert isinstance(cfg.inner.span[0], float) and cfg.inner.sub.level == -7
    assert cfg.names == ("b", "-c", "d") and cfg.mode == "slow" and cfg.push == ("p", "-q")
    assert cfg.flag is True and cfg.inner.on is False
    # the defaults, a value for the optional, --flag=false, underscores, `--` before a path
    assert OUTER.parse([]) == _Outer()
    cfg = OUTER.parse(["--limit=7", "--flag=false", "--inner.sub.level", "2"])
    assert cfg.limit == 7 and cfg.flag is False and cfg.inner.sub.level == 2
    assert OUTER.parse(["--inner.span", "1", "2"]) == OUTER.parse(["--inner.span=1", "2"])
    assert OUTER.parse(["--count", "5", "--", "-odd.json"]).path == "-odd.json"
    # unset flags keep a given default instance (nested too)
    base = _Outer(count=9, inner=_Inner(gain=4.0, span=(2.0, 3.0)))
    cfg = OUTER.parse(["--inner.span", "5", "6"], default=base)
    assert cfg.count == 9 and cfg.inner.gain == 4.0 and cfg.inner.span == (5.0, 6.0)


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--count", "x"], "--count 'x' is not an integer"),
        (["--inner.gain", "fast"], "--inner.gain 'fast' is not a number"),
        (["--inner.span", "1"], "--inner.span takes 2 values (FLOAT FLOAT), got 1"),
        (["--inner.span", "1", "--count", "2"], "--inner.span takes 2 values"),
        (["p", "--inner.span", "1", "2", "3"], "unexpected argument '3' (--inner.span takes 2"),
        (["--cuont", "1"], "unknown option --cuont; did you mean --count?"),
        (["-x"], "unknown option -x"),
        (["--flag=maybe"], "--flag 'maybe' is not a boolean"),
        (["--no-flag=1"], "--no-flag takes no value"),
        (["p", "--flag", "yes"], "unexpected argument 'yes' (--flag takes no value"),
        (["--mode", "medium"], "--mode 'medium' is not one of: fast, slow"),
        (["--limit"], "--limit needs a value (INT|None)"),
        (["--limit", "1.5"], "--limit '1.5' is not an integer or None"),
        (["--names"], "--names needs a value"),
        (["a", "b"], "unexpected argument 'b'"),
        (["--inner.gain", "-1"], "gain=-1.0 must be >= 0"),  # __post_init__
        (["--count", "101"], "--count 101 must be <= 100"),  # validate()
    ],
)
def test_parser_refuses_bad_input_in_one_line(capsys, argv, message):
    with pytest.raises(SystemExit) as e:
        OUTER.parse(argv)
    assert e.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("outer: error: ") and message in err, err


def test_parser_help_lists_types_defaults_and_field_docstrings(capsys):
    with pytest.raises(SystemExit) as e:
        OUTER.parse(["--count", "2", "--help", "--count", "x"])  # help first
    assert e.value.code == 0
    text = capsys.readouterr().out
    assert text.startswith("usage: outer [PATH] [options]") and "A small config." in text
    for needle in (
        "PATH",
        "where it reads",
        "--count INT",
        "how many (default: 3)",
        "--limit INT|None",
        "--names STR [STR ...]",
        "--mode {fast,slow}",
        "--flag, --no-flag",
        "inner options: Inner settings.",
        "--inner.span FLOAT FLOAT",
        "a range (default: 0.0 1.0)",
        "--inner.on, --inner.no-on",
        "--inner.sub.level INT",
        "one per --push; repeatable",
    ):
        assert needle in text, needle


def test_required_fields_and_the_config_cli_api(capsys):
    @dataclasses.dataclass(frozen=True, kw_only=True)
    class Need:
        src: str = clikit.positional()
        """input"""
        rate: float
        """a rate"""

    cmd = clikit.Command(Need, prog="need")
    assert cmd.usage() == "need SRC --rate FLOAT [options]"
    assert cmd.parse(["s", "--rate", "-0.5"]) == Need(src="s", rate=-0.5)
    for argv, message in (
        (["--rate", "1"], "missing SRC"),
        (["s"], "missing required option --rate"),
    ):
        with pytest.raises(SystemExit):
            cmd.parse(argv)
        assert message in capsys.readouterr().err
    cfg = config_cli.parse(_Outer, ["--count", "4"], default=_Outer(names=("z",)), prog="p")
    assert cfg.count == 4 and cfg.names == ("z",)

    def missing(cfg):
        raise FileNotFoundError(f"{cfg.path} does not exist\nsecond line")

    with pytest.raises(SystemExit) as e:
        config_cli.run_main(_Outer, missing, ["nope.json"], prog="p")
    assert e.value.code == 2 and capsys.readouterr().err == "p: error: nope.json does not exist\n"
    assert config_cli.run_main(_Outer, lambda cfg: None, [], prog="p") == 0
