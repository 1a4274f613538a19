"""The randomised world: specs, draws, and what the world does with them."""

import json
import math
import types

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from lmpc_jax import ars, policy, terrain, tracks
from lmpc_jax.episode.cpu import Episodes
from lmpc_jax.robots import get_robot
from lmpc_jax.world import noise, randomize, sample, sensors

RABBIT = get_robot("rabbit")
DT = 0.01


def _draws(spec, n=3, nbody=8):
    rngs = [np.random.default_rng([5, i, 2]) for i in range(n)]
    return randomize.sample_numpy(randomize.load(spec), rngs, DT, nbody)


def test_presets_load_and_moderate_is_milder_than_hard():
    none, mod, hard = (randomize.load(p) for p in randomize.PRESETS)
    assert none == {}
    assert mod["imu_pitch_bias_deg"] == (-2.0, 2.0) and mod["latency_s"] == (0.0, 0.02)
    for key, (lo, hi) in mod.items():
        h_lo, h_hi = hard[key]
        assert h_lo <= lo and hi <= h_hi, key


@pytest.mark.parametrize(
    "spec, match",
    [
        ({"imu_bias": [0, 1]}, "unknown key 'imu_bias'"),
        ({"latency_s": [0.02, 0.01]}, "latency_s="),
        ({"motor_scale": [0.0, 1.0]}, "motor_scale="),
        ({"friction": [0.5]}, "friction="),
        ({"mass_scale": [True, 1.0]}, "mass_scale="),
        ({"imu_noise_deg": [0, float("nan")]}, "imu_noise_deg="),
        ([1, 2], "must be a JSON object"),
    ],
)
def test_bad_specs_are_refused_in_one_line(spec, match):
    with pytest.raises(randomize.RandomizeSpecError, match=match) as e:
        randomize.validate(spec)
    assert "\n" not in str(e.value)


def test_spec_files_and_unknown_names(tmp_path):
    f = tmp_path / "spec.json"
    f.write_text(json.dumps({"friction": [0.6, 0.6]}))
    assert randomize.load(str(f)) == {"friction": (0.6, 0.6)}
    with pytest.raises(randomize.RandomizeSpecError, match="neither a preset"):
        randomize.load("tough")
    (tmp_path / "bad.json").write_text("{")
    with pytest.raises(randomize.RandomizeSpecError, match="not valid JSON"):
        randomize.load(str(tmp_path / "bad.json"))


def test_draws_respect_the_ranges_and_fixed_values():
    spec = {"imu_pitch_bias_deg": [-2, 2], "latency_s": [0.02, 0.02], "mass_scale": [0.9, 1.1]}
    d = _draws(spec, n=50)
    assert np.all(np.abs(d["imu_bias"][:, 1]) <= math.radians(2.0))
    assert np.all(d["imu_bias"][:, 0] == 0.0)  # roll bias not in the spec: nominal
    assert d["latency"].shape == (50, 3) and np.all(d["latency"][:, 2] == 1.0)  # 2 steps
    assert np.all((d["mass_scale"] >= 0.9) & (d["mass_scale"] <= 1.1))
    assert d["mass_scale"].shape == (50, 8)  # each link its own scale
    assert np.all(d["motor_scale"] == 1.0) and np.all(d["friction"] == 1.0)
    # jax draws of the same spec have the same shapes and ranges
    j = randomize.sample_jax(randomize.load(spec), jax.random.PRNGKey(0), (50,), DT, 8)
    for k, v in d.items():
        assert np.shape(j[k]) == v.shape, k


def test_noise_is_the_same_in_numpy_and_jax_and_standard():
    seed = np.arange(4, dtype=np.uint32)
    a = noise.normal(seed, 7, 5, np)
    b = np.asarray(jax.jit(lambda s: noise.normal(s, 7, 5, jnp))(jnp.asarray(seed)))
    np.testing.assert_allclose(a, b, atol=1e-5)
    assert not np.allclose(noise.normal(seed, 8, 5, np), a)  # a new step, new noise
    big = noise.normal(np.arange(4000, dtype=np.uint32), 3, 25, np)
    assert abs(big.mean()) < 0.02 and abs(big.std() - 1.0) < 0.02


def test_corrupt_adds_the_bias_quantises_and_leaves_nominal_readings_alone():
    s = {
        "pitch": np.full(3, 0.1),
        "pitch_rate": np.zeros(3),
        "q": np.full((3, 4), 0.1234),
        "contact": np.ones((3, 2), bool),
    }
    nominal = sensors.corrupt(s, _draws({}), 0)
    for k in ("pitch", "pitch_rate", "q"):
        np.testing.assert_array_equal(nominal[k], s[k])
    d = _draws({"imu_pitch_bias_deg": [2, 2], "encoder_resolution_deg": [1, 1]})
    out = sensors.corrupt(s, d, 0)
    np.testing.assert_allclose(out["pitch"], 0.1 + math.radians(2.0))
    step = math.radians(1.0)
    np.testing.assert_allclose(out["q"], np.round(0.1234 / step) * step)


