"""`python -m experiments.rabbit_slopes`: see lmpc_jax.experiments.rabbit_slopes."""

import sys

from lmpc_jax.experiments.rabbit_slopes import main

if __name__ == "__main__":
    sys.exit(main())
