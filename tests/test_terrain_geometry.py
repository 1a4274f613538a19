"""Terrain as real geometry (world.terrain_window): the sliding window of boxes reproduces,
in MuJoCo C, a static model with the whole track compiled as collision boxes (same falls,
distances within 2 %), and every robot body collides with it."""

import mujoco
import numpy as np
import pytest

from lmpc_jax import terrain
from lmpc_jax.episode.cpu import Episodes
from lmpc_jax.experiments.acceptance import tracks_for
from lmpc_jax.policy_file import load_policy, robot_of
from lmpc_jax.world import terrain_window as tw
from lmpc_jax.world.sensors import CONTACT_CLEARANCE
from lmpc_jax.world.start import seeded_joint_noise


def _walk(robot, params, tracks, seconds, terrain_mode, model=None, watch=None):
    """(fell, distance) per track of the policy's walks (the episodes of held-out seed
    9001); watch(batch): called before every physics substep (Episodes.run)."""
    eps = Episodes(robot, model, terrain=terrain_mode)
    R = len(tracks)
    worlds = {
        "track": terrain.stack_tracks(tracks),
        "joint_noise": np.stack([seeded_joint_noise([9001, i, 0], eps.nu) for i in range(R)]),
    }
    p = {
        k: np.broadcast_to(np.asarray(v, np.float64), (R,) + np.shape(v)) for k, v in params.items()
    }
    out = eps.run(p, worlds, int(round(seconds / eps.dt)), ("distance", "steps"), watch=watch)
    return out["fell"], out["distance"]


def compare(policy, specs, seconds):
    """(window fell, window distance, static fell, static distance) per track spec."""
    pol = load_policy(policy)
    robot = robot_of(pol)
    tracks = [terrain.parse_track(s) for s in specs]
    fell_w, dist_w = _walk(robot, pol.params, tracks, seconds, "geometry")
    fell_s, dist_s = [], []
    for i, t in enumerate(tracks):
        # the same episode (joint offsets of episode i) in the track's own static model
        eps = Episodes(robot, tw.static_model(robot, t), terrain="static")
        worlds = {
            "track": terrain.stack_tracks([t]),
            "joint_noise": seeded_joint_noise([9001, i, 0], eps.nu)[None],
        }
        p = {k: np.asarray(v, np.float64)[None] for k, v in pol.params.items()}
        out = eps.run(p, worlds, int(round(seconds / eps.dt)), ("distance", "steps"))
        fell_s.append(bool(out["fell"][0]))
        dist_s.append(float(out["distance"][0]))
    return fell_w, dist_w, np.array(fell_s), np.array(dist_s)


def _assert_agree(specs, fell_w, dist_w, fell_s, dist_s):
    for spec, fw, dw, fs, ds in zip(specs, fell_w, dist_w, fell_s, dist_s, strict=True):
        assert bool(fw) == bool(fs), (spec, fw, fs, dw, ds)
        assert abs(dw - ds) <= 0.02 * max(abs(ds), 0.5), (spec, dw, ds)


def sweep_tracks(step=5.0):
    return [f"0:1.5,{s:g}:5" for s in np.arange(-20.0, 20.0 + 1e-9, step) if s != 0]


NEW_TERRAIN = [
    "0:1,stairs:10:0.04:0.3,0:1,stairs:10:-0.04:0.3,0:10",
    "0:1,rough:12:0.02:3,0:10",
    "0:1,10:0.25,-10:0.25,10:0.25,-10:0.25,0:10",
]


@pytest.mark.parametrize(
    "policy,specs,seconds",
    [
        (
            "policies/rabbit_nominal.json",
            tracks_for([13.0])[:1] + ["0:0.5," + NEW_TERRAIN[0][4:]],
            6.0,
        ),
        ("policies/digit_nominal.json", ["0:0.3,-11:3,0:2", "0:0.3,5:3:8,0:5"], 4.0),
    ],
)
def test_window_matches_the_static_model(policy, specs, seconds):
    _assert_agree(specs, *compare(policy, specs, seconds))


def test_a_segment_longer_than_the_flats_carries_the_robot():
    """A segment longer than the 60 m flats (here 100 m flat and 300 m at 3 deg) is
    collided like a short one: the walks agree with the static model's and nothing falls.
    (The slots were once compiled at the flats' size, and MuJoCo C's broad phase, which
    bounds a slot's body by its compiled box, dropped a longer piece's contacts: the robot
    sank through it within a second.)"""
    specs = ["0:100", "0:0.5,3:300"]
    fell_w, dist_w, fell_s, dist_s = compare("policies/rabbit_nominal.json", specs, 3.0)
    _assert_agree(specs, fell_w, dist_w, fell_s, dist_s)
    assert not np.any(fell_w) and np.all(dist_w > 0.5), (fell_w, dist_w)


