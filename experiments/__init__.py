"""Experiments, runnable from the repository root: `python -m experiments.<name>`.

Each is a thin entry point over `lmpc_jax.experiments`, which the installed package ships.
"""
