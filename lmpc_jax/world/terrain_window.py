"""Terrain as real geometry: a sliding window of the track's segments as collision boxes.

Every body of the robot (feet, shins, thighs, torso; Digit's legs with each other too)
collides with the terrain. The track stays data (one compiled model for a batch of
different tracks): the model carries `WINDOW_BOXES` box geoms on mocap bodies, and each
control step the boxes are put on the track's real pieces around the robot, from the
track's breakpoint arrays:

- a *piece* is the flat before the track, each segment, and the flat after it (and a far
  flat beyond each flat, FAR_FLAT_M, so no walk reaches the world's end); its box
  has its top face on the piece (pitch and cross-slope) and is BOX_THICKNESS_M thick;
- risers (vertical segments) and padding carry no box: a tread's box is thicker than any
  rise (terrain.MAX_RISE_M), so its end face is the riser;
- the window is the K solid pieces from the first one that reaches REACH_M behind the
  torso; boxes left over are parked far below the track.

The boxes' sizes differ from piece to piece, so the slots' geom_size, geom_rbound and
geom_aabb are per-simulation model fields written with the poses (MuJoCo C: expanded
fields of mujoco.batch). A static model with all of a track's pieces compiled as world
boxes (`static_model`) is the reference the window must reproduce
(tests/test_terrain_geometry.py).

Two layouts of the same boxes. The *window* (MuJoCo C's): K slots around the torso
(`window_boxes` of the tracks: as few as cover 2 REACH_M around it, 2 on tracks of long
pieces; WINDOW_BOXES in a model made without tracks), every robot geom colliding with all
of them (MuJoCo C only makes contacts that touch, but each slot is one more body and
broad-phase entry per substep: 16 slots cost Rabbit about a fifth of its rate against 2).
The *per-geom* layout (MJX's, `geometry_model(robot, per_geom=b)`, `geom_boxes`): each
robot geom that touches the terrain has b_g slots of its own on a collision bit of its
own, the pieces under its reach along x (`geom_half_extent`) plus GEOM_MARGIN_M; MJX
collides every allowed pair each substep and keeps a contact and constraint rows for each,
so its cost follows the pairs: sum b_g instead of G x K; of their contacts it keeps the
robot's `mjx_terrain_contacts` most penetrating (MJX's max_contact_points: more than can
touch at once, so the rest have no force). Both are sized from the tracks a
model will simulate (`boxes_needed`: a geom's reach in any pose, the tracks' shortest
pieces): 2 boxes per geom on tracks of long pieces, more on short treads, bumps and rough
ground; then the two layouts give the same contacts (tests/test_terrain_geometry.py).
Boxes too few for a track are refused in MuJoCo C (`WindowTable`); MJX cannot raise
inside a compiled step, so its callers size the model from the tracks first
(`LmpcEnv.create_geometry(robot, tracks=...)`).

The boxes have zero friction: MuJoCo takes the larger friction of the two geoms, so every
contact uses the robot geom's own friction (the feet's, which world.randomize scales).

Array API: `solid_pieces` and `window` are the same code under numpy and jax.numpy.
"""

from __future__ import annotations

import numpy as np

from lmpc_jax import terrain
from lmpc_jax._xp import namespace

