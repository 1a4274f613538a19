"""Domain randomisation: what varies from episode to episode in an uncertain world.

A spec is a dict (a JSON file, or a named preset shipped in `lmpc_jax/world/presets/`)
of ranges, `{"imu_pitch_bias_deg": [-2, 2], ...}`: each factor is sampled uniformly in
its range once per episode (a missing key is nominal, `[v, v]` fixed). `sample` gives the
episode's draw as a dict of arrays (numpy or jax, the same code), which the world applies:
the sensor model (`sensors.corrupt`, `delay`), the actuators (latency, motor strength) and
the model (masses, torso COM, friction, joint damping and armature; `model_fields`).
The +/- rollouts of an ARS direction share their draw, like their tracks.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
from importlib import resources

from lmpc_jax._xp import namespace


class RandomizeSpecError(ValueError):
    """A malformed randomisation spec (unknown key, impossible range)."""


@dataclasses.dataclass(frozen=True)
class Factor:
    nominal: float
    low: float  #: smallest value allowed in a range
    high: float  #: largest value allowed in a range
    unit: str
    doc: str


#: every factor a spec may set: nominal value, allowed bounds, unit
FACTORS = {
    "imu_pitch_bias_deg": Factor(0.0, -20.0, 20.0, "deg", "constant IMU pitch error"),
    "imu_roll_bias_deg": Factor(0.0, -20.0, 20.0, "deg", "constant IMU roll error"),
    "imu_noise_deg": Factor(0.0, 0.0, 10.0, "deg", "white noise std of IMU angles"),
    "gyro_noise_dps": Factor(0.0, 0.0, 100.0, "deg/s", "white noise std of the rates"),
    "gyro_bias_dps": Factor(0.0, -50.0, 50.0, "deg/s", "constant rate error (per axis)"),
    "encoder_noise_deg": Factor(0.0, 0.0, 5.0, "deg", "white noise std of joint angles"),
    "encoder_resolution_deg": Factor(0.0, 0.0, 5.0, "deg", "joint-angle quantisation step"),
    "contact_delay_s": Factor(0.0, 0.0, 0.1, "s", "delay of the contact switches"),
    "latency_s": Factor(0.0, 0.0, 0.1, "s", "delay of the joint targets"),
    "motor_scale": Factor(1.0, 0.2, 3.0, "", "scale of PD gains and torque limits"),
    "damping_scale": Factor(1.0, 0.0, 10.0, "", "scale of the joints' damping"),
    "armature_scale": Factor(1.0, 0.1, 10.0, "", "scale of the joints' armature"),
    "mass_scale": Factor(1.0, 0.2, 5.0, "", "scale of each link's mass (independently)"),
    "com_offset_m": Factor(0.0, -0.2, 0.2, "m", "torso COM offset (per axis)"),
    "friction": Factor(1.0, 0.05, 3.0, "", "sliding friction of the feet on the ground"),
    "terrain_pitch_bias_deg": Factor(0.0, -20.0, 20.0, "deg", "perceived-plane pitch error"),
    "terrain_roll_bias_deg": Factor(0.0, -20.0, 20.0, "deg", "perceived-plane roll error"),
    "terrain_noise_deg": Factor(0.0, 0.0, 10.0, "deg", "perceived-plane noise std"),
    "terrain_detect_offset_m": Factor(
        0.0, -1.0, 1.0, "m", "range error of the stair and uneven-ground detections"
    ),
    "encoder_bias_deg": Factor(
        0.0, -10.0, 10.0, "deg", "constant joint-angle error (each joint its own draw)"
    ),
    "contact_error_prob": Factor(
        0.0, 0.0, 0.5, "", "chance that a contact switch reads wrong at a control step"
    ),
}
#: factors added after the noise seed's draw (their jax streams and numpy draws come
#: after it, so that every older factor's draw stays what it was)
_LATER = ("terrain_detect_offset_m", "encoder_bias_deg", "contact_error_prob")
#: joints whose encoder bias is drawn (the first nq are used: every robot has fewer)
MAX_ENCODERS = 32
PRESETS = ("none", "moderate", "hard")
MAX_SPEC_BYTES = 1 << 20


def validate(spec: dict, source: str = "randomize spec") -> dict:
    """The spec as {key: (low, high)} floats, or RandomizeSpecError with one line."""
    if not isinstance(spec, dict):
        raise RandomizeSpecError(f"{source} must be a JSON object of ranges, got {spec!r:.60}")
    out = {}
    for key, rng in spec.items():
        if key not in FACTORS:
            raise RandomizeSpecError(
                f"{source}: unknown key {key!r:.60}; allowed: {', '.join(FACTORS)}"
            )
        f = FACTORS[key]
        ok = isinstance(rng, (list, tuple)) and len(rng) == 2
        ok = ok and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in rng)
        ok = ok and all(abs(v) < 1e300 and math.isfinite(v) for v in rng)
        ok = ok and f.low <= rng[0] <= rng[1] <= f.high
        if not ok:
            raise RandomizeSpecError(
                f"{source}: {key}={rng!r:.60} must be [low, high] with {f.low:g} <= low <= "
                f"high <= {f.high:g} {f.unit}".rstrip()
            )
        out[key] = (float(rng[0]), float(rng[1]))
    return out


def load(name_or_path) -> dict:
    """A validated spec from a preset name (none, moderate, hard), a JSON file, or a dict;
    None is `none`."""
    if name_or_path is None:
        return {}
    if isinstance(name_or_path, dict):
        return validate(name_or_path)
    arg = str(name_or_path)
    if arg in PRESETS:
        text = resources.files("lmpc_jax.world").joinpath("presets", f"{arg}.json").read_text()
        return validate(json.loads(text), f"preset {arg!r}")
    if not os.path.exists(arg):
        raise RandomizeSpecError(
            f"--randomize {arg!r:.80} is neither a preset ({', '.join(PRESETS)}) nor a JSON file"
        )
    from lmpc_jax.safeio import read_json

    doc = read_json(arg, "--randomize", RandomizeSpecError, MAX_SPEC_BYTES)
    return validate(doc, f"--randomize {arg!r:.80}")


def max_steps(spec: dict, key: str, dt: float) -> int:
    """The largest delay of `key` (s) in control steps of dt (s)."""
    return int(round(spec.get(key, (0.0, 0.0))[1] / dt))


def sample(spec: dict, uniform, dt: float, n_body: int, xp):
    """One episode's draw (or a batch: `uniform(name, shape)` returns arrays of
    batch_shape + shape in [0, 1)). Angles in rad, rates in rad/s; delays as one-hot
    vectors over 0..max steps (static length); `noise_seed` (uint32) seeds the sensor
    noise (`noise.normal`). n_body: the robot's bodies (`terrain_window.robot_bodies`),
    so that a world's draw is the same whatever terrain layout the model carries."""

    def draw(key, shape=()):
        f = FACTORS[key]
        lo, hi = spec.get(key, (f.nominal, f.nominal))
        return lo + (hi - lo) * uniform(key, shape)

    rad = math.pi / 180.0

    def delay(key):
        n = max_steps(spec, key, dt)
        steps = xp.round(draw(key) / dt)
        return (steps[..., None] == xp.arange(n + 1)).astype(xp.float32)

    seed = uniform("noise_seed", ()) * 4294967296.0
    return {
        "imu_bias": xp.stack(
            [draw("imu_roll_bias_deg") * rad, draw("imu_pitch_bias_deg") * rad], axis=-1
        ),
        "imu_noise": draw("imu_noise_deg") * rad,
        "gyro_bias": draw("gyro_bias_dps", (3,)) * rad,
        "gyro_noise": draw("gyro_noise_dps") * rad,
        "encoder_noise": draw("encoder_noise_deg") * rad,
        "encoder_step": draw("encoder_resolution_deg") * rad,
        "contact_delay": delay("contact_delay_s"),
        "latency": delay("latency_s"),
        "motor_scale": draw("motor_scale"),
        "damping_scale": draw("damping_scale"),
        "armature_scale": draw("armature_scale"),
        "mass_scale": draw("mass_scale", (n_body,)),
        "com_offset": draw("com_offset_m", (3,)),
        "friction": draw("friction"),
        "terrain_bias": xp.stack(
            [draw("terrain_roll_bias_deg") * rad, draw("terrain_pitch_bias_deg") * rad], axis=-1
        ),
        "terrain_noise": draw("terrain_noise_deg") * rad,
        "noise_seed": xp.floor(seed).astype(xp.uint32),
        # (drawn last, in this order: see _LATER)
        "detect_offset": draw("terrain_detect_offset_m"),
        "encoder_bias": draw("encoder_bias_deg", (MAX_ENCODERS,)) * rad,
        "contact_error": draw("contact_error_prob"),
    }


