"""Bow-string geometry: string layout, hair contact, the bowing frame, IK-solved bowing."""

from __future__ import annotations

import numpy as np
import pytest

import violinist.sim  # noqa: F401
import mujoco

from violinist.sim.body import RIGHT_ARM_JOINTS, Violinist
from violinist.models.music import STRINGS
from violinist.sim.bow import (BOW_TARGET_WEIGHTS, CONTACT_TOLERANCE, BowError, bow_contact,
                               bow_targets, bowing_frame, hair_segment, segment_distance,
                               string_point, string_segments)
from violinist.sim.ik import solve_ik


@pytest.fixture(scope="module")
def violinist() -> Violinist:
    return Violinist()


def _data(violinist: Violinist, qpos: np.ndarray) -> mujoco.MjData:
    data = mujoco.MjData(violinist.model)
    data.qpos[:] = qpos
    mujoco.mj_kinematics(violinist.model, data)
    return data


def _bow(violinist: Violinist, strings, position: float, distance: float = 0.03
         ) -> tuple[np.ndarray, mujoco.MjData]:
    """Solve the right arm to put hair ``position`` on ``strings``; returns (qpos, data)."""
    model = violinist.model
    home = violinist.home_qpos()
    targets = bow_targets(model, _data(violinist, home), strings, position, distance)
    result = solve_ik(model, home, targets, RIGHT_ARM_JOINTS, weights=BOW_TARGET_WEIGHTS,
                      max_steps=300)
    return result.qpos, _data(violinist, result.qpos)


def test_segment_distance_hand_made_cases() -> None:
    o = np.zeros(3)
    # Two perpendicular segments 2 m apart crossing at their middles.
    d, s, t = segment_distance(np.array([-1.0, 0, 0]), np.array([1.0, 0, 0]),
                               np.array([0, -1.0, 2.0]), np.array([0, 1.0, 2.0]))
    assert (d, s, t) == pytest.approx((2.0, 0.5, 0.5))
    # Parallel segments, offset 0.5, overlapping: closest at the first one's start.
    d, s, _ = segment_distance(o, np.array([1.0, 0, 0]), np.array([0.5, 0.5, 0]),
                               np.array([2.0, 0.5, 0]))
    assert d == pytest.approx(0.5)
    # End point to end point.
    d, s, t = segment_distance(o, np.array([1.0, 0, 0]), np.array([2.0, 1.0, 0]),
                               np.array([3.0, 1.0, 0]))
    assert (d, s, t) == pytest.approx((np.sqrt(2.0), 1.0, 0.0))


def test_strings_have_violin_dimensions(violinist: Violinist) -> None:
    segments = string_segments(violinist.model, _data(violinist, violinist.home_qpos()))
    assert tuple(segments) == STRINGS
    for nut, bridge in segments.values():
        assert np.linalg.norm(nut - bridge) == pytest.approx(0.328, abs=0.001)
    bridges = np.array([segments[s][1] for s in STRINGS])
    nuts = np.array([segments[s][0] for s in STRINGS])
    np.testing.assert_allclose(np.linalg.norm(np.diff(bridges, axis=0), axis=1), 0.0115,
                               atol=0.0012)
    np.testing.assert_allclose(np.linalg.norm(np.diff(nuts, axis=0), axis=1), 0.0055,
                               atol=0.0002)
    # The arched bridge: the middle strings stand higher above the top than the outer ones.
    model, data = violinist.model, _data(violinist, violinist.home_qpos())
    top = data.xmat[model.body("violin").id].reshape(3, 3)[:, 2]
    height = (bridges - data.xpos[model.body("violin").id]) @ top
    assert height[1] > height[0] + 0.003 and height[2] > height[3] + 0.003
    assert height.max() == pytest.approx(0.033, abs=0.001)


def test_bowing_frame_is_perpendicular_and_tilted_to_the_arc(violinist: Violinist) -> None:
    model, data = violinist.model, _data(violinist, violinist.home_qpos())
    segments = string_segments(model, data)
    tilts = []
    for s in STRINGS:
        point, direction, normal = bowing_frame(model, data, (s,))
        nut, bridge = segments[s]
        along = (nut - bridge) / np.linalg.norm(nut - bridge)
        assert np.linalg.norm(direction) == pytest.approx(1.0)
        assert np.linalg.norm(normal) == pytest.approx(1.0)
        assert abs(direction @ normal) < 1e-9
        assert abs(direction @ along) < 0.02      # across the string
        # The point sits on the string 30 mm from the bridge, lifted by the two radii.
        foot = bridge + 0.03 * along
        lift = model.geom(f"string_{s}").size[0] + model.geom("bow_hair").size[2]
        np.testing.assert_allclose(point, foot + lift * normal, atol=1e-9)
        # Frog -> tip points from the E side toward the G side.
        assert direction @ (segments["G"][1] - segments["E"][1]) > 0
        tilts.append(direction)
    # The bow plane rotates monotonically from string to string, by 15-25 degrees each.
    angles = [np.degrees(np.arccos(np.clip(a @ b, -1, 1))) for a, b in zip(tilts, tilts[1:])]
    assert all(15.0 < a < 25.0 for a in angles), angles