#: box slots of a window made without tracks (`geometry_model`'s default; with tracks:
#: `window_boxes`), enough for pieces of about 0.15 m and more
WINDOW_BOXES = 16
#: thickness of a terrain box (m): more than any stair rise
BOX_THICKNESS_M = 0.5
#: full width (y) of a terrain box (m)
BOX_WIDTH_M = 3.0
#: length of the flats modelled before and after the track (m)
FLAT_M = 60.0
#: and beyond them one more flat piece each side (m), so that a walk of any length stays
#: on the ground (evaluate's longest episode, 3600 s, at 1.4 m/s; these robots walk at
#: 0.2-0.7 m/s): apart from the 60 m flats, so the boxes near the track are unchanged
FAR_FLAT_M = 5000.0
#: the window starts at the first piece that reaches this far behind the torso and must
#: reach this far ahead of it (m): more than any body of either robot reaches
REACH_M = 1.2
#: where unused boxes wait (m below the track's start) and their half-size (m)
PARK_Z_M = -50.0
PARK_SIZE_M = 0.01
#: collision bits: robot geoms that touch the terrain, and Digit's two legs
TERRAIN_BIT, LEFT_LEG_BIT, RIGHT_LEG_BIT = 8, 16, 32
SLOT_BODY = "terrain_box_{}"
#: MJX's `max_geom_pairs` (collide only the closest pairs of each kind, by bounding
#: sphere) is not set: with the long boxes of flats the closest-by-sphere ranking drops
#: real contacts (stairs: 2.2 % distance error at 8 and 16 pairs), so every robot geom
#: is collided with every box (correct, but slow on CPU)
#: the per-geom layout (MJX's, `geometry_model(..., per_geom=b)`): boxes per robot geom
#: where no tracks size them (pieces of about 0.2 m and more), the margin (m) beyond a
#: geom's x-extent its boxes must reach (more than a body moves in a control step), and
#: the first of the geoms' own collision bits
GEOM_BOXES = 3
GEOM_MARGIN_M = 0.05
GEOM_BIT0 = 6
#: the longest half-length (m) of a box MJX is given: longer ones (far flats, segments
#: over 500 m) are cut around the robot every control step (`clip_long_boxes`)
MJX_MAX_HALF_M = 250.0
#: half-sizes (m) the slots are compiled with: the largest box a track can need (a far
#: flat, or one segment as long as a whole track, terrain.MAX_TRACK_LENGTH_M along its
#: slope). MuJoCo C's broad phase bounds a slot's body by its compiled box, so a
#: piece longer than this would get no contacts: `WindowTable` refuses such tracks
MAX_BOX_HALF_SIZE = (
    max(FLAT_M, FAR_FLAT_M, terrain.MAX_TRACK_LENGTH_M) / 2 + 1.0,
    BOX_WIDTH_M / 2,
    BOX_THICKNESS_M / 2,
)


def solid_pieces(track_bp):
    """The track's pieces that carry a box, in order, as box tables (..., P) with P = K+4
    (the far flat, the flat, the K segments, the flat, the far flat):
    "x0", "x1" (m, horizontal extent), "pos" (..., P, 3), "quat" (..., P, 4), "size"
    (..., P, 3) half-sizes, and "n" (...) the number of solid pieces (the first n entries;
    the rest are parked boxes)."""
    xp = namespace(track_bp["x"])
    xb, zb = track_bp["x"], track_bp["z"]
    first, last = xb[..., :1], xb[..., -1:]
    before, after = first - FLAT_M, last + FLAT_M
    x0 = xp.concatenate([before - FAR_FLAT_M, before, xb[..., :-1], last, after], axis=-1)
    x1 = xp.concatenate([before, first, xb[..., 1:], after, after + FAR_FLAT_M], axis=-1)
    z_first, z_last = zb[..., :1], zb[..., -1:]
    z0 = xp.concatenate([z_first, z_first, zb[..., :-1], z_last, z_last], axis=-1)
    z1 = xp.concatenate([z_first, z_first, zb[..., 1:], z_last, z_last], axis=-1)
    zero = xp.zeros_like(xb[..., :1])
    roll = track_bp.get("roll")
    r = xp.zeros_like(x0) if roll is None else xp.concatenate([zero, zero, roll, zero, zero], -1)
    dx, dz = x1 - x0, z1 - z0
    solid = dx > 0  # risers and padding have no tread
    # solid pieces first, in track order (a stable sort on "not solid")
    order = xp.argsort(xp.where(solid, 0, 1), axis=-1, stable=True)

    def take(a):
        return xp.take_along_axis(a, order, axis=-1)

    x0, x1, z0, z1, r, dx, dz = (take(a) for a in (x0, x1, z0, z1, r, dx, dz))
    n = xp.sum(solid.astype(xp.int32), axis=-1)
    ok = xp.arange(x0.shape[-1]) < n[..., None]
    a = xp.arctan2(dz, xp.where(ok, dx, 1.0))
    length = xp.sqrt(dx * dx + dz * dz)
    # the box's top face is the piece: its centre lies half a thickness below the piece's
    # midpoint along the (pitched, rolled) normal
    normal = xp.stack([-xp.cos(r) * xp.sin(a), -xp.sin(r), xp.cos(r) * xp.cos(a)], axis=-1)
    mid = xp.stack([(x0 + x1) / 2, xp.zeros_like(x0), (z0 + z1) / 2], axis=-1)
    pos = mid - normal * (BOX_THICKNESS_M / 2)
    size = xp.stack(
        [
            length / 2,
            xp.full_like(length, BOX_WIDTH_M / 2),
            xp.full_like(length, BOX_THICKNESS_M / 2),
        ],
        axis=-1,
    )
    quat = terrain.plane_quat(a, r)
    parked_pos = xp.stack([x0 * 0.0, x0 * 0.0, x0 * 0.0 + PARK_Z_M], axis=-1)
    pos = xp.where(ok[..., None], pos, parked_pos)
    size = xp.where(ok[..., None], size, PARK_SIZE_M)
    return {"x0": x0, "x1": x1, "pos": pos, "quat": quat, "size": size, "n": n}


