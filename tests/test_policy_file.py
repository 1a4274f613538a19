import json

import numpy as np
import pytest

from lmpc_jax import policy
from lmpc_jax.policy_file import FORMAT_VERSION, PolicyFileError, load_policy, save_policy
from lmpc_jax.robots import get_robot

ROBOT = get_robot("rabbit")


@pytest.fixture
def saved(tmp_path):
    p = policy.seed_params(ROBOT)
    p["M"] = p["M"] + np.arange(9).reshape(3, 3) * 0.01
    path, npz = save_policy(tmp_path / "pol.json", ROBOT, p, name="pol", meta={"it": 3})
    return p, path, npz


def test_round_trip(saved):
    p, path, npz = saved
    pol = load_policy(path)
    assert pol.robot == "rabbit" and pol.name == "pol" and pol.meta["it"] == 3
    for k in p:
        np.testing.assert_array_equal(pol.params[k], p[k])
    arrays = np.load(npz, allow_pickle=False)
    for k in p:
        np.testing.assert_array_equal(arrays[k], p[k])
    doc = json.loads(open(path).read())
    assert doc["observation"]["names"] == list(ROBOT.obs_names)
    assert doc["action"]["units"] == list(ROBOT.act_units)
    assert doc["format_version"] == FORMAT_VERSION
    np.testing.assert_allclose(doc["policy"]["physical_gains"], policy.physical_gains(p))
    # the loaded policy acts as the original
    obs = np.array([0.05, -0.3, 0.1])
    np.testing.assert_array_equal(policy.act(pol.params, obs), policy.act(p, obs))


def _mutate(path, fn):
    doc = json.loads(open(path).read())
    fn(doc)
    open(path, "w").write(json.dumps(doc))


@pytest.mark.parametrize(
    "mutation, message",
    [
        (lambda d: d.update(format_version=99), "format_version"),
        (lambda d: d.update(robot="cassie"), "robot"),
        (lambda d: d["policy"].update(M=[[1.0, 2.0], [3.0, 4.0]]), "shape"),
        (lambda d: d["observation"].update(std=[1.0, 0.0, 1.0]), "std"),
        (lambda d: d["policy"]["M"][0].__setitem__(0, float("nan")), "non-finite"),
        (lambda d: d.pop("action"), "action"),
        (lambda d: d["gait"].update(frequency_hz=9.0), "gait"),
    ],
)
def test_invalid_files_are_refused(saved, mutation, message):
    _, path, _ = saved
    _mutate(path, mutation)
    with pytest.raises(PolicyFileError, match=message):
        load_policy(path)


def test_missing_and_garbage_files(tmp_path):
    with pytest.raises(PolicyFileError, match="does not exist"):
        load_policy(tmp_path / "nope.json")
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(PolicyFileError, match="not valid JSON"):
        load_policy(bad)
