"""The `lmpc` program (pyproject.toml [project.scripts]): `lmpc_jax.cli.main` behind a guard
for its start-up.

A Ctrl-C while `lmpc_jax.cli` and what it needs are imported (the first moments of `lmpc
...`) gives the one line a command's interrupt gives ('lmpc train: interrupted', 'lmpc:
interrupted' before a command is named) and exit 130, not a KeyboardInterrupt traceback.
This module imports only the standard library's `sys` before that guard; what Python
itself does before it runs (its start-up, site-packages' .pth files) is outside it.
"""

from __future__ import annotations

import sys

#: the names of lmpc_jax.cli.COMMANDS (a test keeps them equal), for the line of a Ctrl-C
#: that lands before lmpc_jax.cli is imported
COMMAND_NAMES = ("train", "export", "evaluate", "plot", "render", "view", "experiment")


def prog(argv: list[str]) -> str:
    """The program name in messages: 'lmpc COMMAND' once a known command is named."""
    return f"lmpc {argv[0]}" if argv and argv[0] in COMMAND_NAMES else "lmpc"


def main() -> int:
    """Run `lmpc` with sys.argv; its exit code (an interrupt ends the process itself, 130)."""
    try:
        from lmpc_jax import safeio

        safeio.interrupts_after_imports()  # (a Ctrl-C in an import: raised after it)
        from lmpc_jax import cli

        return cli.main()  # (it ends an interrupted command itself: exit 130)
    except KeyboardInterrupt:
        pass
    except Exception as e:  # an error a Ctrl-C caused (an extension's failed start-up)?
        from lmpc_jax import safeio

        if not safeio.from_interrupt(e):
            raise
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # (a second Ctrl-C: no traceback now)
    print(f"{prog(sys.argv[1:])}: interrupted", file=sys.stderr)
    from lmpc_jax import safeio

    safeio.end_interrupted()


if __name__ == "__main__":
    sys.exit(main())
