"""Frozen-dataclass configs as command lines (tyro), with one-line errors.

tyro draws its parse errors as a box of several lines; a researcher's scripts want one
line naming the bad value and exit code 2. `parse` captures tyro's message, folds it
into one line, and then runs the config's own `validate()` (out-of-range values).
"""

from __future__ import annotations

import contextlib
import io
import re
import sys

EXIT_BAD_INPUT = 2
_BOX = re.compile(r"[│╭╮╰╯─┃━┏┓┗┛]+")


def _one_line(text: str) -> str:
    lines = [_BOX.sub("", ln).strip() for ln in text.splitlines()]
    lines = [
        ln
        for ln in lines
        if ln
        and not ln.lower().startswith("for full helptext")
        and not ln.lower().startswith("usage:")
    ]
    return " ".join(lines) if lines else "invalid arguments"


def parse(cls, args=None, default=None, prog: str | None = None):
    """tyro.cli(cls) that exits 2 with one line on stderr for bad input."""
    import tyro

    err = io.StringIO()
    try:
        with contextlib.redirect_stderr(err):
            kwargs = {"args": args, "prog": prog}
            if default is not None:
                kwargs["default"] = default
            cfg = tyro.cli(cls, **kwargs)
    except SystemExit as e:
        if e.code in (0, None):
            sys.stderr.write(err.getvalue())
            raise
        print(f"{prog or 'lmpc'}: error: {_one_line(err.getvalue())}", file=sys.stderr)
        raise SystemExit(EXIT_BAD_INPUT) from None
    validate = getattr(cfg, "validate", None)
    if callable(validate):
        try:
            validate()
        except ValueError as e:
            print(f"{prog or 'lmpc'}: error: {str(e).splitlines()[0]}", file=sys.stderr)
            raise SystemExit(EXIT_BAD_INPUT) from None
    return cfg


def bad_input_types() -> tuple[type[BaseException], ...]:
    """Exceptions that mean the user's input is wrong (exit 2, one line)."""
    from lmpc_jax.policy_file import PolicyFileError
    from lmpc_jax.robots import UnknownRobotError
    from lmpc_jax.scenario import PushSpecError
    from lmpc_jax.terrain import TrackSpecError

    return (
        PolicyFileError,
        UnknownRobotError,
        PushSpecError,
        TrackSpecError,
        ValueError,
        FileNotFoundError,
        FileExistsError,
        IsADirectoryError,
        PermissionError,
    )


def run_main(cls, fn, argv=None, prog: str = "lmpc"):
    """Parse `cls` from argv, then `fn(cfg)`; bad input exits 2 with one line."""
    cfg = parse(cls, argv, prog=prog)
    try:
        fn(cfg)
    except bad_input_types() as e:
        msg = str(e).splitlines()[0] if str(e) else type(e).__name__
        print(f"{prog}: error: {msg}", file=sys.stderr)
        raise SystemExit(EXIT_BAD_INPUT) from None
    return 0
