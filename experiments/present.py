"""`python -m experiments.present`: see lmpc_jax.experiments.present."""

import sys

from lmpc_jax.experiments.present import main

if __name__ == "__main__":
    sys.exit(main())
