import dataclasses
import json
import os

import numpy as np
import pytest

from lmpc_jax import policy
from lmpc_jax.policy_file import (
    FORMAT_VERSION,
    PolicyFileError,
    load_policy,
    resolve_policy_path,
    robot_of,
    save_policy,
    shipped_policies,
)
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


# ---- shipped policies by name (package data) ------------------------------------------


def test_shipped_policies_are_the_package_data():
    import lmpc_jax.policies

    shipped = shipped_policies()
    folder = os.path.dirname(lmpc_jax.policies.__file__)
    assert {"rabbit_slopes", "digit_slopes", "rabbit_nominal", "digit_nominal"} <= set(shipped)
    for name, path in shipped.items():
        assert os.path.dirname(path) == folder and os.path.basename(path) == f"{name}.json"


def test_a_shipped_policy_loads_by_name_outside_the_source_tree(tmp_path, monkeypatch):
    shipped = load_policy(shipped_policies()["digit_slopes"])
    monkeypatch.chdir(tmp_path)  # no policies/ folder here
    for spelling in ("digit_slopes", "digit_slopes.json", "policies/digit_slopes.json"):
        pol = load_policy(spelling)
        assert pol.name == shipped.name and pol.robot == "digit"
        for k in shipped.params:
            np.testing.assert_array_equal(pol.params[k], shipped.params[k])
        assert robot_of(pol).controller == robot_of(shipped).controller


