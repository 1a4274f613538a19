"""The MuJoCo C episode's per-batch shortcuts give the numbers of what they replace, bit for
bit: `HeightTable` is `terrain.height` (also as the reward's ground), its rows under the
feet are `PatchTable`'s (shared between the two), a batch without kinks is never near one,
and the C controller's own episode loop (`CEpisode`: policy packed once, state kept in the
library's struct) is step_with_gains on the state dicts."""

import numpy as np
import pytest

from lmpc_jax import policy, terrain
from lmpc_jax.codegen import runtime
from lmpc_jax.episode import metrics as em
from lmpc_jax.episode.cpu import Episodes
from lmpc_jax.reward import reward_and_done
from lmpc_jax.robots.digit import DIGIT
from lmpc_jax.robots.rabbit import RABBIT
from lmpc_jax.world.contact import HeightTable, PatchTable


def _tracks(rng, R):
    tracks = []
    for _ in range(R):
        n = int(rng.integers(1, 5))
        segs = [f"{rng.choice([0, 5, -7, 13, 20])}:{rng.uniform(0.05, 2):.3f}" for _ in range(n)]
        if rng.random() < 0.3:
            segs.append("stairs:2:0.05:0.3")
        t = terrain.parse_track(",".join(segs))
        tracks.append(t.starting_at(rng.uniform(-1.0, 0.05)) if rng.random() < 0.5 else t)
    return terrain.stack_tracks(tracks, 12)


def _probe_x(rng, tr, n):
    """Points x (12, n) (m) to look up on the 12 tracks tr: uniform in [-3, 8], the last
    column on the tracks' breakpoints, then a NaN, an inf and a -inf."""
    x = rng.uniform(-3.0, 8.0, (12, n))
    x[:, -1] = tr["x"][np.arange(12), rng.integers(0, 13, 12)]  # on the breakpoints
    x[0, 0], x[1, 1], x[2, 1] = np.nan, np.inf, -np.inf
    return x


def test_height_table_is_terrain_height_bit_for_bit():
    rng = np.random.default_rng(0)
    for _ in range(30):
        tr = _tracks(rng, 12)
        x = _probe_x(rng, tr, 3)
        with np.errstate(invalid="ignore"):
            want, got = terrain.height(tr, x), HeightTable(tr).height(x)
        assert got.shape == want.shape and got.dtype == want.dtype
        np.testing.assert_array_equal(got.view(np.int64), want.view(np.int64))


@pytest.mark.parametrize("robot", [RABBIT, DIGIT], ids=lambda r: r.name)
def test_patch_and_height_tables_share_the_feet_rows(robot):
    """PatchTable.index is HeightTable.index of the same feet (Episodes.run computes it
    once for both), and poses given it are the poses computing it; tracks without a kink
    are never near one."""
    rng = np.random.default_rng(11)
    for _ in range(10):
        tr = _tracks(rng, 12)
        x = _probe_x(rng, tr, 2)
        patches = PatchTable(robot, tr)
        j = HeightTable(tr).index(x)
        np.testing.assert_array_equal(patches.index(x), j)
        with np.errstate(invalid="ignore"):  # (inf - inf at a sole's kink test)
            got, want = patches.poses(x, None, j), patches.poses(x)
        for a, b in zip(got, want, strict=True):
            np.testing.assert_array_equal(a.view(np.int64), b.view(np.int64))
    flat = terrain.stack_tracks([terrain.parse_track(s) for s in ("0:200", "0:1,0:2")], 3)
    patches = PatchTable(robot, flat)
    assert not patches.has_kinks
    x = np.array([[0.0, np.nan], [np.inf, -np.inf]])
    np.testing.assert_array_equal(patches.near_kink(x), [False, False])
    assert PatchTable(robot, _tracks(rng, 4)).has_kinks


def _mixed_tracks(rng, R):
    """Slopes (some with cross-slopes), stairs up and down, rough ground, shifted starts."""
    items = ["0:1", "13:2", "-7:1.5", "20:0.4:5", "stairs:3:0.05:0.3", "stairs:2:-0.04:0.25"]
    tracks = []
    for _ in range(R):
        parts = list(rng.choice(items, int(rng.integers(1, 4))))
        if rng.random() < 0.4:
            parts.append(f"rough:{rng.uniform(0.5, 3):.2f}:0.05:{int(rng.integers(100))}")
        t = terrain.parse_track(",".join(parts))
        tracks.append(t.starting_at(rng.uniform(-1.0, 0.05)) if rng.random() < 0.5 else t)
    return terrain.stack_tracks(tracks)