_KEYS = tuple(k for k in FACTORS if k not in _LATER) + ("noise_seed",) + _LATER


def sample_jax(spec: dict, key, shape, dt: float, n_body: int):
    """`sample` for a batch `shape` of episodes from a jax PRNG key."""
    import jax
    import jax.numpy as jnp

    def uniform(name, extra):
        k = jax.random.fold_in(key, _KEYS.index(name))
        return jax.random.uniform(k, tuple(shape) + tuple(extra))

    return sample(spec, uniform, dt, n_body, jnp)


def sample_numpy(spec: dict, rngs, dt: float, n_body: int):
    """`sample` for a batch of episodes, one numpy Generator each (their draws do not
    depend on the batch size)."""
    import numpy as np

    def uniform(name, extra):
        return np.stack([g.uniform(size=extra) for g in rngs])

    return sample(spec, uniform, dt, n_body, np)


def model_fields(model_arrays, draw, xp=None):
    """Model fields of one episode (or a batch, leading axes of draw) from the nominal
    ones: body_mass, body_inertia (scaled with the mass), body_ipos (torso COM offset),
    geom_friction (feet and ground patches), dof_damping, dof_armature (actuated joints),
    and the actuators' kp / kd scale and force range (motor strength).

    model_arrays: `nominal_arrays(model, robot)`."""
    m = model_arrays
    xp = namespace(draw["motor_scale"]) if xp is None else xp
    scale = draw["mass_scale"]  # the robot's bodies (terrain slots, after them: 1)
    pad = m["body_mass"].shape[-1] - scale.shape[-1]
    if pad > 0:
        one = xp.ones(scale.shape[:-1] + (pad,), dtype=scale.dtype)
        scale = xp.concatenate([scale, one], axis=-1)
    mass = m["body_mass"] * scale
    inertia = m["body_inertia"] * scale[..., None]
    com = xp.where(m["torso_mask"][:, None], draw["com_offset"][..., None, :], 0.0)
    ipos = m["body_ipos"] + com
    fr = xp.where(m["contact_mask"], draw["friction"][..., None], 1.0)
    one = xp.ones_like(fr)
    friction = m["geom_friction"] * xp.stack([fr, one, one], axis=-1)
    joint = m["joint_mask"]
    damping = m["dof_damping"] * xp.where(joint, draw["damping_scale"][..., None], 1.0)
    armature = m["dof_armature"] * xp.where(joint, draw["armature_scale"][..., None], 1.0)
    return {
        "body_mass": mass,
        "body_inertia": inertia,
        "body_ipos": ipos,
        "geom_friction": friction,
        "dof_damping": damping,
        "dof_armature": armature,
        "actuator_forcerange": m["actuator_forcerange"] * draw["motor_scale"][..., None, None],
    }