def first_piece(pieces, torso_x, k: int = WINDOW_BOXES):
    """The window's first piece i0 (...), the first solid piece that ends beyond
    torso_x - REACH_M (the window of a torso at torso_x (...) is pieces i0 ... i0 + k - 1),
    and `covered` (...): the window reaches REACH_M ahead of the torso."""
    xp = namespace(pieces["x1"], torso_x)
    x1, n = pieces["x1"], pieces["n"]
    i0 = _first_beyond(pieces, (torso_x - REACH_M)[..., None])[..., 0]
    last = xp.take_along_axis(x1, xp.clip(i0 + k - 1, 0, x1.shape[-1] - 1)[..., None], -1)
    return i0, (i0 + k >= n) | (last[..., 0] >= torso_x + REACH_M)


def _first_beyond(pieces, lo):
    """Index (..., G) of the first solid piece that ends beyond lo (..., G) (m): the count
    of solid pieces ending at or before it."""
    xp = namespace(pieces["x1"], lo)
    x1, n = pieces["x1"], pieces["n"]
    ok = xp.arange(x1.shape[-1]) < n[..., None]  # (..., P)
    behind = ok[..., None, :] & (x1[..., None, :] <= lo[..., None])  # (..., G, P)
    return xp.sum(behind.astype(xp.int32), axis=-1)


def _boxes_at(pieces, idx):
    """pos (..., S, 3), quat (..., S, 4), size (..., S, 3) of the solid pieces idx (..., S)
    (slots); slots past the last solid piece hold parked boxes."""
    xp = namespace(pieces["x1"], idx)
    x1, n = pieces["x1"], pieces["n"]
    valid = idx < n[..., None]
    idx_c = xp.clip(idx, 0, x1.shape[-1] - 1)

    def take(a):  # (..., P, c) -> (..., S, c)
        i = xp.broadcast_to(idx_c[..., None], idx_c.shape + a.shape[-1:])
        return xp.take_along_axis(a, i, axis=-2)

    pos, quat, size = take(pieces["pos"]), take(pieces["quat"]), take(pieces["size"])
    parked = xp.asarray([0.0, 0.0, PARK_Z_M], dtype=pos.dtype)
    pos = xp.where(valid[..., None], pos, parked)
    size = xp.where(valid[..., None], size, PARK_SIZE_M)
    return pos, quat, size


def window(pieces, torso_x, k: int = WINDOW_BOXES):
    """The k boxes around a torso at torso_x (...): pos (..., k, 3), quat (..., k, 4),
    size (..., k, 3), and `covered` (...): the window reaches REACH_M ahead of the torso.

    Slot j holds solid piece i0 + j (`first_piece`); slots past the last solid piece hold
    parked boxes."""
    xp = namespace(pieces["x1"], torso_x)
    i0, covered = first_piece(pieces, torso_x, k)
    return (*_boxes_at(pieces, i0[..., None] + xp.arange(k)), covered)