def test_the_ground_goes_on_far_beyond_the_track():
    """A walk past the end of the 60 m flat after the track stays on the ground (105 s
    of `rabbit_slopes` on `0:1`, about 66 m), as on the patches, whose flats are endless:
    the far flats beyond them. (Before, the world ended 60 m after the track and the
    robot walked off its edge at 61 m.)"""
    pol = load_policy("policies/rabbit_slopes.json")
    tracks = [terrain.parse_track("0:1")]
    fell, dist = _walk(robot_of(pol), pol.params, tracks, 105.0, "geometry")
    assert not fell[0] and dist[0] > 1.0 + tw.FLAT_M + tw.REACH_M, dist
    pc = tw.solid_pieces(terrain.stack_tracks(tracks))
    last = int(pc["n"][0]) - 1
    assert pc["x0"][0, 0] == -tw.FLAT_M - tw.FAR_FLAT_M
    assert pc["x1"][0, last] == 1.0 + tw.FLAT_M + tw.FAR_FLAT_M


def test_long_boxes_are_cut_around_the_robot_alike_in_numpy_and_jax():
    """clip_long_boxes: boxes up to 2 MJX_MAX_HALF_M long are returned as they are; a
    longer one (a far flat; a 1 km sloped, rolled segment) keeps its top face within
    MJX_MAX_HALF_M of x_ref (points of the cut face lie on the original face) and no more;
    numpy and JAX agree."""
    import jax.numpy as jnp

    bp = terrain.stack_tracks([terrain.parse_track("0:1,8:990:6,stairs:3:0.04:0.3")])
    pc = tw.solid_pieces(bp)
    n = int(pc["n"][0])
    pos, quat, size = (np.asarray(pc[k][0, :n], np.float64) for k in ("pos", "quat", "size"))
    x_ref = np.full(n, 400.0)
    cpos, csize = tw.clip_long_boxes(pos, quat, size, x_ref)
    jpos, jsize = tw.clip_long_boxes(*(jnp.asarray(a) for a in (pos, quat, size, x_ref)))
    np.testing.assert_allclose(np.asarray(jpos), cpos, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(np.asarray(jsize), csize, rtol=1e-6)
    long = size[:, 0] > tw.MJX_MAX_HALF_M
    assert long.sum() == 3  # the far flats and the 990 m segment
    np.testing.assert_array_equal(cpos[~long], pos[~long])
    np.testing.assert_array_equal(csize[~long], size[~long])
    np.testing.assert_array_equal(csize[long, 0], tw.MJX_MAX_HALF_M)
    for i in np.flatnonzero(long):
        r = np.zeros(9)
        mujoco.mju_quat2Mat(r, quat[i])
        u, nrm = r.reshape(3, 3)[:, 0], r.reshape(3, 3)[:, 2]
        top = cpos[i] + nrm * csize[i, 2]  # the cut top face's centre ...
        assert abs(np.dot(top - (pos[i] + nrm * size[i, 2]), nrm)) < 1e-9  # ... on the face
        ends = [cpos[i, 0] - csize[i, 0] * u[0], cpos[i, 0] + csize[i, 0] * u[0]]
        lo, hi = pos[i, 0] - size[i, 0] * u[0], pos[i, 0] + size[i, 0] * u[0]
        assert lo - 1e-9 <= ends[0] <= ends[1] <= hi + 1e-9
        # what of the box lies within MJX_MAX_HALF_M of x_ref is kept (its ends included)
        near_lo = max(lo, 400.0 - tw.MJX_MAX_HALF_M * u[0])
        near_hi = min(hi, 400.0 + tw.MJX_MAX_HALF_M * u[0])
        if near_lo < near_hi:
            assert ends[0] <= near_lo + 1e-9 and ends[1] >= near_hi - 1e-9, (i, ends)
        else:  # beyond reach: the cut box is the end nearest x_ref
            assert abs(ends[0] - lo) < 1e-9 if lo > 400.0 else abs(ends[1] - hi) < 1e-9


def test_mjx_keeps_the_soles_contacts_on_a_far_flat():
    """Digit standing 5 mm into the ground 200 m out on the far flat after the track has
    as many sole contacts in MJX (float32) as on the track itself: the far flat's 5 km box
    is cut around each geom (uncut, MJX's box-box lost some of them)."""
    import jax
    import jax.numpy as jnp

    from lmpc_jax.env import LmpcEnv, mjx
    from lmpc_jax.robots import get_robot
    from lmpc_jax.world import start

    robot = get_robot("digit")
    bp = terrain.stack_tracks([terrain.parse_track("0:1")])
    env = LmpcEnv.create_geometry(robot, tracks=bp)
    tr = {k: jnp.asarray(v[0]) for k, v in bp.items()}
    nq, nu = env.model.nq, env.model.nu

    @jax.jit
    def touching(dx):
        qpos = start.initial_qpos(robot, tr, jnp.zeros(nu), nq, nu)
        d = mjx.make_data(env.mjx_model).replace(qpos=qpos.at[0].add(dx).at[2].add(-0.005))
        d = mjx.kinematics(env.mjx_model, d)
        m, d = env._place_window(env.mjx_model, d, tr)
        d = mjx.kinematics(m, d)  # the boxes' poses
        return jnp.sum(mjx.collision(m, d)._impl.contact.dist < 0)

    # on the track: in the middle of its 1 m segment, each sole on one box
    near, far = int(touching(0.5)), int(touching(1.0 + tw.FLAT_M + 200.0))
    assert near >= 8 and far == near, (near, far)


def test_a_piece_longer_than_the_terrain_boxes_is_refused():
    """Every track a spec can give fits the slots' compiled boxes (a whole track's length
    in one segment); a longer piece made in code is refused with one line, not walked
    through."""
    longest = terrain.parse_track(f"0:{terrain.MAX_TRACK_LENGTH_M:g}")
    tw.WindowTable(terrain.stack_tracks([longest]))  # fits
    too_long = 2 * tw.MAX_BOX_HALF_SIZE[0] + 1.0
    bp = {"x": np.array([[0.0, too_long]]), "z": np.zeros((1, 2)), "slope": np.zeros((1, 1))}
    with pytest.raises(ValueError, match="longer than the terrain boxes allow"):
        tw.WindowTable(bp)


@pytest.mark.slow
@pytest.mark.parametrize("policy", ["policies/rabbit_nominal.json", "policies/digit_nominal.json"])
def test_window_matches_the_static_model_everywhere(policy):
    specs = tracks_for([7.0, 11.0, 13.0, 15.0, 17.0, 20.0]) + sweep_tracks() + NEW_TERRAIN
    _assert_agree(specs, *compare(policy, specs, 20.0))


def test_every_body_collides_with_the_terrain_and_digit_legs_with_each_other():
    from lmpc_jax.robots import get_robot

    for name in ("rabbit", "digit"):
        robot = get_robot(name)
        m = tw.geometry_model(robot)
        base = robot.load_model()
        assert (m.nbody, m.nq, m.nu) == (base.nbody + tw.WINDOW_BOXES, base.nq, base.nu)
        _, slots = tw.slot_ids(m)
        robot_geoms = [g for g in range(base.ngeom) if m.geom_bodyid[g] > 0]
        for g in robot_geoms:
            body = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, m.geom_bodyid[g])
            if body in robot.patch_bodies:  # the patches are off
                assert m.geom_contype[g] == 0 and m.geom_conaffinity[g] == 0
            else:
                assert m.geom_contype[g] & m.geom_conaffinity[slots[0]]
    m = tw.geometry_model(get_robot("digit"))
    gid = {mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g): g for g in range(m.ngeom)}

    def collide(a, b):
        a, b = gid[a], gid[b]
        return bool(
            m.geom_contype[a] & m.geom_conaffinity[b] or m.geom_contype[b] & m.geom_conaffinity[a]
        )

    assert collide("left_tarsus", "right_tarsus") and collide("left_foot", "right_thigh")
    assert not collide("left_thigh", "left_foot") and not collide("left_thigh", "chest")


