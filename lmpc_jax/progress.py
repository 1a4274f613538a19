"""Progress lines on stderr for anything that takes more than a few seconds.

    from lmpc_jax.progress import progress
    progress("compiling the MJX episode (about 30 s)...")

stdout stays for results (`--json`); LMPC_QUIET=1 silences these lines.
"""

from __future__ import annotations

import os
import sys


def progress(msg: str, file=None) -> None:
    """Print `msg` as one line on stderr (flushed), unless LMPC_QUIET is set."""
    if os.environ.get("LMPC_QUIET", "").strip() not in ("", "0"):
        return
    stream = sys.stderr if file is None else file
    print(msg, file=stream, flush=True)
