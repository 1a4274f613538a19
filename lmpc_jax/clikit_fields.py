"""How dataclass fields become command-line options (the type rules of `lmpc_jax.clikit`)."""

from __future__ import annotations

import ast
import dataclasses
import functools
import inspect
import math
import re
import sys
import textwrap
import types
import typing

MISSING = dataclasses.MISSING
_KEY = "clikit"
_TRUE, _FALSE = ("true", "yes", "1", "on"), ("false", "no", "0", "off")


class UsageError(Exception):
    """Bad command-line input; its message is the one line the user sees."""


class OutOfRangeError(UsageError):
    """A number too large for any option (|n| >= 2**63, or a float beyond +-1.8e308).

    `stand_in` is the nearest value the parser can hold (+-2**63, +-float max): the config
    is checked with it, so that the field's own check can say the allowed range, and its
    message then shows the number as typed (`Command.build`)."""

    def __init__(self, message: str, stand_in):
        super().__init__(message)
        self.stand_in = stand_in


def positional(default=MISSING, *, metavar: str | None = None, choices=None):
    """A positional argument (required unless it has a default)."""
    return _field(default, positional=True, metavar=metavar, choices=choices)


def repeated(default=()):
    """A tuple[str, ...] option taking one value per occurrence: `--push A --push B`."""
    return _field(default, repeated=True)


def remainder(metavar: str = "ARGS"):
    """Every token after the other positionals, verbatim (to hand on to another CLI)."""
    return _field((), positional=True, remainder=True, metavar=metavar)


def _field(default, **meta):
    meta = {k: v for k, v in meta.items() if v is not None}
    return dataclasses.field(default=default, metadata={_KEY: meta})


def first_line(e: BaseException) -> str:
    text = str(e).strip()
    return text.splitlines()[0] if text else type(e).__name__


def _class_node(klass):
    try:
        node = ast.parse(textwrap.dedent(inspect.getsource(klass))).body[0]
    except (OSError, TypeError, SyntaxError, IndexError):
        return None
    return node if isinstance(node, ast.ClassDef) else None


@functools.cache
def docs(cls) -> tuple[str, dict[str, str]]:
    """(class docstring, {field: the string literal under it}) read from the source."""
    fields: dict[str, str] = {}
    for klass in reversed(cls.__mro__[:-1]):
        node = _class_node(klass)
        body = node.body if node is not None else []
        for a, b in zip(body, body[1:], strict=False):
            doc = b.value if isinstance(b, ast.Expr) else None
            if (
                isinstance(a, ast.AnnAssign)
                and isinstance(a.target, ast.Name)
                and isinstance(doc, ast.Constant)
                and isinstance(doc.value, str)
            ):
                fields[a.target.id] = " ".join(doc.value.split())
    node = _class_node(cls)
    return (ast.get_docstring(node) or "") if node is not None else "", fields


# ---- values -------------------------------------------------------------------------------


#: numbers on the command line: plain ASCII decimal (int() and float() also take '1_0',
#: other scripts' digits ('١', '５') and more; the track and push specs refuse them too)
_INT_TEXT = re.compile(r"[ \t]*[-+]?[0-9]+[ \t]*", re.ASCII)
_FLOAT_TEXT = re.compile(
    r"[ \t]*[-+]?(?:(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][-+]?[0-9]+)?|inf|infinity|nan)[ \t]*",
    re.ASCII | re.IGNORECASE,
)
#: integers of every option are within +-(INT_LIMIT - 1); seeds and counts are far smaller
INT_LIMIT = 2**63
#: longest part of a value an error message shows
SHOW_CHARS = 40


def show(tok: str, quote: bool = True) -> str:
    """`tok` for an error message: quoted (repr), cut to SHOW_CHARS characters."""
    tok = str(tok)
    if len(tok) <= SHOW_CHARS:
        return repr(tok) if quote else tok.strip()
    head = repr(tok[:SHOW_CHARS]) if quote else tok[:SHOW_CHARS]
    return f"{head}... ({len(tok)} characters)"


