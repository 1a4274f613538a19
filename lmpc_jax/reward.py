"""The paper's reward and termination (Sec. IV-B), array-API generic.

r = G(roll) + G(pitch) + G(yaw) + G(h - h_d) + G(v_x - v_nx) + W * delta_x, with
G_w(e) = exp(-w e^2); h is the hip height above the terrain under it. Termination: the
torso tilts past the limits, or the hip drops below / rises above the height band.
"""

from __future__ import annotations

from lmpc_jax import terrain
from lmpc_jax._xp import namespace


def gaussian(w, e):
    xp = namespace(e)
    return xp.exp(-w * e * e)


def reward_and_done(robot, pose_before, pose, track, ground=None):
    """Reward of one control step and whether the episode ends (bool).

    ground: the terrain height under the torso, `terrain.ground_height(track, pose["x"],
    pose["y"])` (on a cross-slope the rolled surface at the torso's y, not the centreline's
    height), if the caller already has it (the MuJoCo C episode's
    `world.contact.HeightTable`, bit for bit the same); None: computed here (as the MJX /
    JAX path always does).
    """
    xp = namespace(pose["x"])
    w, term = robot.reward, robot.termination
    if ground is None:
        ground = terrain.ground_height(track, pose["x"], pose["y"])
    h = pose["z"] - ground
    r = (
        gaussian(w.roll, pose["roll"])
        + gaussian(w.pitch, pose["pitch"])
        + gaussian(w.yaw, pose["yaw"])
        + gaussian(w.height, h - robot.gait.hip_height)
        + gaussian(w.velocity, pose["vx"] - w.nominal_velocity)
        + w.progress * (pose["x"] - pose_before["x"])
    )
    if w.lateral:  # 3D robots only: Rabbit's reward is unchanged
        r = r + gaussian(w.lateral, pose["y"])
    done = (
        (xp.abs(pose["pitch"]) > term.max_abs_pitch)
        | (xp.abs(pose["roll"]) > term.max_abs_roll)
        | (h < term.min_height)
        | (h > term.max_height)
    )
    return r, done