def test_double_stop_frame_lies_on_the_chord(violinist: Violinist) -> None:
    model, data = violinist.model, _data(violinist, violinist.home_qpos())
    point, direction, normal = bowing_frame(model, data, ("D", "A"))
    segments = string_segments(model, data)
    feet = []
    for s in ("D", "A"):
        nut, bridge = segments[s]
        feet.append(bridge + 0.03 * (nut - bridge) / np.linalg.norm(nut - bridge))
    chord = feet[0] - feet[1]
    chord_across = chord - (chord @ normal) * normal
    assert abs(direction @ chord_across / np.linalg.norm(chord_across)) > 0.999
    assert bowing_frame(model, data, ("A", "D"))[0] == pytest.approx(point)


@pytest.mark.parametrize("strings", [("G",), ("D",), ("A",), ("E",),
                                     ("G", "D"), ("D", "A"), ("A", "E")])
def test_ik_on_the_bowing_frame_touches_exactly_those_strings(
        violinist: Violinist, strings: tuple[str, ...]) -> None:
    _, data = _bow(violinist, strings, 0.4)
    contact = bow_contact(violinist.model, data)
    assert set(contact.strings) == set(strings)
    assert contact.nearest in strings
    assert contact.position == pytest.approx(0.4, abs=0.01)
    assert contact.bridge_distance == pytest.approx(0.03, abs=0.002)
    assert 85.0 < contact.angle <= 90.0
    for s in STRINGS:
        if s not in strings:
            assert contact.distances[s] > CONTACT_TOLERANCE


def test_known_pose_touching_the_g_string(violinist: Violinist) -> None:
    qpos, data = _bow(violinist, "G", 0.7, distance=0.04)
    contact = bow_contact(violinist.model, data)
    assert contact.strings == ("G",)
    assert contact.position == pytest.approx(0.7, abs=0.005)
    assert contact.bridge_distance == pytest.approx(0.04, abs=0.001)
    # With the shoulder flexed 0.1 rad more, the hair is off every string.
    model = violinist.model
    frog, tip = hair_segment(model, data)
    lifted = contact.distances["G"]
    q = qpos.copy()
    q[violinist.qpos_address("r_shoulder_flex")] += 0.1
    off = bow_contact(model, _data(violinist, q))
    assert off.strings == () and not off.touching
    assert off.distances["G"] > lifted + 0.005
    assert np.linalg.norm(tip - frog) == pytest.approx(0.65, abs=1e-6)


def test_home_pose_bows_the_a_string_at_mid_hair(violinist: Violinist) -> None:
    contact = bow_contact(violinist.model, _data(violinist, violinist.home_qpos()))
    assert contact.strings == ("A",)
    assert contact.position == pytest.approx(0.5, abs=0.01)


def test_string_point_runs_from_nut_to_bridge(violinist: Violinist) -> None:
    model, data = violinist.model, _data(violinist, violinist.home_qpos())
    nut, bridge = string_segments(model, data)["D"]
    np.testing.assert_allclose(string_point(model, data, "D", 0.0), nut)
    np.testing.assert_allclose(string_point(model, data, "D", 1.0), bridge)
    # An octave (half the string) stops at its middle.
    np.testing.assert_allclose(string_point(model, data, "D", 0.5), 0.5 * (nut + bridge))


def test_bad_requests_raise(violinist: Violinist) -> None:
    model, data = violinist.model, _data(violinist, violinist.home_qpos())
    for strings in [(), ("X",), ("G", "A"), ("G", "D", "A")]:
        with pytest.raises(BowError):
            bowing_frame(model, data, strings)
    with pytest.raises(BowError):
        bowing_frame(model, data, "A", bridge_distance=0.0)
    with pytest.raises(BowError):
        bow_targets(model, data, "A", 1.2)
    with pytest.raises(BowError):
        string_point(model, data, "A", -0.1)
