"""Trained policies shipped with lmpc-jax (package data: lmpc_jax.policies)."""
