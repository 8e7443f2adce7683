"""Kinematic checks on hand-made motions: limits, bone lengths, contact, penetration."""

from __future__ import annotations

import numpy as np
import pytest

import violinist.sim  # noqa: F401
import mujoco

from violinist.sim.body import RIGHT_ARM_JOINTS, Violinist, is_digit_geom
from violinist.models.music import STRINGS
from violinist.sim.bow import BOW_TARGET_WEIGHTS, bow_targets
from violinist.sim.checks import (ChecksError, bow_reach, digit_penetration, kinematic_report,
                                  passes, penetration_pairs)
from violinist.sim.ik import solve_ik


@pytest.fixture(scope="module")
def violinist() -> Violinist:
    return Violinist()


def _still(violinist: Violinist, frames: int) -> np.ndarray:
    return np.tile(violinist.home_qpos(), (frames, 1))


def test_home_pose_held_still_passes(violinist: Violinist) -> None:
    report = kinematic_report(violinist.model, _still(violinist, 5), string=np.array(["A"] * 5))
    assert report["frames"] == 5
    assert report["limit_violations"] == 0 and report["worst_limit_joint"] is None
    assert report["max_bone_length_std"] < 1e-12
    assert report["contact_ratio"] == 1.0 and report["clean_contact_ratio"] == 1.0
    assert report["penetration_frames"] == 0 and report["penetrating_pairs"] == []
    assert passes(report)


def test_a_rigid_body_moving_within_its_ranges_keeps_its_bones(violinist: Violinist) -> None:
    rng = np.random.default_rng(0)
    lo, hi = violinist.model.jnt_range.T
    qpos = rng.uniform(lo, hi, size=(40, violinist.model.nq))
    report = kinematic_report(violinist.model, qpos)
    assert report["limit_violations"] == 0
    assert report["max_bone_length_std"] < 1e-6
    assert set(report["bone_length_std"]) >= {"thorax-right_shoulder", "right_elbow-right_wrist"}
    assert report["contact_ratio"] is None and report["sounding_frames"] == 0


def test_a_joint_pushed_past_its_range_is_a_violation(violinist: Violinist) -> None:
    qpos = _still(violinist, 4)
    elbow = violinist.qpos_address("r_elbow_flex")
    hi = violinist.joint_range("r_elbow_flex")[1]
    qpos[1, elbow] = hi + np.radians(5.0)        # counted: 5 degrees over
    qpos[2, elbow] = hi + np.radians(0.5)        # within the 1 degree tolerance
    wrist = violinist.qpos_address("l_wrist_dev")
    qpos[3, wrist] = violinist.joint_range("l_wrist_dev")[0] - np.radians(2.0)
    report = kinematic_report(violinist.model, qpos)
    assert report["limit_violations"] == 2
    assert report["worst_limit_excess_deg"] == pytest.approx(5.0, abs=1e-6)
    assert report["worst_limit_joint"] == "r_elbow_flex"
    assert not passes(report)


def test_contact_ratio_counts_sounding_frames_on_their_strings(violinist: Violinist) -> None:
    qpos = _still(violinist, 4)                  # hair on the A string in every frame
    report = kinematic_report(violinist.model, qpos, string=np.array(["A", "A", "D", "E"]))
    assert report["contact_ratio"] == pytest.approx(0.5)
    assert not passes(report)
    # Frames that do not sound are left out; indices work like names.
    report = kinematic_report(violinist.model, qpos, string=np.array([2, 2, 1, -1]),
                              sounding=np.array([True, True, False, False]))
    assert report["sounding_frames"] == 2 and report["contact_ratio"] == 1.0
    # A double stop asks for both strings: touching only A is half the answer.
    report = kinematic_report(violinist.model, qpos, string=np.array(["DA"] * 4))
    assert report["contact_ratio"] == 0.0


