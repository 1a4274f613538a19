"""Frozen-dataclass configs as command lines (lmpc_jax.clikit), with one-line errors.

`parse(cls)` reads the config from the command line (nested dataclasses as dotted flags,
`--ars.n-directions 8`), prints `--help` from the field docstrings, and exits 2 with one
line on stderr for bad input, the config's own `validate()` included. `run_main` also turns
the user's mistakes found while running (missing files, bad specs) into that one line.
"""

from __future__ import annotations

import contextlib
import contextvars
import sys

from lmpc_jax import clikit

EXIT_BAD_INPUT = clikit.EXIT_BAD_INPUT

#: the program name the user typed, where a command runs another's main (`lmpc
#: experiment NAME` runs lmpc_jax.experiments.NAME's): it replaces the `prog` those give
_PROG = contextvars.ContextVar("lmpc_prog", default=None)


@contextlib.contextmanager
def prog_as(name: str):
    """Within: `parse` and `run_main` name the program `name` in usage and errors."""
    token = _PROG.set(name)
    try:
        yield
    finally:
        _PROG.reset(token)


def _prog(prog: str | None) -> str:
    return _PROG.get() or prog or "lmpc"


def parse(cls, args=None, default=None, prog: str | None = None):
    """The `cls` instance of the command line `args` (default sys.argv[1:]); unset fields
    keep `default`'s values (an instance of `cls`) or the dataclass defaults."""
    return clikit.Command(cls, _prog(prog)).parse(args, default)


def bad_input_types() -> tuple[type[BaseException], ...]:
    """Exceptions that mean the user's input is wrong (exit 2, one line)."""
    from lmpc_jax.policy_file import PolicyFileError
    from lmpc_jax.robots import UnknownRobotError
    from lmpc_jax.terrain import TrackSpecError
    from lmpc_jax.world.pushes import PushSpecError

    return (
        PolicyFileError,
        UnknownRobotError,
        PushSpecError,
        TrackSpecError,
        clikit.UsageError,
        ValueError,
        FileNotFoundError,
        FileExistsError,
        IsADirectoryError,
        PermissionError,
    )


def fail(prog: str, e: BaseException) -> int:
    """Print `prog: error: <first line of e>` on stderr; the exit code of bad input."""
    msg = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
    print(f"{prog}: error: {msg}", file=sys.stderr)
    return EXIT_BAD_INPUT


def interrupted(prog: str) -> int:
    """Print `prog: interrupted` on stderr; the exit code of an interrupted command (Ctrl-C,
    or SIGTERM where it is raised as `safeio.Terminated`)."""
    from lmpc_jax import safeio

    print(f"{prog}: interrupted", file=sys.stderr)
    return safeio.EXIT_INTERRUPTED


def run_main(cls, fn, argv=None, prog: str = "lmpc"):
    """Parse `cls` from argv, then `fn(cfg)`; bad input exits 2 with one line, an
    interrupt (Ctrl-C; SIGTERM while it trains, `safeio.Terminated`; an error a Ctrl-C
    caused, `safeio.from_interrupt`) 130 with one line. With argv None (the process's own
    command line: a program's main, `python -m experiments.NAME`) the process then ends
    at once (`safeio.end_interrupted`: Python's shutdown could crash with JAX still
    compiling); given argv (another command runs it, or a test), as SystemExit(130)."""
    from lmpc_jax import safeio

    prog = _prog(prog)
    if argv is None:  # (a Ctrl-C in an import is raised once it is done)
        safeio.interrupts_after_imports()
    cfg = parse(cls, argv, prog=prog)
    try:
        fn(cfg)
    except KeyboardInterrupt:
        pass
    except Exception as e:
        if not safeio.from_interrupt(e):
            if isinstance(e, bad_input_types()):
                raise SystemExit(fail(prog, e)) from None
            raise
    else:
        return 0
    code = interrupted(prog)
    if argv is None:
        safeio.end_interrupted()
    raise SystemExit(code) from None
