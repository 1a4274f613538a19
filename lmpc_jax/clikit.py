"""Frozen dataclasses as command lines: one flag per field, help from the field docstrings.

    @dataclasses.dataclass(frozen=True, kw_only=True)
    class Evaluate:
        '''Run a policy on a track.'''

        policy: str = clikit.positional(metavar="POLICY")
        '''exported policy (.json)'''
        seconds: float = 10.0
        '''simulated time (s)'''

    cfg = clikit.Command(Evaluate, prog="lmpc evaluate").parse(argv)

A field `run_dir` is the flag `--run-dir`; a nested dataclass prefixes its fields with its
name (`--ars.pushes.fx-n`). Types: str, int, float, Literal[...] (choices), bool (`--flag`
sets True, `--no-flag` False, `--flag=false` too), `X | None` (a value or `None`),
tuple[X, X] (exactly that many values), tuple[X, ...] (one or more, all after one flag:
`--run-ups 0.5 1.5`; giving such a flag twice is refused, as whether the second adds to the
first or replaces it would be a guess; a scalar or tuple[X, X] flag given twice takes the
last). Numbers are plain ASCII decimal (`1_0`, `١` and `1e400` are refused; integers within
+-(2**63 - 1)). `positional()`, `repeated()` (one value per `--flag`, every occurrence adds
one) and `remainder()` (every later token, verbatim) mark fields; for classes you do not
own, `Command(cls, prog, meta={"robot": {"positional": True, "required": True, "choices":
ROBOTS, "metavar": "ROBOT"}})` does.
`--help` shows each field's type, default and docstring (the string literal under it).

A value may start with '-' (`--track -10:10`, `--seed -1`); only `-h` and tokens starting
with `--` end an option's values (`--name=--odd` passes one anyway). Bad input exits 2 with
one line on stderr, naming the option and its value as typed (cut to 40 characters); then
the dataclass's own checks (`__post_init__`, `validate()`) run and a ValueError from them
ends the same way.
"""

from __future__ import annotations

import dataclasses
import difflib
import re
import sys
import textwrap
import typing

from lmpc_jax.clikit_fields import (
    MISSING,
    Opt,
    UsageError,
    build_instance,
    by_path,
    conv_bool_flag,
    docs,
    first_line,
    options,
    positional,
    remainder,
    repeated,
    show,
)

__all__ = ["Command", "UsageError", "docs", "positional", "remainder", "repeated"]
EXIT_BAD_INPUT = 2
_NUMBER = re.compile(r"^-(\d|\.\d|inf|nan)", re.IGNORECASE)


class _HelpRequested(Exception):  # noqa: N818 (not an error: -h)
    def __init__(self, values):
        super().__init__("--help")
        self.values = values


# ---- the parser ----------------------------------------------------------------------------


def _is_value(tok: str) -> bool:
    return not tok.startswith("--") and tok != "-h"