def test_delay_lines_delay_by_the_drawn_number_of_steps():
    line = sensors.delay_line(np.zeros((1, 2)), 3, np)
    onehot = np.array([[0.0, 0.0, 1.0, 0.0]])  # two steps
    seen = []
    for k in range(6):
        line, v = sensors.delayed(line, np.array([[k, -k]], float), onehot)
        seen.append(v[0, 0])
    assert seen == [0.0, 0.0, 0.0, 1.0, 2.0, 3.0]


def test_model_fields_scale_only_what_they_name():
    model = RABBIT.load_model()
    nom = randomize.nominal_arrays(model, RABBIT)
    d = _draws({"friction": [0.5, 0.5], "com_offset_m": [0.02, 0.02], "motor_scale": [0.8, 0.8]})
    f = randomize.model_fields(nom, d, np)
    contact = nom["contact_mask"]
    assert contact.sum() == 4  # two feet, two patches
    np.testing.assert_allclose(
        f["geom_friction"][:, contact, 0],
        0.5 * np.broadcast_to(model.geom_friction[contact, 0], (3, 4)),
    )
    np.testing.assert_array_equal(
        f["geom_friction"][:, ~contact],
        np.broadcast_to(model.geom_friction[~contact], (3, (~contact).sum(), 3)),
    )
    torso = nom["torso_mask"]
    np.testing.assert_allclose(
        f["body_ipos"][:, torso], np.broadcast_to(model.body_ipos[torso] + 0.02, (3, 1, 3))
    )
    np.testing.assert_array_equal(
        f["body_ipos"][:, ~torso], np.broadcast_to(model.body_ipos[~torso], (3, (~torso).sum(), 3))
    )
    np.testing.assert_allclose(
        f["actuator_forcerange"], 0.8 * np.broadcast_to(model.actuator_forcerange, (3, 4, 2))
    )


def _episodes(worlds_extra, n_steps=150):
    eps = Episodes(RABBIT)
    R = 3
    p = policy.seed_params(RABBIT)
    pb = {k: np.broadcast_to(v, (R,) + v.shape).copy() for k, v in p.items()}
    trk = terrain.stack_tracks([terrain.parse_track("0:1,8:10")] * R, 2)
    worlds = {"track": trk, "joint_noise": np.zeros((R, eps.nu)), **worlds_extra}
    return eps.run(pb, worlds, n_steps), eps


def test_the_nominal_draw_is_the_nominal_world_exactly():
    base, _ = _episodes({})
    same, _ = _episodes({"rand": _draws({}, nbody=RABBIT.load_model().nbody)})
    for k in ("distance", "ret", "steps"):
        np.testing.assert_array_equal(base[k], same[k])


def test_a_randomised_world_changes_the_episode_and_the_batch_is_restored():
    nbody = RABBIT.load_model().nbody
    base, eps = _episodes({})
    hard, _ = _episodes({"rand": _draws("hard", nbody=nbody)})
    assert not np.allclose(base["distance"], hard["distance"])
    again, _ = _episodes({})  # a new batch of the same size: nominal model fields again
    np.testing.assert_array_equal(base["distance"], again["distance"])


def test_training_worlds_carry_draws_shared_by_a_directions_pair():
    cfg = ars.ARSConfig(n_directions=2, tracks_per_direction=2)
    pool = tracks.track_pool(tracks.TrackConfig())
    spec = randomize.load("moderate")
    keys = (jax.random.PRNGKey(1), jax.random.PRNGKey(2))
    w = sample.training_worlds(pool, (-1.0, 1.0), None, 4, keys, (3, 2), (spec, DT, 8))
    flat = ars.rollout_worlds(cfg, w)
    N, T = 2, 2
    for k, v in flat["rand"].items():
        v = np.asarray(v)
        np.testing.assert_array_equal(v[: N * T], v[N * T : 2 * N * T], err_msg=k)
    no = sample.training_worlds(pool, (-1.0, 1.0), None, 4, keys, (3, 2))
    np.testing.assert_array_equal(np.asarray(no["track"]["x"]), np.asarray(w["track"]["x"]))