def test_double_stop_pose_counts_as_clean_contact(violinist: Violinist) -> None:
    model = violinist.model
    home = violinist.home_qpos()
    data = violinist.forward(home)
    targets = bow_targets(model, data, ("A", "E"), 0.5)
    q = solve_ik(model, home, targets, RIGHT_ARM_JOINTS, weights=BOW_TARGET_WEIGHTS).qpos
    report = kinematic_report(model, q[None], string=np.array(["AE"]))
    assert report["contact_ratio"] == 1.0 and report["clean_contact_ratio"] == 1.0
    report = kinematic_report(model, q[None], string=np.array(["A"]))
    assert report["contact_ratio"] == 1.0 and report["clean_contact_ratio"] == 0.0


def test_forearm_through_the_chest_is_a_penetration(violinist: Violinist) -> None:
    q = np.zeros(violinist.model.nq)
    for name, deg in {"r_shoulder_flex": 20, "r_shoulder_abd": -45, "r_shoulder_rot": 70,
                      "r_elbow_flex": 100}.items():
        q[violinist.qpos_address(name)] = np.radians(deg)
    report = kinematic_report(violinist.model, np.stack([violinist.home_qpos(), q]))
    assert report["penetration_frames"] == 1
    assert report["worst_penetration"] > 0.01
    assert any("torso" in pair and "right_arm_forearm" in pair
               for pair in report["penetrating_pairs"])
    assert passes(report)  # penetration is reported, not part of the pass thresholds
    deeper = report["worst_penetration"] + 0.001  # a depth threshold below it counts it
    frames = np.stack([violinist.home_qpos(), q])
    assert kinematic_report(violinist.model, frames, penetration_depth=deeper
                            )["penetration_frames"] == 0
    assert kinematic_report(violinist.model, frames, penetration_depth=deeper - 0.002
                            )["penetration_frames"] == 1
    with pytest.raises(ChecksError):
        kinematic_report(violinist.model, frames, penetration_depth=-0.001)


def test_a_bow_finger_inside_the_violin_is_a_penetration(violinist: Violinist) -> None:
    """The right arm turned so that the index finger of the bow grip lies inside the violin's
    body while the hand's box, the forearm and the bow stay out: counted."""
    q = violinist.home_qpos()
    angles = (52.8, 13.3, 55.6, 135.5, 37.6, 35.7, 2.0)  # degrees, RIGHT_ARM_JOINTS order
    q[violinist.qpos_addresses(RIGHT_ARM_JOINTS)] = np.radians(angles)
    boxes_only = kinematic_report(violinist.model, q[None], penetration_depth=0.0,
                                  digit_parts=())
    assert boxes_only["penetration_frames"] == 0  # the collision geoms alone miss it
    report = kinematic_report(violinist.model, q[None], penetration_depth=0.005)
    assert report["penetration_frames"] == 1
    assert report["worst_penetration"] > 0.01
    assert "violin_body_collision|right_arm_index_distal" in report["penetrating_pairs"]
    digits = digit_penetration(violinist.model, q[None], ("right_arm",), penetration_depth=0.005)
    assert digits["frames"] == 1 and digits["worst"] == pytest.approx(report["worst_penetration"])
    assert set(digits["pairs"]) <= set(report["penetrating_pairs"])


def test_digit_penetration_leaves_the_collision_geoms_out(violinist: Violinist) -> None:
    q = np.zeros(violinist.model.nq)  # the forearm through the chest, the fingers clear
    for name, deg in {"r_shoulder_flex": 20, "r_shoulder_abd": -45, "r_shoulder_rot": 70,
                      "r_elbow_flex": 100}.items():
        q[violinist.qpos_address(name)] = np.radians(deg)
    report = kinematic_report(violinist.model, q[None])
    assert any("right_arm_forearm_collision" in pair for pair in report["penetrating_pairs"])
    digits = digit_penetration(violinist.model, q[None], ("right_arm",))
    assert digits["pairs"] and set(digits["pairs"]) <= set(report["penetrating_pairs"])
    for pair in digits["pairs"]:  # only the pairs that hold a right-hand phalanx
        assert any(is_digit_geom(n) and n.startswith("right_arm_") for n in pair.split("|"))
    with pytest.raises(ChecksError):
        digit_penetration(violinist.model, np.zeros((2, 3)), ("right_arm",))