def _states(robot, params, spec, seconds, every=15):
    """(qpos, qvel, ctrl) rows along a walk on spec in the window model (MuJoCo C)."""
    from lmpc_jax.deploy import Runner

    pieces = tw.solid_pieces(terrain.breakpoints(terrain.parse_track(spec)))
    runner = Runner(robot, params, tw.geometry_model(robot, tw.window_boxes(pieces)))
    rows = []

    def watch(b):
        rows.append((b.qpos[0].copy(), b.qvel[0].copy(), b.ctrl[0].copy()))

    runner.run(spec, seconds, watch=watch)
    return rows[::every]


def _place(model, data, boxes, mocap, geoms):
    pos, quat, size = (np.asarray(a) for a in boxes[:3])
    data.mocap_pos[mocap], data.mocap_quat[mocap] = pos, quat
    model.geom_size[geoms] = size
    model.geom_rbound[geoms], model.geom_aabb[geoms] = tw.box_rbound_aabb(size)


#: pieces shorter than GEOM_BOXES covers: 6 cm treads, 8-12 cm bumps
SHORT_PIECES = "0:1,stairs:6:0.03:0.06,0:0.5,10:0.1,-10:0.08,0:0.12,stairs:3:-0.03:0.12,0:10"


@pytest.mark.parametrize("name", ["rabbit_slopes", "digit_slopes"])
def test_per_geom_boxes_give_the_windows_contacts(name):
    """The per-geom layout (MJX's: each geom touching the terrain collides with its own
    pieces, as many as the tracks need: `per_geom_boxes`, `geom_boxes`) gives, in MuJoCo
    C, the contacts and accelerations of the window layout (every geom against the boxes
    around the torso), at states along walks over stairs, rough ground, bumps,
    cross-slopes and pieces of 6-12 cm; its boxes cover every geom."""
    pol = load_policy(f"policies/{name}.json")
    robot = robot_of(pol)
    specs = (*NEW_TERRAIN, "0:1,-8:3:10,6:3:-10", SHORT_PIECES)
    all_pieces = tw.solid_pieces(terrain.stack_tracks([terrain.parse_track(s) for s in specs]))
    win = tw.geometry_model(robot, tw.window_boxes(all_pieces))
    probe = tw.geometry_model(robot, per_geom=1)
    g = tw.terrain_geoms(probe)
    counts = tw.per_geom_boxes(all_pieces, *tw.geom_half_extent(probe, g))
    assert len(g) >= 7 and len(counts) == len(g) and max(counts) > tw.GEOM_BOXES
    per = tw.geometry_model(robot, per_geom=counts)
    assert tw.is_per_geom(per) and not tw.is_per_geom(win)
    assert tw.slot_count(per) == sum(counts) and tw.robot_bodies(per) == tw.robot_bodies(win)
    w_ids, p_ids = tw.slot_ids(win), tw.slot_ids(per)
    # each geom collides with its own boxes, and with no other geom's
    ct, ca = per.geom_contype, per.geom_conaffinity
    owner = np.repeat(np.arange(len(g)), counts)
    for i, gi in enumerate(g):
        own = [bool(ct[gi] & ca[b] or ct[b] & ca[gi]) for b in p_ids[1]]
        assert own == list(owner == i)
    w_ext, c_ext = tw.geom_half_extent(per, g)
    n_checked = n_short = 0
    for spec in specs:
        pieces = tw.solid_pieces(terrain.breakpoints(terrain.parse_track(spec)))
        for qpos, qvel, ctrl in _states(robot, pol.params, spec, 4.0, every=25):
            dw, dp = mujoco.MjData(win), mujoco.MjData(per)
            for d in (dw, dp):
                d.qpos[:], d.qvel[:], d.ctrl[:] = qpos, qvel, ctrl
            _place(win, dw, tw.window(pieces, np.float64(qpos[0]), tw.slot_count(win)), *w_ids)
            mujoco.mj_kinematics(per, dp)
            half = tw.geom_reach(dp.geom_xmat[g], w_ext, c_ext)
            boxes = tw.geom_boxes(pieces, dp.geom_xpos[g, 0], half, counts)
            assert bool(boxes[3])
            _place(per, dp, boxes, *p_ids)
            mujoco.mj_forward(win, dw)
            mujoco.mj_forward(per, dp)
            assert dw.ncon == dp.ncon
            np.testing.assert_allclose(dp.qacc, dw.qacc, rtol=1e-6, atol=1e-6)
            n_checked += dw.ncon > 0
            n_short += spec == SHORT_PIECES and dw.ncon > 0
    assert n_checked > 20 and n_short > 3


