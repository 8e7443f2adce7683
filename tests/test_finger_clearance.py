"""The left fingers of a body fitted to a skeleton (the a2b source), kept out of the violin."""

from __future__ import annotations

import numpy as np

from violinist.sim.body import LEFT_FINGER_TIPS, LEFT_THUMB_JOINTS, Violinist
from violinist.sim.checks import digit_penetration
from violinist.sim.finger_clearance import clear_left_fingers
from violinist.sim.performer_setup import FINGER_JOINTS


def test_fingers_pushed_into_the_neck_by_the_arm_come_out_and_nothing_else_moves() -> None:
    """The home pose with the left upper arm turned 0.15 rad inward: the arm's collision
    geoms stay clear but a phalanx goes more than 5 mm into the violin with the home finger
    angles; cleared, none does, only the fingers' and the thumb's joints have moved, and the
    fingertips stay within 2 cm of where they were."""
    violinist = Violinist()
    model = violinist.model
    q = violinist.home_qpos()
    q[violinist.qpos_address("l_shoulder_rot")] -= 0.15
    poses = np.repeat(q[None], 3, axis=0)
    assert digit_penetration(model, poses, ("left_arm",), penetration_depth=0.005)["frames"] == 3
    cleared = clear_left_fingers(model, poses)
    assert digit_penetration(model, cleared, ("left_arm",), penetration_depth=0.005)["frames"] == 0
    moved = violinist.qpos_addresses(FINGER_JOINTS + LEFT_THUMB_JOINTS)
    others = np.setdiff1d(np.arange(model.nq), moved)
    np.testing.assert_array_equal(cleared[:, others], poses[:, others])
    assert not np.allclose(cleared[:, moved], poses[:, moved])
    before = violinist.site_positions(q, LEFT_FINGER_TIPS)
    after = violinist.site_positions(cleared[-1], LEFT_FINGER_TIPS)
    assert np.linalg.norm(after - before, axis=1).max() < 0.02


def test_fingers_already_clear_are_left_as_they_are() -> None:
    violinist = Violinist()
    home = np.repeat(violinist.home_qpos()[None], 2, axis=0)
    np.testing.assert_allclose(clear_left_fingers(violinist.model, home), home, atol=1e-12)


def test_where_the_knuckles_reach_the_neck_the_hand_turns_and_the_skeleton_stays(monkeypatch):
    """The left wrist flexed 0.2 rad more than at home, ramped in and out over 10 frames each:
    the fingers alone leave a phalanx more than 5 mm inside the violin in 22 of the 50 frames;
    with the hand's turn (pronation, wrist flexion and deviation) none, the 15 skeleton
    joints where they were, and the hand as fitted away from those frames and their ease."""
    import violinist.sim.finger_clearance as finger_clearance
    from violinist.sim.finger_clearance import HAND_TURN_JOINTS, TURN_EASE_FRAMES

    violinist = Violinist()
    model = violinist.model
    home = violinist.home_qpos()
    bent = home.copy()
    bent[violinist.qpos_address("l_wrist_flex")] += 0.2
    ramp = np.concatenate([np.zeros(10), np.linspace(0, 1, 10), np.ones(10),
                           np.linspace(1, 0, 10), np.zeros(10)])
    poses = home[None] + ramp[:, None] * (bent - home)[None]
    turned = clear_left_fingers(model, poses)
    monkeypatch.setattr(finger_clearance, "TURN_DEPTH_M", np.inf)  # the fingers alone
    alone = clear_left_fingers(model, poses)
    assert digit_penetration(model, alone, ("left_arm",), penetration_depth=0.005)["frames"] > 10
    assert digit_penetration(model, turned, ("left_arm",), penetration_depth=0.005)["frames"] == 0
    np.testing.assert_array_equal(violinist.skeleton_sequence(turned),
                                  violinist.skeleton_sequence(poses))
    moved = violinist.qpos_addresses(FINGER_JOINTS + LEFT_THUMB_JOINTS + HAND_TURN_JOINTS)
    others = np.setdiff1d(np.arange(model.nq), moved)
    np.testing.assert_array_equal(turned[:, others], poses[:, others])
    hand = violinist.qpos_addresses(HAND_TURN_JOINTS)
    changed = np.flatnonzero(np.abs(turned[:, hand] - poses[:, hand]).max(axis=1) > 0)
    deep = np.flatnonzero(ramp > 0)
    assert len(changed) and changed.min() >= deep.min() - TURN_EASE_FRAMES
    assert changed.max() <= deep.max() + TURN_EASE_FRAMES
