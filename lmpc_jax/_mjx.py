"""`mujoco.mjx`, imported without its import-time prints on stdout.

MJX prints "Failed to import warp" when the optional Warp backend is absent; that would
corrupt the JSON that `lmpc evaluate --json` and the benchmarks print.
"""

import contextlib
import io

with contextlib.redirect_stdout(io.StringIO()):
    from mujoco import mjx  # noqa: F401
