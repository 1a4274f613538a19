"""The sensor model: what the robot measures, computed from the simulator's state.

The controller sees only this (robot.sensors builds the robot's own sensor dict): IMU
orientation and rates and joint encoders from qpos / qvel, contact switches from the
feet's clearance over the terrain, and, for robots with terrain perception, the perceived
support plane. Array API: the same code in both backends.
"""

from __future__ import annotations

from lmpc_jax import terrain
from lmpc_jax._xp import namespace

#: a foot is in contact when its clearance above the terrain is below this (m)
CONTACT_CLEARANCE = 0.005


def sole_planes(robot, track_bp, foot_x, foot_y=None):
    """Height (m) of the plane under each foot and the pitch (rad) a terrain sensor reads
    there, (..., n_legs) each. The height is the plane's a flat sole rests on
    (`terrain.support_plane`, robot.foot_half_length), or the track's under a point foot
    (then exactly `terrain.height`); at the feet's lateral positions foot_y on
    cross-slopes (`terrain.surface_height`). The pitch is the ground's under the sole with
    any riser taken out (`terrain.tread_pitch`: a sole across a stair edge reads the
    treads' plane, not the chord from the lower tread to the edge)."""
    h = robot.foot_half_length
    pos, _, pitch = terrain.support_plane(track_bp, foot_x, h)
    read = pitch if h == 0.0 else terrain.tread_pitch(track_bp, foot_x, h)
    if foot_y is None:
        return pos[..., 2], read
    return terrain.surface_height(track_bp, foot_x, foot_y, pitch, pos[..., 2]), read


def foot_contacts(robot, track_bp, foot_pos, ground=None):
    """Contact switches from the feet's positions (..., n_legs, 3) over the track: bool.
    ground: the height under each foot (`sole_planes`), if already computed."""
    if ground is None:  # point feet: the track's height; flat soles: the plane they rest
        # on (above the track where a sole spans a valley)
        x, y = foot_pos[..., 0], foot_pos[..., 1]
        if robot.foot_half_length > 0:
            ground = sole_planes(robot, track_bp, x, y)[0]
        else:
            ground = terrain.height(track_bp, x)
            if "roll" in track_bp:  # cross-slopes: the height at the foot's y
                ground = terrain.surface_height(
                    track_bp, x, y, terrain.slope_at(track_bp, x), ground
                )
    return foot_pos[..., 2] - robot.foot_radius - ground < CONTACT_CLEARANCE


def terrain_reading(robot, track_bp, qpos, qvel, foot_pos, foot_pitch=None, detect_offset=0.0):
    """What a robot with terrain perception reads from the track (rad): the support plane's
    pitch and roll under the torso (the chord of the track over robot.terrain_window on
    either side), and under each foot (..., n_legs: the plane its sole rests on,
    robot.foot_half_length; `sole_planes`, passed in if already computed); see
    `terrain.support_plane`; the roll is the cross-slope of the segment under the torso
    and under each foot (`terrain.roll_at`, 0 on tracks without cross-slopes); for robots
    with stair detection (robot.stair_window > 0) also "stairs": 1.0 where a riser lies
    within stair_window of the torso (`terrain.risers_near`), else 0.0; for robots with
    uneven-ground detection (robot.uneven_window > 0) "uneven": 1.0 where the slope or
    cross-slope changes by uneven_min_change or more within uneven_window of the torso
    (`terrain.kinks_near`), else 0.0. detect_offset (m, scalar or (...)): the range error
    of those two detections (a map registered that far ahead of the robot: features
    ahead are seen that much earlier, those behind dropped that much earlier), a
    randomised world's `terrain_detect_offset_m`; 0 = exact."""
    xp = namespace(qpos, foot_pos)
    x = robot.torso_pose(qpos, qvel)["x"]
    pitch = terrain.support_plane(track_bp, x, robot.terrain_window)[2]
    if foot_pitch is None:
        foot_pitch = sole_planes(robot, track_bp, foot_pos[..., 0])[1]
    out = {
        "pitch": pitch,
        "roll": terrain.roll_at(track_bp, x) + xp.zeros_like(pitch),
        "foot_pitch": foot_pitch,
        "foot_roll": terrain.roll_at(track_bp, foot_pos[..., 0]) + xp.zeros_like(foot_pitch),
    }
    x_map = x + detect_offset  # where the detections place the torso on the track
    if robot.stair_window > 0:  # stair detection: a riser within stair_window of the torso
        out["stairs"] = terrain.risers_near(track_bp, x_map, robot.stair_window)
    if robot.uneven_window > 0:  # uneven ground: a kink of the track near the torso
        out["uneven"] = terrain.kinks_near(
            track_bp, x_map, robot.uneven_window, robot.uneven_min_change
        )
    return out


def read_sensors(robot, track_bp, qpos, qvel, foot_pos, detect_offset=0.0):
    """The robot's sensors (robot.sensors) from the physics state, the same in both backends:
    foot contact switches, and the terrain reading for robots with `terrain_sensing` (the
    plane under each sole computed once for both; detect_offset: `terrain_reading`'s)."""
    if not robot.terrain_sensing:
        return robot.sensors(qpos, qvel, foot_contacts(robot, track_bp, foot_pos))
    ground, foot_pitch = sole_planes(robot, track_bp, foot_pos[..., 0], foot_pos[..., 1])
    contact = foot_contacts(robot, track_bp, foot_pos, ground)
    terrain_in = terrain_reading(robot, track_bp, qpos, qvel, foot_pos, foot_pitch, detect_offset)
    return robot.sensors(qpos, qvel, contact, terrain=terrain_in)