def geom_boxes(pieces, geom_x, half_extent, b=GEOM_BOXES):
    """The boxes of the per-geom layout (`geometry_model(..., per_geom=b)`): for each of
    G robot geoms at geom_x (..., G) (m) reaching half_extent (..., G) (m) along x
    (`geom_half_extent`), its b_g solid pieces from the first one that ends beyond
    geom_x - half_extent - GEOM_MARGIN_M (b: an int, the same for every geom, or G ints,
    `per_geom_boxes`): pos (..., S, 3), quat (..., S, 4), size (..., S, 3) with S = sum
    b_g, geom by geom; and `covered` (...): every geom's pieces reach GEOM_MARGIN_M beyond
    its extent ahead (else a piece under it has no box)."""
    xp = namespace(pieces["x1"], geom_x)
    x1, n = pieces["x1"], pieces["n"]
    n_geom = geom_x.shape[-1]
    counts = np.broadcast_to(np.asarray(b, dtype=np.int64), (n_geom,))
    b_max = int(counts.max())
    i0 = _first_beyond(pieces, geom_x - half_extent - GEOM_MARGIN_M)  # (..., G)
    idx = i0[..., None] + xp.arange(b_max)  # (..., G, b_max)
    flat = xp.reshape(idx, idx.shape[:-2] + (-1,))  # (..., G b_max), geom by geom
    # each geom's last box (..., G) reaches the geom's extent ahead, or no piece is left
    last_i = xp.take(flat, xp.asarray(np.arange(n_geom) * b_max + counts - 1), axis=-1)
    last = xp.take_along_axis(x1, xp.clip(last_i, 0, x1.shape[-1] - 1), axis=-1)
    hi = geom_x + half_extent + GEOM_MARGIN_M
    covered = xp.all((last_i >= n[..., None] - 1) | (last >= hi), axis=-1)
    if np.any(counts != b_max):  # the slots geom by geom: b_g of each geom's b_max
        keep = np.concatenate([g * b_max + np.arange(c) for g, c in enumerate(counts)])
        flat = xp.take(flat, xp.asarray(keep), axis=-1)
    return (*_boxes_at(pieces, flat), covered)


def boxes_needed(pieces, spans) -> np.ndarray:
    """The fewest boxes (S,) that always cover an interval of each length spans (S,) (m)
    along x on the tracks of `pieces` (`solid_pieces`, one track or a batch): boxes taken
    from the first solid piece that ends beyond the interval's start must reach its end
    (as `window` and `geom_boxes` take them). For an interval starting just before the
    end e_i of piece i that is piece i up to the first piece ending at or beyond e_i +
    span (or the last piece). At least 2."""
    x1 = np.asarray(pieces["x1"], np.float64)
    x1 = x1.reshape(-1, x1.shape[-1])
    n = np.asarray(pieces["n"]).reshape(-1)
    spans = np.atleast_1d(np.asarray(spans, np.float64))
    need = np.full(spans.shape, 2, np.int64)
    for ends, k in zip(x1, n, strict=True):
        e = ends[: int(k)]
        j = np.searchsorted(e, e[:, None] + spans[None, :], side="left")  # (k, S)
        b = np.minimum(j, len(e) - 1) - np.arange(len(e))[:, None] + 1
        need = np.maximum(need, b.max(axis=0))
    return need


def window_boxes(pieces) -> int:
    """The window's slots (`geometry_model`'s k) that cover the tracks of `pieces`: the
    fewest that always reach from REACH_M behind the torso to REACH_M ahead of it
    (`boxes_needed` over 2 REACH_M; at least 2). Slots beyond them would hold pieces out
    of every body's reach, or parked boxes: they never touch, so a larger window walks
    the same, bit for bit (tests/test_terrain_geometry.py), only slower."""
    return int(boxes_needed(pieces, [2 * REACH_M])[0])


def per_geom_boxes(pieces, w, c) -> tuple[int, ...]:
    """Boxes (G,) of each robot geom in the per-geom layout (`geometry_model`'s per_geom)
    that cover the tracks of `pieces` in any pose: a geom of `geom_half_extent` (w, c)
    reaches at most |w| + c along x, so its boxes must cover 2 (|w| + c + GEOM_MARGIN_M)."""
    reach = np.linalg.norm(np.asarray(w, np.float64), axis=-1) + np.asarray(c, np.float64)
    return tuple(int(v) for v in boxes_needed(pieces, 2 * (reach + GEOM_MARGIN_M)))


