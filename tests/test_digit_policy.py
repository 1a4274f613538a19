"""The shipped Digit policy (policies/digit_nominal.json) meets the issue's torso and push
requirements: a regression guard for controller, contact-model and recipe changes."""

from pathlib import Path

import pytest

from lmpc_jax import evaluate, policy_file, terrain
from lmpc_jax.deploy import Runner
from lmpc_jax.experiments.digit_slopes import walk
from lmpc_jax.robots import get_robot
from lmpc_jax.world.pushes import Push

ROBOT = get_robot("digit")
POLICY = Path(__file__).resolve().parents[1] / "policies" / "digit_nominal.json"
#: the issue's pushes: world-frame forces on the torso at t = 1.5 s for 0.2 s (N)
PUSHES = [Push(1.5, fx, fy, 0.2) for fx, fy in ((-120, 0), (100, 0), (0, 40), (0, -40))]


@pytest.fixture(scope="module")
def params():
    return policy_file.load_policy(POLICY).params


@pytest.mark.parametrize("track", ["0:1,15:6,0:5", "0:1,-15:6,0:5"])
def test_torso_within_3_deg_on_15_deg(params, track):
    w = walk(ROBOT, params, track, 20.0, "mujoco")
    assert not w["fell"]
    assert w["distance_m"] > 3.0
    assert w["max_abs_y_m"] < 0.5
    assert w["max_abs_roll_deg_after_1s"] < 3.0
    assert w["max_abs_pitch_deg_after_1s"] < 3.0


@pytest.mark.slow  # 26-31 s of Digit walks (the default suite's budget)
def test_walks_at_a_useful_pace(params):
    """Issue 14: walking pace (the mean speed from x = 1 m, past the start, to the end of
    the stretch, from the C runtime's trace) at least 0.5 m/s on flat ground (to x = 6 m)
    and 0.35 m/s over 15 deg slopes (over the slope itself)."""
    import numpy as np

    for slope in (0.0, 15.0, -15.0):
        track = "0:30" if slope == 0.0 else f"0:1,{slope:g}:6,0:5"
        r = Runner(ROBOT, params).run(track, 20.0, record=True)
        assert not r.fell
        x, t = np.asarray(r.trace["x"]), np.asarray(r.trace["t"])
        end = 1.0 + (5.0 if slope == 0.0 else 6.0 * np.cos(np.radians(slope)))
        i0, i1 = np.argmax(x >= 1.0), np.argmax(x >= end)
        assert i1 > i0, f"did not get past the {slope:g} deg slope in 20 s"
        assert (x[i1] - x[i0]) / (t[i1] - t[i0]) > (0.5 if slope == 0.0 else 0.35)


@pytest.mark.slow  # three 20 s walks (about 25 s): .ci/run runs it
def test_the_robust_digit_slopes_walks_at_a_useful_pace_with_its_torso_within_3_deg():
    """Issue 14's pace and torso figures with the shipped robust policy
    (policies/digit_slopes.json, its own controller constants, in-sample tracks): at
    least 0.5 m/s on flat ground and 0.35 m/s up and down 15 deg (as
    test_walks_at_a_useful_pace measures it), the torso within +-3 deg of pitch and
    roll after the first second; its uneven-ground placement is off on these smooth
    stretches (the sensor reads 0 there)."""
    import numpy as np

    from lmpc_jax.policy_file import load_policy, robot_of, shipped_policies

    pol = load_policy(shipped_policies()["digit_slopes"])
    robot = robot_of(pol)
    assert robot.controller.uneven_placement > 0.0 and robot.uneven_window > 0.0
    for slope in (0.0, 15.0, -15.0):
        track = "0:30" if slope == 0.0 else f"0:1,{slope:g}:6,0:5"
        r = Runner(robot, pol.params).run(track, 20.0, record=True)
        assert not r.fell, track
        x, t = np.asarray(r.trace["x"]), np.asarray(r.trace["t"])
        end = 1.0 + (5.0 if slope == 0.0 else 6.0 * np.cos(np.radians(slope)))
        i0, i1 = np.argmax(x >= 1.0), np.argmax(x >= end)
        assert i1 > i0, f"did not get past the {slope:g} deg slope in 20 s"
        assert (x[i1] - x[i0]) / (t[i1] - t[i0]) > (0.5 if slope == 0.0 else 0.35), track
        after = t > 1.0
        for key in ("pitch", "roll"):
            peak = np.degrees(np.abs(np.asarray(r.trace[key])[after])).max()
            assert peak < 3.0, (track, key, peak)


@pytest.mark.slow  # compiles Digit's MJX episode (about 30 s quiet): .ci/run runs it
def test_recovers_the_issues_pushes_in_both_backends(params):
    runner = Runner(ROBOT, params)
    for p in PUSHES:
        r = runner.run("0:1", 5.0, pushes=(p,))
        assert not r.fell, f"C runtime fell after {p}"
    track = terrain.parse_track("0:1")
    out = evaluate.evaluate_mjx_batch(
        ROBOT, params, [track] * len(PUSHES), 5.0, [(p,) for p in PUSHES]
    )
    for p, o in zip(PUSHES, out, strict=True):
        assert not o["fell"], f"MJX fell after {p}"
        assert o["time_s"] == pytest.approx(5.0)