def test_boxes_needed_covers_every_interval_and_no_fewer_do():
    """`boxes_needed`: on tracks of short pieces (treads of 6 cm, bumps, rough ground) the
    boxes from the first piece that ends beyond an interval's start reach its end for
    every start (searched densely and just before each piece's end, the worst case); one
    box fewer leaves some interval uncovered. `window_boxes` and `per_geom_boxes` are it."""
    specs = (SHORT_PIECES, "rough:3:0.02:5", "0:1,10:3,0:2", "0:1,stairs:40:0.02:0.05,0:2")
    for spec in specs:
        pc = tw.solid_pieces(terrain.breakpoints(terrain.parse_track(spec)))
        ends = pc["x1"][: int(pc["n"])]
        starts = np.concatenate([np.linspace(-2.0, ends[-2] + 1.0, 3001), ends - 1e-7])
        for half in (0.021, 0.093, 0.307, 1.013):  # spans no sum of pieces matches
            span = 2 * (half + tw.GEOM_MARGIN_M)
            b = int(tw.boxes_needed(pc, [span])[0])
            rows = {k: np.broadcast_to(v, (len(starts),) + np.shape(v)) for k, v in pc.items()}
            gx = (starts + half + tw.GEOM_MARGIN_M)[:, None]
            hx = np.full_like(gx, half)

            def covered(n_boxes, rows=rows, gx=gx, hx=hx):
                return tw.geom_boxes(rows, gx, hx, n_boxes)[3]

            assert covered(b).all(), (spec, half, b)
            if b > 2:
                assert not covered(b - 1).all(), (spec, half, b)
        assert tw.window_boxes(pc) >= 2
    # the window: every torso position is covered by window_boxes boxes
    pc = tw.solid_pieces(terrain.breakpoints(terrain.parse_track(specs[-1])))
    k = tw.window_boxes(pc)
    assert k > tw.WINDOW_BOXES
    xs = np.linspace(-2.0, 4.0, 2001)
    rows = {key: np.broadcast_to(v, xs.shape + np.shape(v)) for key, v in pc.items()}
    assert tw.window(rows, xs, k)[3].all() and not tw.window(rows, xs, k - 1)[3].all()
    # per_geom_boxes: a geom's reach in any pose is at most |w| + c
    from lmpc_jax.robots import get_robot

    probe = tw.geometry_model(get_robot("digit"), per_geom=1)
    w, c = tw.geom_half_extent(probe, tw.terrain_geoms(probe))
    spans = 2 * (np.linalg.norm(w, axis=1) + c + tw.GEOM_MARGIN_M)
    assert tw.per_geom_boxes(pc, w, c) == tuple(tw.boxes_needed(pc, spans))