def nominal_arrays(model, robot) -> dict:
    """The nominal model arrays `model_fields` scales (numpy), with the masks of the
    torso body, the contact geoms (feet and their ground patches) and the actuated dofs."""
    import mujoco
    import numpy as np

    def ids(kind, names):
        return [mujoco.mj_name2id(model, kind, n) for n in names]

    torso = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, robot.torso_body)
    patches = ids(mujoco.mjtObj.mjOBJ_GEOM, robot.patch_bodies)
    # the geoms that touch a patch: those whose contype meets a patch's conaffinity
    aff = np.bitwise_or.reduce(model.geom_conaffinity[patches])
    feet = np.flatnonzero(model.geom_contype & aff)
    contact = np.zeros(model.ngeom, bool)
    contact[patches] = True
    contact[feet] = True
    nv, nu = model.nv, model.nu
    return {
        "body_mass": model.body_mass.copy(),
        "body_inertia": model.body_inertia.copy(),
        "body_ipos": model.body_ipos.copy(),
        "geom_friction": model.geom_friction.copy(),
        "dof_damping": model.dof_damping.copy(),
        "dof_armature": model.dof_armature.copy(),
        "actuator_forcerange": model.actuator_forcerange.copy(),
        "torso_mask": np.arange(model.nbody) == torso,
        "contact_mask": contact,
        "joint_mask": np.arange(nv) >= nv - nu,
    }
