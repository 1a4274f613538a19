"""The world: what surrounds the robot, written once for every backend.

- `contact`: terrain contact geometry (each foot's support patch on the track, every
  physics substep);
- `pushes`: external forces on the torso (spec parser, padded rows, force at a time,
  random training pushes);
- `actuators`: the model parameters a control step sets (PD gain scaling);
- `sensors`: what the robot measures (IMU, encoders, contact switches, perceived terrain);
- `falls`: the fall check;
- `start`: the standing start and its small joint offsets;
- `sample`: a batch of episode worlds (track, start, pushes) for training.

Array-API generic where it runs inside an episode (numpy in MuJoCo C, jax.numpy in MJX);
nothing here imports JAX at module level, so `lmpc_jax.deploy` stays JAX-free.
"""
