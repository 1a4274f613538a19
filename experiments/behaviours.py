"""`python -m experiments.behaviours`: see lmpc_jax.experiments.behaviours."""

import sys

from lmpc_jax.experiments.behaviours import main

if __name__ == "__main__":
    sys.exit(main())