def geom_half_extent(model, geoms):
    """(w (G, 3), c (G,)): a robot geom's half-extent along world x is |R[0, :]| . w + c
    for its world rotation R (geom_xmat): a sphere's radius, a capsule's radius plus its
    axis' x reach, a box's corners; other shapes their bounding sphere (c = rbound)."""
    import mujoco

    w = np.zeros((len(geoms), 3))
    c = np.zeros(len(geoms))
    for i, g in enumerate(geoms):
        t, size = model.geom_type[g], model.geom_size[g]
        if t == mujoco.mjtGeom.mjGEOM_SPHERE:
            c[i] = size[0]
        elif t == mujoco.mjtGeom.mjGEOM_CAPSULE:
            w[i, 2], c[i] = size[1], size[0]
        elif t == mujoco.mjtGeom.mjGEOM_BOX:
            w[i] = size
        else:
            c[i] = model.geom_rbound[g]
    return w, c


def geom_reach(geom_xmat, w, c):
    """Half-extents (G,) (m) along world x of geoms with world rotations geom_xmat (G, 3,
    3) or (G, 9) and `geom_half_extent`'s (w, c): |R[0, :]| . w + c."""
    xp = namespace(geom_xmat)
    row = xp.reshape(geom_xmat, (-1, 3, 3))[:, 0, :]
    return xp.sum(xp.abs(row) * w, axis=-1) + c


def clip_long_boxes(pos, quat, size, x_ref, half_max: float = MJX_MAX_HALF_M):
    """Boxes (pos (..., S, 3), quat (..., S, 4), size (..., S, 3)) longer than 2 half_max
    (m) cut along their own x axis to 2 half_max, centred as near x_ref (..., S) (m, world
    x) as the box allows: MJX's float32 collisions lose contacts on boxes kilometres long
    (a far flat), while the cut box has the same faces within half_max of x_ref (its end
    faces too, where they are that near). Shorter boxes are returned as they are (pos,
    size); quat is unchanged."""
    xp = namespace(pos, x_ref)
    w, qx, qy, qz = (quat[..., i] for i in range(4))
    u = xp.stack(  # the box's x axis in the world
        [1 - 2 * (qy * qy + qz * qz), 2 * (qx * qy + w * qz), 2 * (qx * qz - w * qy)], axis=-1
    )
    h = size[..., 0]
    long = h > half_max
    reach = xp.where(long, h - half_max, 0.0)
    s_ref = (x_ref - pos[..., 0]) / u[..., 0]  # x_ref along the axis from the centre
    mid = xp.where(long, xp.clip(s_ref, -reach, reach), 0.0)
    pos = pos + u * mid[..., None]
    size = xp.concatenate([xp.where(long, half_max, h)[..., None], size[..., 1:]], axis=-1)
    return pos, size


def box_rbound_aabb(size, xp=np):
    """geom_rbound (...) and geom_aabb (..., 6) of boxes of half-sizes size (..., 3)."""
    rbound = xp.sqrt(xp.sum(size * size, axis=-1))
    return rbound, xp.concatenate([xp.zeros_like(size), size], axis=-1)


# -- models ---------------------------------------------------------------------------------
def _collide_everything(spec, robot) -> None:
    """Every robot geom touches the terrain bit; Digit-like robots' legs touch each other;
    the support patches are switched off."""
    import mujoco

    patches = set(robot.patch_bodies)
    legs = {}  # body name -> bit, for the bodies under a leg's root
    for side, bit in (("left", LEFT_LEG_BIT), ("right", RIGHT_LEG_BIT)):
        root = spec.body(f"{side}_hip_roll")
        if root is None:
            continue
        stack = [root]
        while stack:
            b = stack.pop()
            legs[b.name] = bit
            stack += list(b.bodies)
    other = {LEFT_LEG_BIT: RIGHT_LEG_BIT, RIGHT_LEG_BIT: LEFT_LEG_BIT}
    for g in spec.geoms:
        body = g.parent.name
        if body in patches:
            g.contype, g.conaffinity = 0, 0
            continue
        if body == "world" or g.type == mujoco.mjtGeom.mjGEOM_PLANE:
            continue
        g.contype = int(g.contype) | TERRAIN_BIT
        if body in legs:
            g.contype = int(g.contype) | legs[body]
            g.conaffinity = int(g.conaffinity) | other[legs[body]]


