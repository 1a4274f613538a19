"""The MuJoCo C loop's per-step shortcuts change no number: patches left standing where
they would be placed again (point feet on the rows last placed), breakpoint counts summed
in bytes (and in intp on tracks of 255 segments or more), and the C controller stepped in
place with the fallen simulations' state given back."""

import numpy as np
import pytest

from lmpc_jax import policy, terrain
from lmpc_jax.codegen import runtime
from lmpc_jax.episode import metrics as em
from lmpc_jax.episode.cpu import Episodes
from lmpc_jax.robots.rabbit import RABBIT
from lmpc_jax.world import contact
from lmpc_jax.world.contact import HeightTable, PatchTable


def _walk_inputs(R, rng):
    """Per-simulation policies on kinked tracks (feet cross breakpoints; some fall)."""
    p = {
        k: np.broadcast_to(v, (R,) + v.shape).copy() for k, v in policy.seed_params(RABBIT).items()
    }
    p["M"] = p["M"] + rng.normal(0.0, 0.6, p["M"].shape)
    tracks = [
        terrain.parse_track(f"0:0.4,{s}:0.3,{-s}:0.3,0:4") for s in (-15, -8, 5, 8, 12, 15, 10, -12)
    ]
    worlds = {
        "track": terrain.stack_tracks(tracks[:R], 4),
        "joint_noise": rng.normal(0.0, 0.02, (R, RABBIT.n_legs * 2)),
    }
    return p, worlds


@pytest.mark.parametrize("controller", ["numpy", "c"])
def test_patches_left_standing_walk_the_same(controller, monkeypatch):
    if controller == "c" and runtime.find_compiler() is None:
        pytest.skip("no C compiler")
    p, worlds = _walk_inputs(8, np.random.default_rng(5))
    eps = Episodes(RABBIT)
    skipped = []
    in_place = PatchTable.in_place

    def counting(self, j):
        hit = in_place(self, j)
        skipped.append(hit)
        return hit

    monkeypatch.setattr(PatchTable, "in_place", counting)
    got = eps.run(p, worlds, 120, metrics=em.ALL, controller=controller)
    monkeypatch.setattr(PatchTable, "in_place", lambda self, j: False)
    want = eps.run(p, worlds, 120, metrics=em.ALL, controller=controller)
    assert any(skipped) and not all(skipped)  # both: left standing and placed anew
    assert 0 < want["fell"].sum() < 8
    for k in want:
        np.testing.assert_array_equal(got[k], want[k])


def test_breakpoint_counts_in_intp_on_long_tracks():
    """300 segments (60 padded): the counts no longer fit a byte (uint8 would wrap)."""
    rng = np.random.default_rng(2)
    segs = ",".join(f"{rng.choice([-5, 0, 5])}:0.02" for _ in range(60))
    tr = terrain.stack_tracks([terrain.parse_track(segs)] * 3, 300)
    table = HeightTable(tr)
    assert table._count == np.intp
    x = rng.uniform(-1.0, 8.0, (3, 4))
    x[:, 0] = tr["x"][:, -1] + 0.5  # after the last breakpoint: count 301
    want = terrain.height(tr, x)
    np.testing.assert_array_equal(table.height(x).view(np.int64), want.view(np.int64))
    j = table.index(x)
    assert j.dtype == np.intp and (j - table.first)[:, 0].tolist() == [301] * 3
    short = HeightTable(terrain.stack_tracks([terrain.parse_track("0:1,5:1")] * 3))
    assert short._count == np.uint8 and short.index(x).dtype == np.intp
    assert contact._count_dtype(256) == np.uint8 and contact._count_dtype(257) == np.intp


@pytest.mark.skipif(runtime.find_compiler() is None, reason="no C compiler")
def test_c_episode_in_place_gives_back_the_kept_rows():
    """CEpisode.step writes the new state over the old; advance gives back the rows of the
    simulations that were not alive, and ctrl_state's arrays are the caller's own."""
    R = 4
    eps = Episodes(RABBIT)
    c = eps.controller_fn("c")
    from lmpc_jax import control, faults

    state0 = {**control.initial_state(RABBIT.n_legs, xp=np), **faults.initial_state(eps.nu)}
    ctrl = {k: np.broadcast_to(np.asarray(v), (R,) + np.shape(v)).copy() for k, v in state0.items()}
    ctrl["phase"] = np.array([0.1, 0.3, 0.5, 0.7])
    p = policy.seed_params(RABBIT)
    s = {
        "pitch": np.full(R, 0.02),
        "pitch_rate": np.zeros(R),
        "q": np.tile([0.3, -0.6, -0.2, -0.4], (R, 1)),
        "contact": np.array([[True, False]] * R),
    }
    ep = c.episode_stepper(p, ctrl, eps.dt)
    before = ep.state.copy()
    alive = np.array([True, False, True, False])
    q, obs, action, _ = ep.step(s, alive)
    new = ep.ctrl_state()
    want = c.step_with_gains(RABBIT, p, ctrl, s, eps.dt)
    np.testing.assert_array_equal(q, want[0])
    np.testing.assert_array_equal(obs, want[2])
    for k in want[1]:
        np.testing.assert_array_equal(new[k], want[1][k])
    ep.advance()
    rows = lambda a: a.view(np.uint8).reshape(R, -1)  # noqa: E731
    np.testing.assert_array_equal(rows(ep.state)[~alive], rows(before)[~alive])
    np.testing.assert_array_equal(ep.state["phase"][alive], want[1]["phase"][alive])
    ep.step(s)  # in place again: the arrays handed out before stay as they were
    for k in want[1]:
        np.testing.assert_array_equal(new[k], want[1][k])
