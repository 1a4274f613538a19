"""`python -m experiments.push_recovery`: see lmpc_jax.experiments.push_recovery."""

import sys

from lmpc_jax.experiments.push_recovery import main

if __name__ == "__main__":
    sys.exit(main())