def test_a_file_that_exists_wins_over_the_shipped_name(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    p = policy.seed_params(ROBOT)
    save_policy(tmp_path / "rabbit_slopes.json", ROBOT, p, name="mine")
    assert resolve_policy_path("rabbit_slopes.json") == "rabbit_slopes.json"
    assert load_policy("rabbit_slopes.json").name == "mine"
    assert load_policy("rabbit_slopes").name == "rabbit_slopes"  # no file of that name here
    assert resolve_policy_path("elsewhere/rabbit_slopes.json") == "elsewhere/rabbit_slopes.json"


def test_an_unknown_name_lists_the_shipped_ones(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(PolicyFileError, match="does not exist") as e:
        load_policy("rabbit_slope")
    assert "rabbit_slopes" in str(e.value) and "\n" not in str(e.value)


# ---- the controller section (format version 2) ----------------------------------------


def _swept(robot, **constants):
    return dataclasses.replace(robot, controller=dataclasses.replace(robot.controller, **constants))


@pytest.mark.parametrize("robot_name", ["rabbit", "digit"])
def test_controller_round_trips(tmp_path, robot_name):
    robot = get_robot(robot_name)
    name = {"rabbit": "slope_follow", "digit": "stance_servo"}[robot_name]
    swept = _swept(robot, **{name: 0.123456789})
    path, _ = save_policy(tmp_path / "p.json", swept, policy.seed_params(swept), name="p")
    doc = json.loads(open(path).read())
    assert doc["format_version"] == 2
    assert doc["controller"] == swept.controller.constants()
    pol = load_policy(path)
    assert pol.controller == swept.controller
    assert getattr(pol.controller, name) == 0.123456789
    r = robot_of(pol)
    assert r.controller == swept.controller and r is not robot
    assert pol.robot_spec().controller == swept.controller
    # everything else is the registered description
    assert r.name == robot.name and r.joint_names == robot.joint_names
    # a file with the description's own constants gives the registered description itself
    path2, _ = save_policy(tmp_path / "q.json", robot, policy.seed_params(robot), name="q")
    assert robot_of(load_policy(path2)) is robot


def test_version_1_file_loads_with_the_default_controller(saved):
    p, path, _ = saved

    def to_v1(d):
        d.update(format_version=1)
        d.pop("controller")

    _mutate(path, to_v1)
    pol = load_policy(path)
    assert pol.controller == ROBOT.controller
    assert robot_of(pol) is ROBOT
    for k in p:
        np.testing.assert_array_equal(pol.params[k], p[k])


@pytest.mark.parametrize(
    "mutation, message",
    [
        (lambda d: d["controller"].update(stance_servo=0.5), r"\['stance_servo'\] are unknown"),
        (lambda d: d["controller"].update(slope_follow="0.5"), "'slope_follow' must be a finite"),
        (lambda d: d["controller"].update(slope_follow=True), "'slope_follow' must be a finite"),
        (lambda d: d["controller"].update(slope_follow=None), "'slope_follow' must be a finite"),
        (lambda d: d["controller"].update(slope_follow=[0.5]), "'slope_follow' must be a finite"),
        (lambda d: d["controller"].update(level_fraction=float("nan")), "must be a finite"),
        (lambda d: d["controller"].update(level_fraction=float("inf")), "must be a finite"),
        (lambda d: d.update(controller=[0.9, 0.5]), "'controller' must be an object"),
        (lambda d: d.pop("controller"), "'controller' must be an object"),
        (lambda d: d.update(format_version=1), "needs format_version 2"),
        (
            lambda d: d["controller"].update(pitch_bias_gain=-0.01),
            r"pitch_bias_gain=-0.01 is out of range: in \[0, 1\]",
        ),
        (lambda d: d["controller"].update(level_start=0.5), "level_start=0.5 is out of range"),
        (lambda d: d["controller"].update(level_weight=1.5), "level_weight=1.5 is out of range"),
        (lambda d: d["controller"].update(speed_filter=1.5), "speed_filter=1.5 is out of range"),
        (lambda d: d["controller"].update(max_pitch_bias=1.0), "max_pitch_bias=1.0 is out of"),
        (
            lambda d: d["controller"].update(swing_lift=0.5),
            r"swing_lift=0.5 is out of range: in \[-0.05, 0.1\] m",
        ),
        (
            lambda d: d["controller"].update(handover_update=0.5),
            r"handover_update=0.5 is out of range: 0 \(off\) or 1 \(on\)",
        ),
        (
            lambda d: d["controller"].update(support_filter=0.0),
            r"support_filter=0.0 is out of range: in \[0.01, 1\]",
        ),
        (
            lambda d: d["controller"].update(level_fraction=-50.0),
            r"level_fraction=-50.0 is out of range: in \[0, 1\]",
        ),
        (
            lambda d: d["controller"].update(speed_reference=1e30),
            r"speed_reference=1e\+30 is out of range: in \[-5, 5\] m/s",
        ),
        (lambda d: d["controller"].update(landing_check=0.5), "landing_check=0.5 is out of"),
        (lambda d: d["controller"].update(imu_filter=1.0), "imu_filter=1.0 is out of range"),
    ],
)
def test_bad_controller_sections_are_refused(saved, mutation, message):
    _, path, _ = saved
    _mutate(path, mutation)
    with pytest.raises(PolicyFileError, match=message) as e:
        load_policy(path)
    assert "\n" not in str(e.value)


@pytest.mark.parametrize(
    "constants, message",
    [
        ({"level_start": 2.0}, r"level_start=2.0 is out of range: 0 \(off\) or 1 \(on\)"),
        ({"stand_time": -1.0}, r"stand_time=-1.0 is out of range: in \[0, 10\] s"),
        ({"max_imu_bias": 1.0}, "max_imu_bias=1.0 is out of range"),
        ({"swing_lift": -0.05}, r"swing_lift=-0.05 is out of range: in \[-0.04, 0.1\] m"),
        ({"roll_shear": 1.5}, r"roll_shear=1.5 is out of range: in \[0, 1\]"),
        ({"roll_lift": -0.1}, r"roll_lift=-0.1 is out of range: in \[0, 0.3\] m/rad"),
        ({"incline_lead": -0.1}, r"incline_lead=-0.1 is out of range: in \[0, 0.5\] m/rad"),
        ({"incline_from": 1.0}, r"incline_from=1.0 is out of range: in \[0, 0.61\] rad"),
        ({"stair_placement": 0.5}, r"stair_placement=0.5 is out of range: in \[0, 0.3\] s"),
        ({"terrain_level_start": 0.5}, r"terrain_level_start=0.5 is out of range: 0 \(off\)"),
    ],
)
def test_digit_calibration_constants_out_of_range_are_refused(tmp_path, constants, message):
    src = os.path.join(os.path.dirname(__file__), "..", "policies", "digit_slopes.json")
    with open(src) as f:
        d = json.load(f)
    d["controller"].update(constants)
    path = str(tmp_path / "bad.json")
    with open(path, "w") as f:
        json.dump(d, f)
    with pytest.raises(PolicyFileError, match=message) as e:
        load_policy(path)
    assert "\n" not in str(e.value)


def test_missing_controller_constants_take_the_defaults(saved):
    _, path, _ = saved
    _mutate(path, lambda d: d["controller"].pop("slope_follow"))
    assert load_policy(path).controller == ROBOT.controller
    _mutate(path, lambda d: d["controller"].update(level_fraction=1))  # an int is a number
    c = load_policy(path).controller
    assert c.level_fraction == 1.0 and isinstance(c.level_fraction, float)


def test_shipped_policies_load_with_their_recorded_constants():
    import glob
    import os

    files = sorted(glob.glob(os.path.join(os.path.dirname(__file__), "..", "policies", "*.json")))
    assert len(files) >= 7
    #: shipped before Digit's controller changed (issue 14: estimator, faster gait): they
    #: record the constants they were made with, and load with those; rabbit_slopes
    #: turns Rabbit's IMU calibration on (its own constants)
    own_constants = {
        "digit_slopes_v1",
        "digit_randomised_v1",
        "digit_backward",
        "digit_in_place",
        "rabbit_slopes",
        "digit_slopes",
    }
    for path in files:
        pol = load_policy(path)
        name = os.path.basename(path)[: -len(".json")]
        with open(path) as f:
            recorded = json.load(f)["controller"]
        for key, value in recorded.items():  # every recorded constant is the one used
            assert getattr(robot_of(pol).controller, key) == value, (path, key)
        if name in own_constants:
            assert robot_of(pol) is not get_robot(pol.robot), path
        else:  # the current recipes' policies are the description itself
            assert robot_of(pol) is get_robot(pol.robot), path


# ---- issue 16: validation gaps, bounded reads, names that are not paths ------------------


@pytest.mark.parametrize(
    "mutation, message",
    [
        (lambda d: d["policy"].update(M=[["1", "0", "0"]] * 3), "numbers only"),
        (lambda d: d["policy"].update(M=[[True, False, False]] * 3), "numbers only"),
        (lambda d: d["policy"].update(M=[[None, 0.0, 0.0]] * 3), "numbers only"),
        (lambda d: d["policy"].update(M="123"), "shape"),
        (lambda d: d["observation"].update(mean=["0", "0", "0"]), "numbers only"),
        (lambda d: d.update(format_version=True), "format_version"),
        (lambda d: d.update(format_version=2.0000001), "format_version"),
        (lambda d: d["policy"]["M"][0].__setitem__(0, 1e300), "float32"),
        (lambda d: d["action"].update(low=[-1e39, -1.0, -1.0]), "float32"),
        (lambda d: d.update(action=[]), "'action' is list"),
        (lambda d: d.update(policy="M"), "'policy' is str"),
        (lambda d: d["observation"].update(names=3), "observation names"),
        (lambda d: d.update(gait=[1, 2]), "'gait' must be an object"),
        (lambda d: d["gait"].update(frequency_hz=True), "gait"),
        (lambda d: d.update(robot=["rabbit"]), "robot"),
        (lambda d: d.update(robot={"a": 1}), "robot"),
        (lambda d: d.update(name=["x"]), "'name' must be a string"),
        (lambda d: d.update(meta=[1]), "'meta' must be an object"),
    ],
)
def test_wrongly_typed_fields_are_refused_in_one_line(saved, mutation, message):
    _, path, _ = saved
    _mutate(path, mutation)
    with pytest.raises(PolicyFileError, match=message) as e:
        load_policy(path)
    assert "\n" not in str(e.value)


def test_deeply_nested_and_huge_and_non_regular_files_are_refused(tmp_path):
    import os

    deep = tmp_path / "deep.json"
    deep.write_text("[" * 100_000 + "]" * 100_000)
    with pytest.raises(PolicyFileError, match="nested too deeply"):
        load_policy(deep)
    big = tmp_path / "big.json"
    with open(big, "wb") as f:
        f.truncate(17 * 2**20)  # sparse: 17 MB of zeros
    with pytest.raises(PolicyFileError, match="more than the"):
        load_policy(big)
    zero = tmp_path / "zero.json"
    os.symlink("/dev/zero", zero)
    with pytest.raises(PolicyFileError, match="not a regular file"):
        load_policy(zero)
    (tmp_path / "d.json").mkdir()
    with pytest.raises(PolicyFileError, match="is a folder"):
        load_policy(tmp_path / "d.json")
    huge_int = tmp_path / "int.json"
    huge_int.write_text('{"format": "lmpc-policy", "format_version": ' + "9" * 5000 + "}")
    with pytest.raises(PolicyFileError):
        load_policy(huge_int)


def test_interrupted_save_leaves_no_temporary_file(tmp_path, monkeypatch):
    import os

    p = policy.seed_params(ROBOT)
    real = os.replace

    def interrupted(src, dst):
        if str(dst).endswith(".json"):
            raise KeyboardInterrupt
        return real(src, dst)

    monkeypatch.setattr(os, "replace", interrupted)
    with pytest.raises(KeyboardInterrupt):
        save_policy(tmp_path / "x.json", ROBOT, p)
    monkeypatch.setattr(os, "replace", real)
    assert not [f for f in os.listdir(tmp_path) if f.endswith(".tmp")], os.listdir(tmp_path)
    assert not (tmp_path / "x.json").exists()


@pytest.mark.parametrize(
    "name, expected",
    [("../../evil", "evil"), ("/etc/evil", "etc_evil"), ("..", "policy"), ("a b/c", "a_b_c")],
)
def test_safe_name_keeps_files_in_their_folder(name, expected):
    from lmpc_jax.policy_file import safe_name

    assert safe_name(name) == expected


@pytest.mark.parametrize("name", ["rabbit", "digit"])
def test_every_controller_constant_has_a_range(name):
    """Each of a controller's constants is range-checked (a policy file's controller
    section is refused with one line naming it): 1e30, -1e30 and NaN are refused for
    every one (a Digit velocity_filter of 1e30 once ran, and its walk went NaN)."""
    import dataclasses

    from lmpc_jax.robots import get_robot

    ctrl = get_robot(name).controller
    ctrl.check()
    for f in dataclasses.fields(ctrl):
        for bad in (1e30, -1e30, float("nan")):
            with pytest.raises(ValueError, match=f"controller constant {f.name}=") as e:
                dataclasses.replace(ctrl, **{f.name: bad}).check()
            assert "\n" not in str(e.value)
