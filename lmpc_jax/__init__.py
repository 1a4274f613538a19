"""lmpc-jax: linear policies for robust bipedal walking on slopes (ARS on MuJoCo MJX).

Importing the package imports nothing heavy: `lmpc_jax.deploy` needs numpy and mujoco only.
"""

__version__ = "0.1.0"
