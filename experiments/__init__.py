"""Experiments, runnable from the repository root: `python -m experiments.<name>`.

Each is a thin entry point over `lmpc_jax.experiments`, which the installed package ships.
Every experiment computes and saves its results as JSON under results/, then draws its
tables and figures from that JSON; `python -m experiments.present` (or
`python -m experiments.report --from-results` for the report) redraws them alone, without
simulating.
"""