def _add_box(parent, name, pos, quat, size, rgba=(0.5, 0.55, 0.45, 1.0)):
    import mujoco

    return parent.add_geom(
        name=name,
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=[float(v) for v in size],
        pos=[float(v) for v in pos],
        quat=[float(v) for v in quat],
        contype=0,
        conaffinity=TERRAIN_BIT,
        condim=3,
        friction=[0.0, 0.0, 0.0],
        rgba=list(rgba),
    )


def geometry_model(robot, k: int = WINDOW_BOXES, per_geom=0):
    """The robot's model with k terrain boxes on mocap bodies (SLOT_BODY) and every robot
    body colliding with them; the robot's bodies, joints and geoms keep their ids (the
    slots' bodies come after the robot's: `robot_bodies`).

    per_geom = b > 0 (an int, or G ints: `per_geom_boxes`): the per-geom layout instead
    (MJX's: its cost grows with the pairs of geoms it collides, not with the contacts
    MuJoCo C finds): each of the G robot geoms that touch the terrain (`terrain_geoms`)
    gets its own b_g boxes (`geom_boxes`: geom by geom), on a collision bit of its own,
    and collides with those only; k is then sum b_g."""
    import mujoco

    spec = mujoco.MjSpec.from_file(robot.model_path())
    _collide_everything(spec, robot)
    owners = [None] * k
    per_geom_layout = bool(np.any(np.asarray(per_geom) > 0))
    if per_geom_layout:
        touching = [g for g in spec.geoms if int(g.contype) & TERRAIN_BIT]
        if GEOM_BIT0 + len(touching) > 31:
            raise ValueError(f"{len(touching)} geoms touch the terrain: too many collision bits")
        counts = np.broadcast_to(np.asarray(per_geom, np.int64), (len(touching),))
        if np.any(counts < 1):
            raise ValueError(f"per_geom={per_geom!r}: every geom needs at least one box")
        owners = []
        for i, g in enumerate(touching):
            bit = 1 << (GEOM_BIT0 + i)
            g.contype = int(g.contype) | bit
            owners += [bit] * int(counts[i])
    for j, bit in enumerate(owners):
        body = spec.worldbody.add_body(name=SLOT_BODY.format(j), mocap=True, pos=[0, 0, PARK_Z_M])
        # compiled at the largest size a piece can have: the body's bounding volume
        # (bvh_aabb, MuJoCo's mid-phase) then holds every box the slot will carry
        box = _add_box(body, f"terrain_box_{j}", [0, 0, 0], [1, 0, 0, 0], MAX_BOX_HALF_SIZE)
        if bit is not None:
            box.conaffinity = bit
    own = any(n.name == "max_contact_points" for n in spec.numerics)  # the model's wins
    if per_geom_layout and robot.mjx_terrain_contacts > 0 and not own:
        # MJX's: keep the robot's mjx_terrain_contacts most penetrating contacts, not one
        # per pair and box corner (MuJoCo C makes only the touching ones and ignores it)
        spec.add_numeric(name="max_contact_points", data=[float(robot.mjx_terrain_contacts)])
    return spec.compile()


def terrain_geoms(model):
    """Ids (G,) of the robot geoms that collide with the terrain (TERRAIN_BIT), in order."""
    return np.flatnonzero((model.geom_contype & TERRAIN_BIT) > 0)


def static_model(robot, track: terrain.Track):
    """The reference: the robot's model with every piece of `track` compiled as a static
    collision box (the boxes of `solid_pieces`), colliding as in `geometry_model`."""
    import mujoco

    spec = mujoco.MjSpec.from_file(robot.model_path())
    _collide_everything(spec, robot)
    pc = solid_pieces(terrain.breakpoints(track))
    for i in range(int(pc["n"])):
        _add_box(spec.worldbody, f"track_box_{i}", pc["pos"][i], pc["quat"][i], pc["size"][i])
    return spec.compile()


def has_window(model) -> bool:
    """Whether a compiled model carries the terrain window's box slots."""
    import mujoco

    return mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, SLOT_BODY.format(0)) >= 0


def slot_count(model) -> int:
    """How many terrain box slots a compiled model carries (0: none)."""
    import mujoco

    k = 0
    while mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, SLOT_BODY.format(k)) >= 0:
        k += 1
    return k


def robot_bodies(model) -> int:
    """The robot's bodies (world included) in a model, the terrain slots' left out: the
    bodies that `world.randomize` draws a mass scale for, the same in every layout."""
    import mujoco

    first = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, SLOT_BODY.format(0))
    return int(model.nbody) if first < 0 else int(first)