def test_random_training_tracks_join_the_pool_from_the_training_seed():
    cfg = tracks.TrackConfig(random_tracks="random:12:0.5:2", random_count=10)
    pool = tracks.track_pool(cfg)
    base = tracks.track_pool(tracks.TrackConfig())
    assert pool["x"].shape[0] == base["x"].shape[0] + 10
    slopes = np.degrees(pool["slope"][-10:])
    assert np.all(np.abs(slopes) <= 12.0 + 1e-9) and np.any(np.abs(slopes) > 1.0)
    np.testing.assert_array_equal(tracks.track_pool(cfg)["z"], pool["z"])  # reproducible
    with pytest.raises(ValueError, match="random:"):
        tracks.TrackConfig(random_tracks="random:x:1:2")


def test_init_must_be_a_policy_of_the_same_robot():
    from lmpc_jax.train import TrainConfig

    with pytest.raises(ValueError, match="robot 'digit', not 'rabbit'"):
        TrainConfig(robot="rabbit", init="policies/digit_nominal.json").validate()


def test_the_detections_range_error_is_drawn_after_every_older_factor():
    """terrain_detect_offset_m: drawn in its range, and adding it to a spec changes no
    other factor's draw (numpy and jax), so worlds drawn before it existed stay the same."""
    spec = randomize.load("moderate")
    with_it = {**spec, "terrain_detect_offset_m": (-0.3, 0.3)}
    a, b = _draws(spec, n=40), _draws(with_it, n=40)
    assert np.all(a["detect_offset"] == 0.0)  # not in the spec: exact detections
    assert np.all(np.abs(b["detect_offset"]) <= 0.3) and np.std(b["detect_offset"]) > 0.05
    ja = randomize.sample_jax(spec, jax.random.PRNGKey(3), (40,), DT, 8)
    jb = randomize.sample_jax(with_it, jax.random.PRNGKey(3), (40,), DT, 8)
    assert np.all(np.abs(np.asarray(jb["detect_offset"])) <= 0.3)
    for k in a:
        if k != "detect_offset":
            np.testing.assert_array_equal(a[k], b[k], err_msg=k)
            np.testing.assert_array_equal(np.asarray(ja[k]), np.asarray(jb[k]), err_msg=k)
    with pytest.raises(randomize.RandomizeSpecError, match="terrain_detect_offset_m"):
        randomize.load({"terrain_detect_offset_m": [-2, 2]})


def test_both_backends_hand_the_detections_range_error_to_the_sensors(monkeypatch):
    """The episode's draw of terrain_detect_offset_m reaches sensors.read_sensors in MuJoCo
    C (per simulation) and MJX (the episode's own), and 0 without a randomised world."""
    from lmpc_jax.env import LmpcEnv

    digit = get_robot("digit")
    seen = []
    real = sensors.read_sensors

    def spy(*args, **kwargs):
        seen.append(np.asarray(args[5] if len(args) > 5 else kwargs.get("detect_offset", 0.0)))
        return real(*args, **kwargs)

    monkeypatch.setattr(sensors, "read_sensors", spy)
    nbody = digit.load_model().nbody
    spec = {"terrain_detect_offset_m": [-0.5, 0.5]}
    rand = _draws(spec, n=2, nbody=nbody)
    eps = Episodes(digit)
    p = policy.seed_params(digit)
    pb = {k: np.broadcast_to(v, (2,) + v.shape).copy() for k, v in p.items()}
    trk = terrain.stack_tracks([terrain.parse_track("0:2,stairs:3:0.04:0.3,0:5")] * 2, 8)
    worlds = {"track": trk, "joint_noise": np.zeros((2, eps.nu))}
    eps.run(pb, {**worlds, "rand": rand}, 2)
    assert len(seen) == 3 and all(np.array_equal(v, rand["detect_offset"]) for v in seen)
    seen.clear()
    eps.run(pb, worlds, 1)
    assert all(np.all(v == 0.0) for v in seen) and seen
    seen.clear()
    # MJX: the environment's sensing of a state (a stand-in for its physics data)
    env = LmpcEnv.create(digit)
    m = env.model
    d = types.SimpleNamespace(
        qpos=jnp.asarray(m.qpos0), qvel=jnp.zeros(m.nv), site_xpos=jnp.zeros((m.nsite, 3))
    )
    one = jax.tree_util.tree_map(lambda v: jnp.asarray(v[0]), rand)
    track0 = jax.tree_util.tree_map(lambda v: jnp.asarray(v[0]), trk)
    lines = {"contact": sensors.delay_line(jnp.ones(2), 0, jnp)}
    env._sense(d, {"track": track0, "rand": one, "lines": lines}, 0)
    assert float(seen[-1]) == pytest.approx(float(rand["detect_offset"][0]), abs=1e-6)
    env._sense(d, {"track": track0}, 0)
    assert float(seen[-1]) == 0.0