# -- the uncertain sensor model (lmpc_jax.world.randomize) -------------------------------
_IMU = ("roll", "pitch")
_RATES = ("roll_rate", "pitch_rate", "yaw_rate")
_TERRAIN = (("terrain_roll", 0), ("terrain_pitch", 1), ("foot_roll", 0), ("foot_pitch", 1))
#: joint rates (robots whose sensors include "qd") are read as the difference of two
#: encoder readings this far apart (s): their noise is sqrt(2) encoder_noise / window
ENCODER_RATE_WINDOW = 0.01
_QD_SALT = 0x5BD1E995  # seeds the rates' noise stream, apart from the other channels
_CONTACT_SALT = 0x27D4EB2F  # and the contact switches' errors


def corrupt(s, draw, step):
    """The sensors s (robot.sensors' dict) as an imperfect robot reads them at control
    step `step`: IMU angles with bias and white noise, rates with bias and noise, joint
    angles with a constant bias per joint (an encoder's zero off), noise and quantisation,
    joint rates (where measured, "qd") with the noise
    of a difference of two noisy angle readings ENCODER_RATE_WINDOW apart, the perceived
    terrain planes with bias and noise (robots with terrain perception). draw: the
    episode's `randomize.sample`. The noise is `noise.normal(draw["noise_seed"], step,
    ...)`: the same in both backends."""
    from lmpc_jax.world import noise

    xp = namespace(s["q"], draw["imu_noise"])
    nq = s["q"].shape[-1]
    n_legs = s["contact"].shape[-1]
    z = noise.normal(draw["noise_seed"], step, 5 + nq + 2 + 2 * n_legs, xp)
    out = dict(s)
    for i, key in enumerate(_IMU):
        if key in s:
            out[key] = s[key] + draw["imu_bias"][..., i] + draw["imu_noise"] * z[..., i]
    for i, key in enumerate(_RATES):
        if key in s:
            out[key] = s[key] + draw["gyro_bias"][..., i] + draw["gyro_noise"] * z[..., 2 + i]
    if "qd" in s:  # encoder rates: their own noise stream (the draws above stay as they were)
        seed_qd = xp.bitwise_xor(xp.asarray(draw["noise_seed"], dtype=xp.uint32), _QD_SALT)
        z_qd = noise.normal(seed_qd, step, nq, xp)
        std_qd = draw["encoder_noise"][..., None] * (2.0**0.5 / ENCODER_RATE_WINDOW)
        out["qd"] = s["qd"] + std_qd * z_qd
    q = s["q"] + draw["encoder_noise"][..., None] * z[..., 5 : 5 + nq]
    q = q + draw["encoder_bias"][..., :nq]
    step_q = draw["encoder_step"][..., None]
    safe = xp.where(step_q > 0, step_q, 1.0)
    out["q"] = xp.where(step_q > 0, xp.round(q / safe) * safe, q)
    j = 5 + nq
    for key, axis in _TERRAIN:
        if key not in s:
            continue
        width = n_legs if key.startswith("foot") else 1
        e = z[..., j : j + width]
        j += width
        e = e if key.startswith("foot") else e[..., 0]
        bias = draw["terrain_bias"][..., axis]
        bias = bias[..., None] if key.startswith("foot") else bias
        tn = draw["terrain_noise"][..., None] if key.startswith("foot") else draw["terrain_noise"]
        out[key] = s[key] + bias + tn * e
    return out


def detect_offset(draw):
    """The terrain detections' range error (m) of a randomised world's draw
    (`randomize.sample`; `terrain_reading`'s detect_offset), 0.0 (exact) for the nominal
    world (draw None)."""
    return 0.0 if draw is None else draw["detect_offset"]


def measure(s, draw, step, contact_line):
    """What an imperfect robot reads (`corrupt`), with its contact switches wrong at a
    control step with the episode's contact_error chance (each switch on its own: a
    bouncing, missed or spurious reading), then delayed by the episode's contact delay:
    (new contact line, sensors)."""
    from lmpc_jax.world import noise

    xp = namespace(s["q"], draw["imu_noise"])
    s = corrupt(s, draw, step)
    c = xp.asarray(s["contact"]) > 0.5  # (bool)
    seed = xp.bitwise_xor(xp.asarray(draw["noise_seed"], dtype=xp.uint32), _CONTACT_SALT)
    u = noise.uniform(seed, step, c.shape[-1], xp)
    c = xp.where(u < xp.asarray(draw["contact_error"])[..., None], ~c, c)
    line, c = delayed(contact_line, c.astype(contact_line.dtype), draw["contact_delay"])
    return line, {**s, "contact": c > 0.5}


def delay_line(value, n: int, xp):
    """A delay line of n + 1 entries all holding `value` (..., k): (..., n + 1, k)."""
    v = (
        xp.asarray(value, dtype=xp.float32)
        if xp.__name__ != "numpy"
        else xp.asarray(value, dtype=float)
    )
    return xp.repeat(v[..., None, :], n + 1, axis=-2)


def delayed(line, value, onehot):
    """Push `value` (..., k) into the delay line (..., n + 1, k) and read it `onehot`
    (..., n + 1) steps back: (new line, delayed value (..., k))."""
    xp = namespace(line, onehot)
    line = xp.concatenate([value[..., None, :].astype(line.dtype), line[..., :-1, :]], axis=-2)
    return line, xp.sum(onehot[..., :, None] * line, axis=-2)