@pytest.mark.parametrize("robot", [RABBIT, DIGIT], ids=lambda r: r.name)
def test_reward_with_the_height_tables_ground_is_bit_for_bit(robot):
    """reward_and_done(..., ground) with the ground the MuJoCo C episode passes
    (HeightTable(track).height(x), on cross-slopes at the torso's y:
    terrain.ground_height) == reward_and_done computing it itself: reward and done, bit
    for bit, with NaN / inf poses."""
    rng = np.random.default_rng(7)
    R = 64
    keys = ("x", "y", "z", "roll", "pitch", "yaw", "vx")
    for _ in range(10):
        tr = _mixed_tracks(rng, R)
        table = HeightTable(tr)
        pose0 = {k: rng.normal(0.0, 0.2, R) for k in keys}
        pose = {k: rng.normal(0.0, 0.2, R) for k in keys}
        pose["x"] = rng.uniform(-2.0, 12.0, R)
        pose["x"][:8] = tr["x"][np.arange(8), rng.integers(0, tr["x"].shape[1], 8)]
        pose["z"] = robot.gait.hip_height + rng.normal(0.0, 0.3, R)
        pose["x"][10], pose["x"][11], pose["x"][12] = np.nan, np.inf, -np.inf
        pose["z"][13], pose["pitch"][14], pose0["x"][15] = np.nan, np.nan, np.nan
        for k in keys:  # a simulation whose state is all NaN
            pose[k][16] = np.nan
        with np.errstate(invalid="ignore"):
            line, height = table.height(pose["x"]), terrain.height(tr, pose["x"])
            ground = terrain.ground_height(tr, pose["x"], pose["y"], line)
            want = reward_and_done(robot, pose0, pose, tr)
            got = reward_and_done(robot, pose0, pose, tr, ground)
        np.testing.assert_array_equal(line.view(np.int64), height.view(np.int64))
        assert got[0].dtype == want[0].dtype and got[1].dtype == want[1].dtype
        np.testing.assert_array_equal(got[0].view(np.int64), want[0].view(np.int64))
        np.testing.assert_array_equal(got[1], want[1])
        assert np.isnan(want[0]).any() and want[1].any() and not want[1].all()


@pytest.mark.parametrize("robot", [RABBIT, DIGIT], ids=lambda r: r.name)
def test_patch_table_is_patch_poses_on_cross_slopes_and_kinks(robot):
    """PatchTable's planes (MuJoCo C) are `contact.patch_poses`' (the definition, which MJX
    runs), also for soles spanning a kink of a track with cross-slopes (the table once
    dropped the roll there: a plane y tan(roll) off under an offset foot); the planes,
    given by other points of them."""
    from lmpc_jax.world.contact import patch_poses

    rng = np.random.default_rng(5)
    for _ in range(10):
        tr = _mixed_tracks(rng, 12)
        x = rng.uniform(-1.0, 6.0, (12, robot.n_legs))
        # feet right at the breakpoints (kinks for flat soles)
        x[:, 0] = tr["x"][np.arange(12), rng.integers(0, tr["x"].shape[1], 12)] + 0.01
        got, want = _plane(*PatchTable(robot, tr).poses(x)), _plane(*patch_poses(robot, tr, x))
        for a, b in zip(got, want, strict=True):  # the same planes (through other points)
            np.testing.assert_allclose(a, b, rtol=0, atol=1e-12)


def _plane(pos, quat):
    """(unit normal (..., 3), offset n . pos (...)) of the z-up planes rotated by quat."""
    w, qx, qy, qz = np.moveaxis(quat, -1, 0)
    n = np.stack([2 * (qx * qz + w * qy), 2 * (qy * qz - w * qx), 1 - 2 * (qx * qx + qy * qy)], -1)
    return n, np.sum(n * pos, axis=-1)


def _append_to(records):
    return lambda k, r: records.append(r)


class _DictsOnly:
    """The C controller without its episode loop: Episodes.run takes the dict path."""

    def __init__(self, c):
        self.step_with_gains = c.step_with_gains

    def __call__(self, *args):
        return self.step_with_gains(*args)[:4]


@pytest.mark.skipif(runtime.find_compiler() is None, reason="no C compiler")
def test_c_episode_loop_is_the_dict_loop_bit_for_bit():
    """Per-simulation policies on slopes, some of which fall (their state must stay), with
    every step's record (its "ctrl" dict included) compared."""
    R = 8
    eps = Episodes(RABBIT)
    c = eps.controller_fn("c")
    rng = np.random.default_rng(3)
    p = {
        k: np.broadcast_to(v, (R,) + v.shape).copy() for k, v in policy.seed_params(RABBIT).items()
    }
    p["M"] = p["M"] + rng.normal(0.0, 0.6, p["M"].shape)
    tracks = [terrain.parse_track(f"0:1,{s}:4") for s in (-15, -8, 0, 8, 12, 15, 10, -12)]
    worlds = {
        "track": terrain.stack_tracks(tracks, 2),
        "joint_noise": rng.normal(0.0, 0.02, (R, eps.nu)),
    }
    runs = []
    for ctrl in (c, _DictsOnly(c)):
        steps = []
        out = eps.run(p, worlds, 150, metrics=em.ALL, controller=ctrl, on_step=_append_to(steps))
        runs.append((out, steps))
    (out_c, steps_c), (out_d, steps_d) = runs
    assert 0 < out_c["fell"].sum() < R  # both paths exercised: alive and fallen
    for k in out_d:
        np.testing.assert_array_equal(out_c[k], out_d[k])
    assert len(steps_c) == len(steps_d)
    for rc, rd in zip(steps_c, steps_d, strict=True):
        assert rc["ctrl"].keys() == rd["ctrl"].keys()
        for k in rd["ctrl"]:
            np.testing.assert_array_equal(rc["ctrl"][k], rd["ctrl"][k])
        for k in ("obs", "action", "reward", "ground"):
            np.testing.assert_array_equal(rc[k], rd[k])
