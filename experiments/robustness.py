"""`python -m experiments.robustness`: see lmpc_jax.experiments.robustness."""

import sys

from lmpc_jax.experiments.robustness import main

if __name__ == "__main__":
    sys.exit(main())