@pytest.mark.parametrize("counts", [tw.GEOM_BOXES, (2, 4, 1, 3)])
def test_per_geom_boxes_are_the_same_in_numpy_and_jax(counts):
    import jax.numpy as jnp

    bp = terrain.stack_tracks(
        [terrain.parse_track(s) for s in ("0:1,stairs:5:0.05:0.3,3:2:6", "rough:6:0.03:1")]
    )
    gx = np.array([[0.9, 1.2, 1.31, -0.2], [2.0, 2.1, 5.9, 0.0]])
    half = np.array([[0.02, 0.15, 0.12, 0.3], [0.2, 0.02, 0.1, 0.05]])
    want = tw.geom_boxes(tw.solid_pieces(bp), gx, half, counts)
    jbp = {k: jnp.asarray(v) for k, v in bp.items()}
    got = tw.geom_boxes(tw.solid_pieces(jbp), jnp.asarray(gx), jnp.asarray(half), counts)
    for a, b in zip(want, got, strict=True):
        np.testing.assert_allclose(np.asarray(b), a, atol=1e-5)
    pos, quat, size, covered = want
    b = np.broadcast_to(counts, (4,))
    assert pos.shape == (2, int(b.sum()), 3)
    # each geom's boxes are the solid pieces from the first that ends beyond its reach
    # behind (x - half - GEOM_MARGIN_M) on, in order; covered: its last reaches ahead
    pc = tw.solid_pieces(bp)
    first = np.concatenate([[0], np.cumsum(b)])
    for r in range(2):
        ok = True
        for j in range(4):
            lo = gx[r, j] - half[r, j] - tw.GEOM_MARGIN_M
            i0 = int(np.sum(pc["x1"][r, : pc["n"][r]] <= lo))
            real = min(b[j], int(pc["n"][r]) - i0)  # past the last piece: parked
            got = pos[r, first[j] : first[j + 1]]
            np.testing.assert_array_equal(got[:real], pc["pos"][r, i0 : i0 + real])
            assert np.all(got[real:, 2] == tw.PARK_Z_M)
            last = i0 + b[j] - 1
            hi = gx[r, j] + half[r, j] + tw.GEOM_MARGIN_M
            ok &= bool(last >= pc["n"][r] - 1 or pc["x1"][r, last] >= hi)
        assert bool(covered[r]) == ok


def test_window_is_the_same_in_numpy_and_jax():
    import jax.numpy as jnp

    bp = terrain.stack_tracks(
        [terrain.parse_track(s) for s in ("0:1,stairs:5:0.05:0.3,3:2:6", "rough:6:0.03:1")]
    )
    x = np.array([1.7, 3.1])
    want = tw.window(tw.solid_pieces(bp), x)
    got = tw.window(tw.solid_pieces({k: jnp.asarray(v) for k, v in bp.items()}), jnp.asarray(x))
    for a, b in zip(want, got, strict=True):
        np.testing.assert_allclose(np.asarray(b), a, atol=1e-5)
    pos, quat, size, covered = want
    assert covered.all() and pos.shape == (2, tw.WINDOW_BOXES, 3)
    # the top face of every real box lies on the track: its top-centre is on the profile
    # (rolled pieces at y = 0)
    w, qx, qy, qz = np.moveaxis(quat, -1, 0)
    n = np.stack([2 * (qx * qz + w * qy), 2 * (qy * qz - w * qx), 1 - 2 * (qx * qx + qy * qy)], -1)
    top = pos + n * size[..., 2:3]
    real = size[..., 0] > tw.PARK_SIZE_M
    for r in range(2):
        got_z = top[r, real[r], 2]
        want_z = terrain.height({k: v[r] for k, v in bp.items()}, top[r, real[r], 0])
        np.testing.assert_allclose(got_z, want_z, atol=1e-9)