def test_digit_slopes_incline_lead_climbs_20_deg_and_changes_nothing_below_16_deg():
    """policies/digit_slopes.json (in-sample): its incline lead (controller incline_lead
    beyond incline_from = 16 deg of perceived support pitch) climbs a long +20 deg incline
    where the same policy without it (its sixth revision) falls within 10 s; on 15 deg
    the two walks are the same to the bit."""
    import dataclasses
    import math

    import numpy as np

    from lmpc_jax.policy_file import load_policy, robot_of, shipped_policies

    pol = load_policy(shipped_policies()["digit_slopes"])
    robot = robot_of(pol)
    assert robot.controller.incline_lead > 0.0
    assert robot.controller.incline_from == pytest.approx(math.radians(16.0))
    off = dataclasses.replace(
        robot, controller=dataclasses.replace(robot.controller, incline_lead=0.0)
    )
    w_lead = walk(robot, pol.params, "0:1,20:20", 12.0, "mujoco")
    w_off = walk(off, pol.params, "0:1,20:20", 12.0, "mujoco")
    assert w_off["fell"] and w_off["time_s"] < 10.0
    assert not w_lead["fell"] and w_lead["distance_m"] > 2.5
    a = Runner(robot, pol.params).run("0:1,15:6", 6.0, record=True)
    b = Runner(off, pol.params).run("0:1,15:6", 6.0, record=True)
    np.testing.assert_array_equal(np.asarray(a.trace["x"]), np.asarray(b.trace["x"]))


@pytest.mark.slow  # 26-31 s of Digit walks (the default suite's budget)
def test_digit_slopes_climbs_4_cm_stairs_on_the_real_geometry(monkeypatch):
    """policies/digit_slopes.json on 10 steps of 4 cm x 30 cm, every body colliding with
    the track's real pieces (held-out seeds): four walks climb past the stairs' end (4 m)
    and four walk down them. With the old reading of the plane under a sole across a
    riser (the chord from the lower tread to the edge, `terrain.support_plane`) most of
    the same walks up fall on the stairs (3 of the 4 since the tenth revision's faster
    gait; both of 2 before it)."""
    from lmpc_jax import stats
    from lmpc_jax.policy_file import load_policy, robot_of, shipped_policies

    pol = load_policy(shipped_policies()["digit_slopes"])
    robot = robot_of(pol)
    assert robot.controller.stair_placement > 0.0 and robot.stair_window > 0.0

    def run(spec):
        track = terrain.parse_track(spec)
        return stats.run_episodes(
            robot, pol.params, 4, 9001, 16.0, track=track, terrain_mode="geometry"
        )

    for spec in ("0:1,stairs:10:0.04:0.3,0:3", "0:1,stairs:10:-0.04:0.3,0:3"):
        r = run(spec)
        assert not r["fell"].any(), spec
        assert (r["distance_m"] > 4.3).all(), (spec, r["distance_m"])
    monkeypatch.setattr(
        terrain, "tread_pitch", lambda bp, x, h=0.0: terrain.support_plane(bp, x, h)[2]
    )
    old = run("0:1,stairs:10:0.04:0.3,0:3")
    fell = old["fell"] & (old["distance_m"] < 3.0)
    assert fell.sum() >= 3, (old["fell"], old["distance_m"])


def test_digit_slopes_started_on_a_slope_does_not_read_it_as_sensor_bias():
    """policies/digit_slopes.json (in-sample): its level-start calibrations take a start
    on ground sloped beyond slope_start (6 deg; a slope no two sensor biases of at most
    4 deg make) as a slope, not as IMU and terrain-sensor bias. Without slope_start,
    started on an 8 deg incline it stalled (1.8 m in 20 s) and on an 8 deg cross-slope it
    fell at 3.5 s; a level start is the same walk to the bit."""
    import dataclasses

    import numpy as np

    from lmpc_jax.policy_file import load_policy, robot_of, shipped_policies

    pol = load_policy(shipped_policies()["digit_slopes"])
    robot = robot_of(pol)
    assert robot.controller.slope_start == pytest.approx(np.radians(6.0))
    off = dataclasses.replace(
        robot, controller=dataclasses.replace(robot.controller, slope_start=0.0)
    )
    on_runner, off_runner = Runner(robot, pol.params), Runner(off, pol.params)
    up = terrain.parse_track("8:20").starting_at(5.0)
    cross = terrain.parse_track("0:20:8").starting_at(5.0)
    a, b = on_runner.run(up, 6.0), off_runner.run(up, 6.0)
    assert not a.fell and a.distance_m > 1.5
    assert not b.fell and b.distance_m < 0.8  # stalled: the incline read as bias
    a, b = on_runner.run(cross, 6.0), off_runner.run(cross, 6.0)
    assert not a.fell and a.distance_m > 1.5
    assert b.fell
    a = on_runner.run("0:1,10:5", 4.0, record=True)
    b = off_runner.run("0:1,10:5", 4.0, record=True)
    np.testing.assert_array_equal(np.asarray(a.trace["x"]), np.asarray(b.trace["x"]))