def test_a_stopping_fingers_pad_may_press_on_the_fingerboard(violinist: Violinist) -> None:
    """A left finger against the fingerboard or the neck is allowed PAD_COMPRESSION_M of
    overlap (flesh pressed flat); against anything else, and a right finger anywhere, none."""
    from violinist.sim.checks import PAD_COMPRESSION_M, penetration_allowances

    model = violinist.model
    pairs = penetration_pairs(model, ("right_arm", "left_arm"))
    allowance = {frozenset((model.geom(a).name, model.geom(b).name)): w
                 for (a, b), w in zip(pairs, penetration_allowances(model, pairs))}
    assert allowance[frozenset(("left_arm_index_distal", "violin_fingerboard_collision"))] == (
        PAD_COMPRESSION_M)
    assert allowance[frozenset(("left_arm_thumb_distal", "violin_neck_collision"))] == (
        PAD_COMPRESSION_M)
    assert allowance[frozenset(("left_arm_thumb_metacarpal", "violin_upper_bout_collision"))] == 0
    assert allowance[frozenset(("right_arm_middle_distal", "violin_fingerboard_collision"))] == 0
    assert allowance[frozenset(("left_arm_forearm_collision", "violin_body_collision"))] == 0
    # The report's depth of a pair is its overlap less its allowance, pair by pair.
    left_pairs = penetration_pairs(model, ("left_arm",))
    data = violinist.forward(violinist.home_qpos())
    depths = [-mujoco.mj_geomDistance(model, data, int(a), int(b), 0.05, np.zeros(6)) - w
              for (a, b), w in zip(left_pairs, penetration_allowances(model, left_pairs))]
    left = kinematic_report(model, _still(violinist, 1), penetration_depth=0.0,
                            digit_parts=("left_arm",))
    assert left["worst_penetration"] == pytest.approx(max(0.0, max(depths)), abs=1e-9)
    assert left["penetration_frames"] == int(max(depths) > 0.0)


def test_penetration_pairs_skip_intended_contacts(violinist: Violinist) -> None:
    model = violinist.model
    names = {(model.geom(a).name, model.geom(b).name) for a, b in penetration_pairs(model)}
    flat = {frozenset(p) for p in names}
    assert frozenset({"torso_chest_collision", "right_arm_forearm_collision"}) in flat
    assert frozenset({"violin_body_collision", "bow_stick_collision"}) in flat
    assert not any("torso_chin" in a + b and "violin" in a + b for a, b in names)
    assert not any("left_arm_hand" in a + b and "violin" in a + b for a, b in names)
    assert not any(a.startswith("string") or b.startswith("string") for a, b in names)


def test_bad_input_raises(violinist: Violinist) -> None:
    model = violinist.model
    with pytest.raises(ChecksError):
        kinematic_report(model, np.zeros((3, 4)))
    with pytest.raises(ChecksError):
        kinematic_report(model, np.full((2, model.nq), np.nan))
    with pytest.raises(ChecksError):
        kinematic_report(model, _still(violinist, 2), string=np.array(["A"]))
    with pytest.raises(ChecksError):
        kinematic_report(model, _still(violinist, 2), string=np.array(["A", "X"]))
    with pytest.raises(ChecksError):
        kinematic_report(model, _still(violinist, 2), string=np.array([0, 7]))
    with pytest.raises(ChecksError):
        kinematic_report(model, _still(violinist, 2), string=np.array(["A", "A"]),
                         sounding=np.ones(3, dtype=bool))


def test_whole_hair_reachable_on_every_string(violinist: Violinist) -> None:
    reach = bow_reach(violinist)
    assert tuple(reach) == STRINGS
    for string, result in reach.items():
        assert result["low"] <= 0.05 and result["high"] >= 0.95, (string, result["low"],
                                                                   result["high"])
        report = kinematic_report(violinist.model, result["poses"])
        assert report["limit_violations"] == 0