class Command:
    """The command line of the dataclass `cls`; `parse(argv)` returns an instance."""

    def __init__(self, cls, prog: str, *, meta: dict | None = None, epilog: str = ""):
        if not dataclasses.is_dataclass(cls):
            raise TypeError(f"{cls!r} is not a dataclass")
        self.cls, self.prog, self.epilog = cls, prog, epilog
        self.items = list(options(cls, meta or {}))
        self.opts = [o for o in self.items if isinstance(o, Opt)]
        self.positionals = [o for o in self.opts if o.positional]
        if any(o.remainder for o in self.positionals[:-1]):
            raise TypeError(f"{cls.__name__}: remainder() must be the last positional field")
        self.flags: dict[str, tuple[Opt, bool]] = {}
        # (Opt, token, OutOfRangeError) of the numbers of the last parse_args too large for
        # any option: `build` checks the config with their stand-ins, then refuses them
        self.out_of_range: list = []
        for o in self.opts:
            if not o.positional:
                self.flags[o.flag] = (o, False)
                if o.take == 0:
                    self.flags[o.negation] = (o, True)
                    self.flags["--no-" + o.flag[2:]] = (o, True)

    # parsing

    def parse(self, argv=None, default=None):
        """argv -> instance (validated); prints help / one error line and exits otherwise.

        `default`: the instance whose values unset flags keep, or a function of the parsed
        values ({field path: value}) that returns it (e.g. per-robot defaults)."""
        argv = sys.argv[1:] if argv is None else list(argv)
        try:
            return self.build(self.parse_args(argv), default)
        except _HelpRequested as h:
            print(self.help(self._help_default(default, h.values)))
            raise SystemExit(0) from None
        except UsageError as e:
            print(f"{self.prog}: error: {e}", file=sys.stderr)
            raise SystemExit(EXIT_BAD_INPUT) from None

    def parse_args(self, argv: list[str]) -> dict[tuple[str, ...], typing.Any]:
        """The values on the command line, {field path: value}; UsageError if malformed."""
        values: dict = {}
        self.out_of_range = []
        k, i, only_positional, last = 0, 0, False, None
        while i < len(argv):
            tok = argv[i]
            i += 1
            if k < len(self.positionals) and self.positionals[k].remainder:
                values[self.positionals[k].path] = tuple(argv[i - 1 :])
                break
            if not only_positional and tok == "--":
                only_positional = True
            elif not only_positional and tok in ("-h", "--help"):
                raise _HelpRequested(values)
            elif not only_positional and tok.startswith("--"):
                last, n = self._option(tok, argv, i, values)
                i += n
            elif not only_positional and tok[:1] == "-" and tok != "-" and not _NUMBER.match(tok):
                raise UsageError(f"unknown option {show(tok, quote=False)}{self._suggest(tok)}")
            elif k < len(self.positionals):
                o = self.positionals[k]
                values[o.path] = o.convert([tok], self.out_of_range)
                k, last = k + 1, None
            else:
                raise UsageError(f"unexpected argument {show(tok)}{self._why_stray(last)}")
        return values

    def _option(self, tok, argv, i, values):
        """Read the option `tok` and its values from argv[i:]; (Opt, tokens consumed)."""
        name, eq, inline = tok.partition("=")
        o, negated = self._lookup(name)
        if o.take == 0:
            if eq and negated:
                raise UsageError(f"{name} takes no value")
            values[o.path] = conv_bool_flag(o, inline) if eq else not negated
            return o, 0
        toks = [inline] if eq else []
        n = 0
        while i + n < len(argv) and len(toks) < o.take and _is_value(argv[i + n]):
            toks.append(argv[i + n])
            n += 1
        if not (o.optional and toks == ["None"]) and len(toks) < o.need:
            if not toks:
                raise UsageError(f"{o.flag} needs a value ({o.metavar})")
            raise UsageError(f"{o.flag} takes {o.need} values ({o.metavar}), got {len(toks)}")
        if o.many and o.path in values:
            one = o.metavar.split(" [")[0]
            raise UsageError(
                f"{o.flag} is given twice; give all its values after one {o.flag} "
                f"({o.flag} {one} {one} ...)"
            )
        value = o.convert(toks, self.out_of_range)
        old = values.get(o.path)
        if o.accumulate and isinstance(old, tuple) and value is not None:
            value = old + value
        values[o.path] = value
        return o, n

    def _lookup(self, name: str) -> tuple[Opt, bool]:
        key = name.replace("_", "-")
        if key in self.flags:
            return self.flags[key]
        raise UsageError(f"unknown option {show(name, quote=False)}{self._suggest(key)}")

    def _suggest(self, name: str) -> str:
        close = difflib.get_close_matches(name, [*self.flags, "--help"], n=1, cutoff=0.7)
        return f"; did you mean {close[0]}?" if close else f" (see {self.prog} --help)"

    def _why_stray(self, last: Opt | None) -> str:
        if last is not None and last.take == 0:
            return f" ({last.flag} takes no value; use {last.flag} or {last.negation})"
        if last is not None and last.take == last.need:
            n = last.need
            return f" ({last.flag} takes {n} value{'s' if n > 1 else ''})"
        return "" if self.positionals else f" ({self.prog} takes no positional arguments)"

    def _check_required(self, values, base_given: bool, meta_only=False):
        missing = [
            o
            for o in self.opts
            if o.path not in values
            and (o.required or (not meta_only and not base_given and o.default is MISSING))
        ]
        for o in missing:
            if o.positional:
                also = f" (one of: {', '.join(map(str, o.choices))})" if o.choices else ""
                raise UsageError(f"missing {o.flag}{also}" + (f": {o.help}" if not also else ""))
        if missing:
            names = ", ".join(o.flag for o in missing)
            raise UsageError(f"missing required option{'s' if len(missing) > 1 else ''} {names}")

    def build(self, values: dict, default=None):
        """The instance from parsed values; UsageError when its own checks refuse them."""
        self._check_required(values, base_given=False, meta_only=True)
        try:
            base = default(values) if callable(default) else default
            self._check_required(values, base_given=base is not None)
            cfg = build_instance(self.cls, base, by_path(values))
            validate = getattr(cfg, "validate", None)
            if callable(validate):
                validate()
        except ValueError as e:
            raise UsageError(self._as_typed(first_line(e))) from None
        for o, tok, e in self.out_of_range:  # the config takes the stand-in: refuse it
            raise UsageError(f"{o.flag} {show(tok)} {e}")
        return cfg

    def _as_typed(self, message: str) -> str:
        """A check's message with the stand-in of an out-of-range number as the user typed
        it: '--seed 9223372036854775808 must be ...' -> '--seed 99999... must be ...'."""
        for _, tok, e in self.out_of_range:
            v = e.stand_in
            for text in dict.fromkeys((repr(v), str(v), f"{v:g}")):
                if text in message:
                    return message.replace(text, show(tok, quote=False))
        return message

    def _help_default(self, default, values):
        if not callable(default):
            return default
        try:
            self._check_required(values, base_given=False, meta_only=True)
            return default(values)
        except (UsageError, ValueError):
            return None

    # help

    def usage(self) -> str:
        """'lmpc evaluate POLICY --track STR --seconds FLOAT [options]'"""
        words = [self.prog]
        for o in self.positionals:
            if o.remainder:
                words.append(f"[{o.metavar} ...]")
            else:
                words.append(o.flag if o.default is MISSING or o.required else f"[{o.flag}]")
        for o in self.opts:
            if not o.positional and (o.required or o.default is MISSING):
                words.append(f"{o.flag} {o.metavar}".strip())
        return " ".join(words + (["[options]"] if self.flags else []))

    def help(self, default=None) -> str:
        """Usage, the class docstring, and every option with its type, default and doc;
        defaults are those of the instance `default` where given."""
        out = ["usage: " + self.usage()]
        if docs(self.cls)[0]:
            out += ["", docs(self.cls)[0]]
        if self.positionals:
            out += ["", "positional arguments:"]
            for o in self.positionals:
                out += _entry(f"{o.metavar} ..." if o.remainder else o.flag, self._text(o, default))
        groups: dict[tuple, list] = {(): ["options:", *_entry("-h, --help", "show this help")]}
        for item in self.items:
            if isinstance(item, tuple):  # a nested dataclass: (path, doc)
                head = f"{'.'.join(item[0])} options" + (f": {item[1]}" if item[1] else "")
                groups[item[0]] = textwrap.wrap(head, _WIDTH)
            elif not item.positional:
                left = f"{item.flag} {item.metavar}"
                if item.take == 0:
                    left = f"{item.flag}, {item.negation}"
                groups[item.path[:-1]] += _entry(left, self._text(item, default))
        for lines in groups.values():
            out += ["", *lines]
        if self.epilog:
            out += ["", *textwrap.wrap(self.epilog, _WIDTH)]
        return "\n".join(out)

    def _text(self, o: Opt, default) -> str:
        text = o.help
        if o.choices and o.positional:
            text += f" (one of: {', '.join(map(str, o.choices))})"
        if o.remainder:
            return text
        if o.repeated:
            text += "; repeatable"
        value = o.default
        if default is not None:
            value = default
            for name in o.path:
                value = getattr(value, name)
        if o.required or value is MISSING:
            return text if o.positional else f"{text} (required)".strip()
        if o.repeated and value == ():
            return text
        return f"{text} (default: {_show(value)})".strip()


_WIDTH, _COLUMN = 100, 26


def _show(value) -> str:
    if isinstance(value, tuple):
        return " ".join(map(str, value)) if value else "empty"
    return repr(value) if value == "" else str(value)


def _entry(left: str, text: str) -> list[str]:
    """'  --flag META   text' with the text wrapped in a column (argparse's layout)."""
    body = textwrap.wrap(text, _WIDTH - _COLUMN) or [""]
    head = "  " + left
    if len(head) <= _COLUMN - 2:
        lines = [head.ljust(_COLUMN) + body[0]] + [" " * _COLUMN + ln for ln in body[1:]]
    else:
        lines = [head] + [" " * _COLUMN + ln for ln in body]
    return [ln.rstrip() for ln in lines]