def test_encoder_bias_is_a_constant_per_joint_drawn_after_every_older_factor():
    """encoder_bias_deg: each joint its own constant error within the range, the same at
    every step (noise aside), added to the joint angles only; adding it to a spec changes
    no other factor's draw (numpy and jax), so the presets' worlds stay what they were."""
    spec = randomize.load("moderate")
    with_it = {**spec, "encoder_bias_deg": (-1.0, 1.0)}
    a, b = _draws(spec, n=40), _draws(with_it, n=40)
    assert np.all(a["encoder_bias"] == 0.0)
    bias = np.degrees(b["encoder_bias"])
    assert bias.shape == (40, randomize.MAX_ENCODERS)
    assert np.all(np.abs(bias) <= 1.0 + 1e-12) and np.std(bias[:, :4]) > 0.3
    assert np.std(bias[0, :4]) > 0.05  # the joints of one robot differ
    ja = randomize.sample_jax(spec, jax.random.PRNGKey(3), (40,), DT, 8)
    jb = randomize.sample_jax(with_it, jax.random.PRNGKey(3), (40,), DT, 8)
    assert np.all(np.abs(np.degrees(np.asarray(jb["encoder_bias"]))) <= 1.0 + 1e-5)
    for k in a:
        if k != "encoder_bias":
            np.testing.assert_array_equal(a[k], b[k], err_msg=k)
            np.testing.assert_array_equal(np.asarray(ja[k]), np.asarray(jb[k]), err_msg=k)
    # in the readings: q + the first nq biases, the IMU untouched, at every step alike
    s = {
        "pitch": np.full(3, 0.1),
        "pitch_rate": np.zeros(3),
        "q": np.full((3, 4), 0.1234),
        "contact": np.ones((3, 2), bool),
    }
    d = _draws({"encoder_bias_deg": [-2, 2]})
    for step in (0, 7):
        out = sensors.corrupt(s, d, step)
        np.testing.assert_allclose(out["q"], 0.1234 + d["encoder_bias"][:, :4], rtol=0, atol=1e-15)
        np.testing.assert_array_equal(out["pitch"], s["pitch"])
    with pytest.raises(randomize.RandomizeSpecError, match="encoder_bias_deg"):
        randomize.load({"encoder_bias_deg": [-20, 20]})


def test_contact_errors_flip_each_switch_at_the_drawn_rate_alike_in_numpy_and_jax():
    """contact_error_prob: at each control step each contact switch reads the opposite of
    the truth with the episode's drawn chance, on a noise stream of its own (the other
    readings unchanged), the same in numpy and jax; adding it to a spec changes no older
    factor's draw; 0 (nominal) flips nothing."""
    spec = randomize.load("moderate")
    with_it = {**spec, "contact_error_prob": (0.1, 0.1)}
    a, b = _draws(spec, n=40), _draws(with_it, n=40)
    assert np.all(a["contact_error"] == 0.0) and np.allclose(b["contact_error"], 0.1)
    for k in a:
        if k != "contact_error":
            np.testing.assert_array_equal(a[k], b[k], err_msg=k)
    ja = randomize.sample_jax(spec, jax.random.PRNGKey(3), (40,), DT, 8)
    jb = randomize.sample_jax(with_it, jax.random.PRNGKey(3), (40,), DT, 8)
    for k in ja:
        if k != "contact_error":
            np.testing.assert_array_equal(np.asarray(ja[k]), np.asarray(jb[k]), err_msg=k)
    n, steps = 40, 200
    truth = np.zeros((n, 2), bool)
    truth[:, 0] = True  # one foot down, one in the air
    s = {
        "pitch": np.zeros(n),
        "pitch_rate": np.zeros(n),
        "q": np.zeros((n, 4)),
        "contact": truth,
    }
    flips, clean = [], []
    for step in range(steps):
        line = sensors.delay_line(np.ones((n, 2)), 0, np)
        _, out = sensors.measure(s, b, step, line)
        flips.append(out["contact"] != truth)
        _, base = sensors.measure(s, a, step, line)
        clean.append(base["contact"] != truth)
        np.testing.assert_array_equal(out["q"], base["q"])
        if step % 50 == 0:  # jax reads the same
            jd = jax.tree_util.tree_map(jnp.asarray, b)
            js = jax.tree_util.tree_map(jnp.asarray, s)
            _, jout = sensors.measure(js, jd, step, jnp.asarray(line))
            np.testing.assert_array_equal(np.asarray(jout["contact"]), out["contact"])
    flips = np.array(flips)
    assert not np.any(clean)
    assert abs(flips.mean() - 0.1) < 0.01  # 16000 readings
    assert 0.05 < flips[:, :, 0].mean() < 0.15 and 0.05 < flips[:, :, 1].mean() < 0.15
    assert not np.all(flips[:, 0] == flips[:, 1])  # episodes differ
    with pytest.raises(randomize.RandomizeSpecError, match="contact_error_prob"):
        randomize.load({"contact_error_prob": [0.0, 0.9]})
