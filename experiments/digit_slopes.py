"""`python -m experiments.digit_slopes`: see lmpc_jax.experiments.digit_slopes."""

import sys

from lmpc_jax.experiments.digit_slopes import main

if __name__ == "__main__":
    sys.exit(main())