def test_episodes_take_the_terrain_of_their_model_and_configs_check_it():
    from lmpc_jax import tracks
    from lmpc_jax.robots import get_robot

    rabbit = get_robot("rabbit")
    assert Episodes(rabbit).terrain == "patches"
    assert Episodes(rabbit, tw.geometry_model(rabbit)).terrain == "geometry"  # training's env
    with pytest.raises(ValueError, match="terrain 'boxes' is not allowed"):
        Episodes(rabbit, terrain="boxes")
    with pytest.raises(ValueError, match="terrain='boxes' is not allowed"):
        tracks.TrackConfig(terrain="boxes")
    # MJX's per-geom layout is not MuJoCo C's: refused with one line
    with pytest.raises(ValueError, match="per-geom box layout"):
        Episodes(rabbit, tw.geometry_model(rabbit, per_geom=2))


def test_training_envs_have_the_backends_layout_and_boxes_for_the_pools_pieces():
    """A run on the real geometry trains in the window layout on MuJoCo C (its episodes
    take the env's model) and in the per-geom layout in MJX, both with boxes enough for
    the pool's shortest pieces (random tracks of 5-cm treads: more than the defaults)."""
    from lmpc_jax import tracks
    from lmpc_jax.robots import get_robot
    from lmpc_jax.train import training_env

    rabbit = get_robot("rabbit")
    cfg = tracks.TrackConfig(
        random_tracks="random:5:0.5:1:stairs=1:rise=0.02:run=0.05:steps=30",
        random_count=3,
        terrain="geometry",
    )
    pool = tracks.track_pool(cfg)
    pieces = tw.solid_pieces(pool)
    cpu = training_env(rabbit, "geometry", "mujoco", pool)
    assert not tw.is_per_geom(cpu.model)
    assert tw.slot_count(cpu.model) == tw.window_boxes(pieces) > tw.WINDOW_BOXES
    eps = Episodes(rabbit, cpu.model)
    assert eps.terrain == "geometry" and len(eps.box_mocap) == tw.slot_count(cpu.model)
    mjx = training_env(rabbit, "geometry", "mjx", pool)
    assert tw.is_per_geom(mjx.model)
    want = tw.per_geom_boxes(pieces, mjx.extent_w, mjx.extent_c)
    assert mjx.geom_box_counts == want and max(want) > tw.GEOM_BOXES
    assert tw.slot_count(mjx.model) == sum(want) == len(mjx.box_mocap)
    assert not tw.has_window(training_env(rabbit, "patches", "mujoco", pool).model)


def test_episodes_grow_their_window_to_the_tracks():
    """A geometry Episodes of its own model takes tracks whose pieces need more than
    WINDOW_BOXES boxes (it rebuilds its window), and walks them as the static model of
    the track; one given a model with too few slots refuses them with one line."""
    pol = load_policy("policies/rabbit_slopes.json")
    robot = robot_of(pol)
    spec = "0:0.3,stairs:30:0.01:0.05,0:10"
    track = terrain.parse_track(spec)
    eps = Episodes(robot, terrain="geometry")
    assert len(eps.box_mocap) == tw.WINDOW_BOXES
    fell_w, dist_w = _walk(robot, pol.params, [track], 8.0, "geometry")
    fell_s, dist_s = compare("policies/rabbit_slopes.json", [spec], 8.0)[2:]
    _assert_agree([spec], fell_w, dist_w, fell_s, dist_s)
    assert dist_s[0] > 2.0  # it walked over the stairs
    small = Episodes(robot, tw.geometry_model(robot))
    worlds = {"track": terrain.stack_tracks([track]), "joint_noise": np.zeros((1, small.nu))}
    p = {k: np.asarray(v, np.float64)[None] for k, v in pol.params.items()}
    with pytest.raises(ValueError, match=r"need a terrain window of \d+ boxes, the model has 16"):
        small.run(p, worlds, 2, ("distance",))


def test_episodes_size_their_window_to_the_tracks_and_larger_windows_walk_the_same():
    """An Episodes of its own geometry model takes exactly the slots its tracks need
    (`window_boxes`: 3 on slopes of 1 m and more, more on stairs), and the same walks in a
    given model of 12 slots more are the same, bit for bit (slots beyond the need never
    touch a body); an episode batch of other tracks resizes it again."""
    pol = load_policy("policies/rabbit_slopes.json")
    robot = robot_of(pol)
    for spec in ("0:1,10:3,-8:3,0:5", "0:0.5,stairs:10:0.04:0.3,0:1,stairs:10:-0.04:0.3,0:5"):
        track = terrain.parse_track(spec)
        need = tw.window_boxes(tw.solid_pieces(terrain.breakpoints(track)))
        own = Episodes(robot, terrain="geometry")
        worlds = {
            "track": terrain.stack_tracks([track, track]),
            "joint_noise": np.stack([seeded_joint_noise([9001, i, 0], own.nu) for i in range(2)]),
        }
        p = {
            k: np.broadcast_to(np.asarray(v, np.float64), (2,) + np.shape(v))
            for k, v in pol.params.items()
        }
        n = int(round(6.0 / own.dt))
        a = own.run(p, worlds, n)
        assert tw.slot_count(own.model) == need == len(own.box_mocap)
        big = Episodes(robot, tw.geometry_model(robot, need + 12))
        b = big.run(p, worlds, n)
        assert a.keys() == b.keys()
        for key in a:
            np.testing.assert_array_equal(a[key], b[key], err_msg=f"{spec}: {key}")
        assert a["distance"].min() > 1.0 and not a["fell"].any()  # (it walked)
    slopes = terrain.breakpoints(terrain.parse_track("0:1,10:3,-8:3,0:5"))
    assert need > 3 and tw.window_boxes(tw.solid_pieces(slopes)) == 3 < tw.WINDOW_BOXES


