"""`mujoco.mjx`, imported without its import-time prints on stdout, and `put_model`.

MJX prints "Failed to import warp" when the optional Warp backend is absent; that would
corrupt the JSON that `lmpc evaluate --json` and the benchmarks print.
"""

import contextlib
import importlib.util
import io

with contextlib.redirect_stdout(io.StringIO()):
    from mujoco import mjx  # noqa: F401

#: MJX implementations a training can ask for (`TrainConfig.mjx_impl`)
IMPLS = ("auto", "jax", "warp")


def warp_available() -> bool:
    """The Warp implementation can run: `mujoco-warp` importable and JAX on a GPU."""
    import jax

    return importlib.util.find_spec("mujoco_warp") is not None and jax.default_backend() == "gpu"


def resolve_impl(name: str) -> str:
    """`auto` -> `warp` where it can run (a GPU with mujoco-warp), else `jax`. Raises
    ValueError (one line) for an unknown name or `warp` where it cannot run."""
    if name not in IMPLS:
        raise ValueError(f"--mjx-impl {name!r} is unknown; choose one of: {', '.join(IMPLS)}")
    if name == "auto":
        return "warp" if warp_available() else "jax"
    if name == "warp" and not warp_available():
        raise ValueError(
            "--mjx-impl warp needs an NVIDIA GPU and the mujoco-warp package "
            "(pip install 'lmpc-jax[gpu]'); use --mjx-impl jax"
        )
    return name


def put_model(model, impl: str = "jax"):
    """`mjx.put_model` on this process's first device (in a multi-process run the default
    device may belong to process 0), with the MJX implementation `impl` (jax or warp)."""
    import jax

    device = jax.local_devices()[0]
    if impl == "jax":  # the one-process default, unchanged
        return mjx.put_model(model, device=device)
    return mjx.put_model(model, device=device, impl=impl)
