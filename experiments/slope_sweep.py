"""`python -m experiments.slope_sweep`: see lmpc_jax.experiments.slope_sweep."""

import sys

from lmpc_jax.experiments.slope_sweep import main

if __name__ == "__main__":
    sys.exit(main())
