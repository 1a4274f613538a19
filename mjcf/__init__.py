"""MJCF models shipped with lmpc-jax (package data: lmpc_jax.mjcf)."""
