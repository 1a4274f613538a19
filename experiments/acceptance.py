"""`python -m experiments.acceptance`: see lmpc_jax.experiments.acceptance."""

import sys

from lmpc_jax.experiments.acceptance import main

if __name__ == "__main__":
    sys.exit(main())