def test_randomised_worlds_do_not_depend_on_the_terrain_layout():
    """A world's draw (`world.randomize`) covers the robot's bodies only: the same episode
    in windows of 16 and 40 slots, under the moderate preset, is the same walk."""
    from lmpc_jax.stats import episode_worlds
    from lmpc_jax.world import randomize

    pol = load_policy("policies/rabbit_slopes.json")
    robot = robot_of(pol)
    spec = randomize.load("moderate")
    outs = []
    for k in (tw.WINDOW_BOXES, 40):
        eps = Episodes(robot, tw.geometry_model(robot, k))
        assert tw.robot_bodies(eps.model) == robot.load_model().nbody
        w = episode_worlds(
            eps.nu,
            9001,
            [0, 1],
            6.0,
            track="0:1,8:3,0:5",
            randomize=spec,
            dt=eps.dt,
            n_body=tw.robot_bodies(eps.model),
        )
        p = {
            key: np.broadcast_to(np.asarray(v, np.float64), (2,) + np.shape(v))
            for key, v in pol.params.items()
        }
        outs.append(eps.run(p, w, int(round(6.0 / eps.dt)), ("distance", "steps")))
    np.testing.assert_array_equal(outs[0]["distance"], outs[1]["distance"])
    assert np.max(outs[0]["distance"]) > 1.0 and not np.all(outs[0]["fell"])


@pytest.mark.slow
def test_mjx_window_matches_mujoco_c():
    """The same terrain in MJX (LmpcEnv.create_geometry: the per-geom layout, boxes sized
    to the tracks, here 6 cm treads among them) walks as MuJoCo C does (the window)."""
    from lmpc_jax.experiments.acceptance import _walks_c, _walks_mjx

    pol = load_policy("policies/rabbit_nominal.json")
    robot = robot_of(pol)
    specs = ("0:1,13:3,0:2", "0:0.5,stairs:5:0.03:0.3,0:5", "0:0.2,stairs:10:0.01:0.06,0:5")
    tracks = [terrain.parse_track(s) for s in specs]
    c = _walks_c(robot, pol.params, tracks, 4.0, "geometry")
    j = _walks_mjx(robot, pol.params, tracks, 4.0, "geometry")
    for a, b in zip(c, j, strict=True):
        assert a["fell"] == b["fell"]
        assert abs(a["distance_m"] - b["distance_m"]) <= 0.02 * max(abs(a["distance_m"]), 0.5)


@pytest.mark.parametrize("name", ["rabbit_slopes", "digit_slopes"])
def test_a_standing_robot_rests_on_its_feet_on_the_real_geometry(name):
    """Every body collides with the terrain boxes, so a leg geom reaching below the foot
    would carry the robot instead (Rabbit's shin capsules, radius 2.5 cm, once ended at the
    2 cm foot spheres' centres: it stood on its shins 5 mm above its feet, the contact
    switches at their threshold). Standing still (the policies' level-start stand), the
    feet rest at the same height on the boxes as on the support patches (within 1 mm), and
    the contact switches are closed."""
    from lmpc_jax.deploy import Runner

    pol = load_policy(f"policies/{name}.json")
    robot = robot_of(pol)
    feet = {}
    for mode, model in (("patches", None), ("geometry", tw.geometry_model(robot))):
        runner = Runner(robot, pol.params, model)
        seen = []

        def watch(b, runner=runner, seen=seen):
            seen.append(np.asarray(b.site_xpos)[0, runner.episodes.foot_sites, 2].copy())

        assert not runner.run("0:5", 0.4, watch=watch).fell
        feet[mode] = seen[-1]
    np.testing.assert_allclose(feet["geometry"], feet["patches"], atol=1e-3)
    # the contact switches closed, with half their clearance to spare
    assert np.all(feet["geometry"] - robot.foot_radius < 0.5 * CONTACT_CLEARANCE)