def _conv_int(tok):
    if not _INT_TEXT.fullmatch(tok):
        raise UsageError("is not an integer (plain ASCII digits, e.g. 12 or -3)")
    digits = tok.strip().lstrip("+-").lstrip("0")
    value = int(tok) if len(digits) <= 19 else None  # (int() refuses 4300+ digits)
    if value is None or abs(value) >= INT_LIMIT:
        sign = -1 if tok.strip().startswith("-") else 1
        msg = "is out of range: integers are within +-(2**63 - 1)"
        raise OutOfRangeError(msg, sign * INT_LIMIT)
    return value


def _conv_float(tok):
    if not _FLOAT_TEXT.fullmatch(tok):
        raise UsageError("is not a number (plain ASCII decimal, e.g. 2.5 or -1e-3)")
    value = float(tok)
    if math.isinf(value) and "inf" not in tok.lower():  # '1e400': not a float, nor inf
        stand_in = math.copysign(sys.float_info.max, value)
        raise OutOfRangeError("is out of range: numbers are within +-1.8e308 (or inf)", stand_in)
    return value


def _conv_bool(tok):
    if tok.lower() in _TRUE + _FALSE:
        return tok.lower() in _TRUE
    raise UsageError("is not a boolean (true or false)")


def _choices_conv(choices):
    by_text = {str(c): c for c in choices}

    def conv(tok):
        if tok in by_text:
            return by_text[tok]
        raise UsageError(f"is not one of: {', '.join(by_text)}")

    return conv, "{" + ",".join(by_text) + "}"


def _scalar(tp, where):
    """(converter str -> value, metavar) of one value of type `tp`."""
    if typing.get_origin(tp) is typing.Literal:
        return _choices_conv(typing.get_args(tp))
    simple = {str: (str, "STR"), int: (_conv_int, "INT"), float: (_conv_float, "FLOAT")}
    if tp in simple:
        return simple[tp]
    if tp is bool:
        return _conv_bool, "{true,false}"
    raise TypeError(f"{where}: clikit cannot read a {tp!r} from the command line")


@dataclasses.dataclass
class Opt:
    """One leaf field of the command line."""

    path: tuple[str, ...]  # field names from the top dataclass, ('ars', 'n_directions')
    flag: str  # '--ars.n-directions' (or the metavar of a positional)
    help: str
    default: typing.Any  # MISSING: required
    convs: tuple = ()  # converter per value (the last repeats); () for a bool flag
    need: int = 1  # values per occurrence: at least `need`, at most `take`
    take: float = 1
    optional: bool = False  # `X | None`: the value None is allowed
    metavar: str = ""
    positional: bool = False
    required: bool = False
    repeated: bool = False
    remainder: bool = False
    is_tuple: bool = False
    accumulate: bool = False  # repeated(): every occurrence adds its value
    many: bool = False  # tuple[X, ...]: any number of values after one flag
    choices: tuple = ()

    @property
    def negation(self) -> str:
        head, _, name = self.flag.rpartition(".")
        return f"{head}.no-{name}" if head else "--no-" + self.flag[2:]

    def convert(self, toks: list[str], out_of_range: list | None = None):
        """The value of the tokens; UsageError naming the flag and the token (cut short).
        A number out of range for any option (`OutOfRangeError`) becomes its stand-in where
        `out_of_range` is a list, which gets (Opt, token, error), else is refused."""
        if self.optional and toks == ["None"]:
            return None
        vals = []
        for i, tok in enumerate(toks):
            try:
                vals.append(self.convs[min(i, len(self.convs) - 1)](tok))
            except OutOfRangeError as e:
                if out_of_range is None:
                    raise UsageError(f"{self.flag} {show(tok)} {e}") from None
                out_of_range.append((self, tok, e))
                vals.append(e.stand_in)
            except UsageError as e:
                what, paren, hint = str(e).partition(" (")  # 'or None' before the hint
                alt = " or None" if self.optional else ""
                raise UsageError(f"{self.flag} {show(tok)} {what}{alt}{paren}{hint}") from None
        return tuple(vals) if self.is_tuple else vals[0]


def _field_default(f: dataclasses.Field, base):
    """The value an unset field keeps: `base`'s, else the dataclass default (or MISSING)."""
    if base is not None:
        return getattr(base, f.name)
    if f.default is not MISSING:
        return f.default
    return f.default_factory() if f.default_factory is not MISSING else MISSING


