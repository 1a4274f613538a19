"""`python -m experiments.report`: see lmpc_jax.experiments.report."""

import sys

from lmpc_jax.experiments.report import main

if __name__ == "__main__":
    sys.exit(main())
