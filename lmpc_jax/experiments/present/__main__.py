"""`python -m lmpc_jax.experiments.present`: see lmpc_jax.experiments.present."""

import sys

from lmpc_jax.experiments.present import main

sys.exit(main())