def test_the_window_is_written_again_only_where_its_first_piece_changes():
    """WindowTable.moved: every simulation at first; then only those whose torso crossed
    into a window starting at another piece (the boxes are a function of that piece)."""
    tracks = [terrain.parse_track(s) for s in ("0:1,10:2,0:3", "0:0.5,stairs:4:0.05:0.3,0:5")]
    table = tw.WindowTable(terrain.stack_tracks(tracks))
    x = np.array([0.2, 0.2])
    moved, i0 = table.moved(x)
    assert moved.all()
    table.written(np.arange(2), i0)
    assert not table.moved(x + 0.05)[0].any()  # the same pieces
    # the second's torso 1.2 m past its first tread's end: the flat before (piece 1,
    # after the far flat), the run-up and that tread have left its window
    x2 = np.array([0.2, 0.5 + 0.3 + tw.REACH_M + 0.01])
    moved, i1 = table.moved(x2)
    assert moved.tolist() == [False, True] and (i0[1], i1[1]) == (1, 4)
    ids = np.array([1])
    assert table.moved(x2[ids], ids)[0].tolist() == [True]
    table.written(ids, i1[ids])
    assert not table.moved(x2)[0].any()
    # what is written for a moved simulation is its window from the new piece
    pos, _, _ = table.boxes(x2[ids], ids)
    want = tw.window({k: v[ids] for k, v in table.pieces.items()}, x2[ids])[0]
    np.testing.assert_array_equal(pos, want)


@pytest.mark.parametrize("name", ["rabbit_slopes", "digit_slopes"])
def test_mjx_keeps_more_contacts_than_can_touch_at_once(name):
    """MJX's per-geom layout keeps the robot's mjx_terrain_contacts most penetrating
    contacts (max_contact_points), not one per pair and box corner: exact while no more
    than that many touch at once. Along walks over stairs, rough ground, bumps and
    cross-slopes on the real geometry in MuJoCo C (which makes only the touching
    contacts), at most half that many touch (a fall's included); the window layout
    carries no such limit."""
    import dataclasses

    pol = load_policy(f"policies/{name}.json")
    robot = robot_of(pol)
    k = robot.mjx_terrain_contacts
    m = tw.geometry_model(robot, per_geom=2)
    assert m.nnumeric == 1 and m.numeric_data[0] == k > 0
    assert mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_NUMERIC, 0) == "max_contact_points"
    assert tw.geometry_model(robot).nnumeric == 0  # the window (MuJoCo C's) layout
    free = dataclasses.replace(robot, mjx_terrain_contacts=0)
    assert tw.geometry_model(free, per_geom=2).nnumeric == 0
    specs = (
        "0:0.5,stairs:6:0.05:0.3,0:1,stairs:6:-0.05:0.3,0:3",
        "0:0.5,rough:3:0.02:4,10:0.3,-10:0.3,10:0.3,0:3",
        "0:0.5,8:1:10,-8:1:-10,0:1:10,0:3",
    )
    tracks = [terrain.parse_track(s) for s in specs]
    most = [0]
    calls = [0]

    def watch(b):
        calls[0] += 1
        if calls[0] % 4:
            return
        for i in range(b.nsim):
            d = b.get_data(i)
            mujoco.mj_forward(b.get_model(i), d)
            most[0] = max(most[0], int(d.ncon))

    _, distance = _walk(robot, pol.params, tracks, 6.0, "geometry", watch=watch)
    assert np.all(distance > 1.0)  # they walk onto the pieces
    assert 2 <= most[0] <= k / 2


@pytest.mark.slow
@pytest.mark.parametrize("name", ["rabbit_nominal", "digit_slopes"])
def test_mjx_walks_alike_with_and_without_the_contact_limit(name):
    """MJX's walks on the real geometry with the robot's mjx_terrain_contacts and with every
    pair's contacts (mjx_terrain_contacts=0) over stairs, bumps and cross-slopes: the same
    falls and distances within 1 cm (only the order of the contacts differs: float32
    sums in another order)."""
    import dataclasses

    from lmpc_jax.experiments.acceptance import _walks_mjx

    pol = load_policy(f"policies/{name}.json")
    robot = robot_of(pol)
    specs = (
        "0:0.3,stairs:6:0.04:0.3,0:3",
        "0:0.3,10:0.3,-10:0.3,10:0.3,-10:0.3,0:3",
        "0:0.3,6:1:8,-6:1:-8,0:3",
    )
    tracks = [terrain.parse_track(s) for s in specs]
    limited = _walks_mjx(robot, pol.params, tracks, 3.0, "geometry")
    free = _walks_mjx(
        dataclasses.replace(robot, mjx_terrain_contacts=0), pol.params, tracks, 3.0, "geometry"
    )
    for a, b in zip(limited, free, strict=True):
        assert a["fell"] == b["fell"]
        assert abs(a["distance_m"] - b["distance_m"]) <= 0.01
    assert max(a["distance_m"] for a in limited) > 0.8
