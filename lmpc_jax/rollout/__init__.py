"""Rollout backends for ARS: MJX (vmap + scan, see `lmpc_jax.ars.batched_rollouts`) and
MuJoCo C on all CPU cores (`cpu.CpuRollouts`, mujoco.batch driving the numpy controller)."""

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
