"""One episode per backend: `mjx.run` (MJX: vmapped, scanned, jitted) and `cpu.Episodes`
(MuJoCo C: `mujoco.batch`, the numpy controller vectorised over the batch). Both step the
same world (`lmpc_jax.world`) and controller (`lmpc_jax.control`) and keep the same
per-episode sums (`metrics`). `cpu` does not import JAX."""

BACKENDS = ("auto", "mjx", "mujoco")


def resolve_backend(name: str) -> str:
    """`auto` -> `mujoco` (C, all cores) on a CPU-only JAX, `mjx` with an accelerator."""
    if name not in BACKENDS:
        choices = ", ".join(BACKENDS)
        raise ValueError(f"rollout backend {name!r} is unknown; choose one of: {choices}")
    if name != "auto":
        return name
    import jax

    return "mjx" if jax.default_backend() in ("gpu", "tpu", "cuda", "rocm") else "mujoco"