def is_per_geom(model) -> bool:
    """Whether a geometry model has the per-geom layout (each slot colliding with one
    robot geom's own bit) rather than the window (every slot on TERRAIN_BIT)."""
    if not has_window(model):
        return False
    _, geoms = slot_ids(model, 1)
    return int(model.geom_conaffinity[geoms[0]]) != TERRAIN_BIT


def slot_ids(model, k: int | None = None):
    """(mocap ids (k,), geom ids (k,)) of the window's box slots in a geometry model
    (k: all of them, `slot_count`)."""
    import mujoco

    k = slot_count(model) if k is None else k
    bodies = [
        mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, SLOT_BODY.format(j)) for j in range(k)
    ]
    if not bodies or min(bodies) < 0:
        raise ValueError(
            "the model has no terrain window (use world.terrain_window.geometry_model)"
        )
    mocap = np.array([model.body_mocapid[b] for b in bodies])
    geoms = np.array([model.body_geomadr[b] for b in bodies])
    return mocap, geoms


class WindowTable:
    """The window of a batch of R tracks in MuJoCo C: the pieces computed once per batch,
    the boxes placed from the torsos' x (duck-types contact.PatchTable for episode.cpu).

    A window is fixed by its first piece (`window`: slot j holds solid piece i0 + j), so
    `moved` tells which simulations' i0 changed since their boxes were last written: only
    those need writing again (a torso crosses a piece boundary about once per metre, the
    boxes are placed every control step)."""

    def __init__(self, track_bp, k: int = WINDOW_BOXES):
        self.k = k
        self.pieces = solid_pieces(track_bp)
        half = np.asarray(self.pieces["size"])[..., 0]
        if np.any(half > MAX_BOX_HALF_SIZE[0]):
            raise ValueError(
                f"a track piece of {2 * float(half.max()):g} m is longer than the terrain "
                f"boxes allow ({2 * MAX_BOX_HALF_SIZE[0]:g} m); split it into shorter segments"
            )
        # each simulation's first piece in its boxes (-1: none written yet)
        self._written = np.full(track_bp["x"].shape[0], -1)

    def _refuse_uncovered(self, covered) -> None:
        if not np.all(covered):
            raise ValueError(
                f"the terrain window of {self.k} boxes does not reach {REACH_M:g} m ahead of "
                "the robot on this track (too many short segments); use fewer, longer ones"
            )

    def boxes(self, torso_x, ids=None):
        """pos, quat, size (n, k, ...) of the simulations ids (None: all) with torsos at
        torso_x (n,); raises if a track's pieces are too short for the window."""
        pc = self.pieces if ids is None else {key: v[ids] for key, v in self.pieces.items()}
        pos, quat, size, covered = window(pc, torso_x, self.k)
        self._refuse_uncovered(covered)
        return pos, quat, size

    def moved(self, torso_x, ids=None):
        """Which of the simulations ids (None: all) need their boxes written, (n,) bool,
        and their windows' first pieces i0 (n,): written where i0 differs from the one last
        written (`written`); raises, as `boxes`, if a window does not reach far enough."""
        rows = slice(None) if ids is None else ids
        pc = {key: self.pieces[key][rows] for key in ("x1", "n")}
        i0, covered = first_piece(pc, torso_x, self.k)
        self._refuse_uncovered(covered)
        return i0 != self._written[rows], i0

    def written(self, ids, i0) -> None:
        """Record that the boxes of simulations ids (n,) now hold the windows from i0 (n,)."""
        self._written[ids] = i0

    def near_kink(self, foot_x, ids):
        """Geometry needs no re-placement within a control step: all False."""
        return np.zeros(len(ids), bool)


#: how the robot touches the terrain: "patches" (a support plane under each foot, the
#: default), "geometry" (this module's window of boxes; every body collides), "static"
#: (a model with the track compiled in, `static_model`: nothing is placed)
TERRAINS = ("patches", "geometry", "static")


def check_terrain(terrain: str) -> str:
    if terrain not in TERRAINS:
        raise ValueError(f"terrain {terrain!r} is not allowed; use one of {', '.join(TERRAINS)}")
    return terrain