def _read_type(o: Opt, tp, choices, where: str) -> None:
    """Set how `o` reads its values from its type: arity, converters, metavar."""
    if typing.get_origin(tp) in (typing.Union, types.UnionType):
        rest = [a for a in typing.get_args(tp) if a is not type(None)]
        if len(rest) != 1:
            raise TypeError(f"{where}: only `X | None` unions are supported")
        tp, o.optional = rest[0], True
    if tp is bool and not o.optional and not o.positional:
        o.need = o.take = 0  # --flag / --no-flag
    elif typing.get_origin(tp) is tuple:
        args, o.is_tuple = typing.get_args(tp), True
        if len(args) == 2 and args[1] is Ellipsis:
            conv, mv = _choices_conv(choices) if choices else _scalar(args[0], where)
            o.convs, o.metavar = (conv,), mv if o.repeated else f"{mv} [{mv} ...]"
            o.take = 1 if o.repeated else float("inf")
            o.accumulate, o.many = o.repeated, not o.repeated
        else:
            pairs = [_scalar(a, where) for a in args]
            o.convs, o.need = tuple(c for c, _ in pairs), len(args)
            o.take, o.metavar = len(args), " ".join(m for _, m in pairs)
    else:
        conv, o.metavar = _choices_conv(choices) if choices else _scalar(tp, where)
        o.convs = (conv,)
    if o.optional:
        o.metavar += "|None"


def options(cls, meta_over: dict, prefix=(), base=None):
    """Opt for every leaf field of `cls` (depth first), and a (path, doc) per nested group.

    `meta_over`: {'dotted.field': metadata} on top of the fields' own clikit metadata."""
    hints = typing.get_type_hints(cls)
    field_docs = docs(cls)[1]
    for f in dataclasses.fields(cls):
        if not f.init:
            continue
        path = prefix + (f.name,)
        dotted = ".".join(path)
        meta = {**f.metadata.get(_KEY, {}), **meta_over.get(dotted, {})}
        default, tp = _field_default(f, base), hints[f.name]
        doc = meta.get("help") or field_docs.get(f.name, "")
        if dataclasses.is_dataclass(tp):
            yield (path, doc or " ".join(docs(tp)[0].split("\n\n")[0].split()))
            yield from options(tp, meta_over, path, None if default is MISSING else default)
            continue
        flag = "--" + ".".join(p.replace("_", "-") for p in path)
        o = Opt(path, flag, doc, default, required=bool(meta.get("required")))
        o.positional, o.remainder = bool(meta.get("positional")), bool(meta.get("remainder"))
        o.repeated, o.choices = bool(meta.get("repeated")), tuple(meta.get("choices") or ())
        if o.remainder:
            o.metavar = meta.get("metavar", "ARGS")
        else:
            _read_type(o, tp, o.choices, dotted)
        if o.positional:
            o.flag = o.metavar = meta.get("metavar") or f.name.upper()
        yield o


def by_path(values: dict) -> dict:
    """{('ars', 'n'): 8} -> {'ars': {'n': 8}}"""
    tree: dict = {}
    for path, v in values.items():
        node = tree
        for name in path[:-1]:
            node = node.setdefault(name, {})
        node[path[-1]] = v
    return tree


def build_instance(cls, base, tree):
    """`base` (or cls()) with the values in `tree`; nested dataclasses rebuilt with theirs."""
    hints = typing.get_type_hints(cls)
    kwargs = {}
    for f in dataclasses.fields(cls):
        if f.name not in tree:
            continue
        if isinstance(tree[f.name], dict):
            if base is not None:
                sub = getattr(base, f.name)
            elif f.default is not MISSING:
                sub = f.default
            else:
                sub = f.default_factory() if f.default_factory is not MISSING else None
            kwargs[f.name] = build_instance(hints[f.name], sub, tree[f.name])
        else:
            kwargs[f.name] = tree[f.name]
    if base is None:
        return cls(**kwargs)
    return dataclasses.replace(base, **kwargs) if kwargs else base


def conv_bool_flag(o: Opt, tok: str) -> bool:
    try:
        return _conv_bool(tok)
    except UsageError as e:
        raise UsageError(f"{o.flag} {show(tok)} {e}; or use {o.flag} / {o.negation}") from None
