"""The right hand holds the bow: thumb bent under the stick at the frog, fingers over it; the
fingers flex at the knuckles, turning the bow, and the thumb follows."""

from dataclasses import replace

import numpy as np
import pytest

import violinist.sim  # noqa: F401  (sets MUJOCO_GL before mujoco is imported)
import mujoco

from violinist.models.excerpts import builtin_excerpt
from violinist.sim.body import BodyScale, Violinist
from violinist.sim.bow_grip import (FINGERS_JOINT, FLEX_AT_FROG_RAD, FLEX_AT_TIP_RAD, THUMB_JOINTS,
                                    THUMB_TIP_SITE, THUMB_TOLERANCE_M, BowGrip, finger_flex_target)
from violinist.sim.performer import perform

BOW_GEOMS = ("bow_stick", "bow_frog_block", "bow_hair")
TOUCHING = ("right_arm_thumb_distal", "right_arm_index_proximal", "right_arm_middle_proximal",
            "right_arm_ring_distal", "right_arm_little_distal")
"""The hand's phalanges that rest on the stick or the frog."""
FINGERS = ("thumb", "index", "middle", "ring", "little")


@pytest.fixture(scope="module")
def poses():
    """The home pose, the performer's bowing of three notes (a sweep of the bow) and the home
    pose with the fingers at either end of their range and between (the thumb following)."""
    body = Violinist()
    played = perform(builtin_excerpt("three_notes")).qpos
    grip = BowGrip(body.model)
    swept = np.repeat(body.home_qpos()[None], 9, axis=0)
    swept[:, grip.fingers] = np.linspace(grip.lo, grip.hi, 9)
    grip.hold(swept)
    return body, np.vstack([body.home_qpos()[None], played[::5], swept])


def _in_bow_frame(model, data, point):
    bow = model.body("bow").id
    return (point - data.xpos[bow]) @ data.xmat[bow].reshape(3, 3)


def _tip(model, data, finger):
    """The fingertip's centre (3,) in the bow's frame (x frog -> tip, z hair -> stick)."""
    g = model.geom(f"right_arm_{finger}_distal").id  # fromto: the joint, then the tip
    tip = data.geom_xpos[g] - data.geom_xmat[g].reshape(3, 3)[:, 2] * model.geom_size[g, 1]
    return _in_bow_frame(model, data, tip)


def test_the_hand_has_a_thumb_and_four_fingers_of_three_phalanges():
    """The four fingers' phalanges ride on one body that the knuckles' joint turns and that
    holds the bow; the thumb's on two bodies under the hand, jointed at its CMC and MCP."""
    model = Violinist().model
    hand = model.body("r_hand").id
    fingers = model.body("r_fingers").id
    assert model.body_parentid[fingers] == hand
    assert model.body_parentid[model.body("bow").id] == fingers
    assert model.joint(FINGERS_JOINT).bodyid[0] == fingers
    for finger in FINGERS:
        parts = ("metacarpal", "proximal", "distal") if finger == "thumb" else (
            "proximal", "middle", "distal")
        for part in parts:
            g = model.geom(f"right_arm_{finger}_{part}")
            if finger != "thumb":
                assert g.bodyid[0] == fingers
                continue
            b = int(g.bodyid[0])
            assert b == model.body(f"r_thumb_{'proximal' if part == 'distal' else part}").id
            assert model.body_parentid[model.body("r_thumb_metacarpal").id] == hand
    assert {model.joint(j).bodyid[0] for j in THUMB_JOINTS} == {
        model.body("r_thumb_metacarpal").id, model.body("r_thumb_proximal").id}


@pytest.mark.parametrize("hand", [1.0, 0.85])
def test_the_thumb_keeps_its_tip_under_the_stick_over_the_fingers_range(hand):
    """Between the table's points too, and on a smaller hand (its own table)."""
    body = Violinist()
    if hand != 1.0:
        shipped = BodyScale.of(body.model)
        body = Violinist(scale=replace(shipped, hand=shipped.hand * hand))
    model, data = body.model, mujoco.MjData(body.model)
    grip = BowGrip(model)
    site, bow = model.site(THUMB_TIP_SITE).id, model.body("bow").id

    def tip_in_bow(q):
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        return (data.site_xpos[site] - data.xpos[bow]) @ data.xmat[bow].reshape(3, 3)

    rest = tip_in_bow(body.home_qpos())
    moved = []
    for f in np.linspace(grip.lo, grip.hi, 57):
        q = body.home_qpos()
        q[grip.fingers] = f
        grip.hold(q)
        assert np.linalg.norm(tip_in_bow(q) - rest) < THUMB_TOLERANCE_M + 3e-4
        moved.append(np.abs(grip.thumb_for(f)).max())
    assert max(moved) > np.radians(10)  # the thumb really bends to follow


def test_the_fingers_stroke_asks_for_flexion_at_the_frog_and_extension_at_the_tip():
    assert FLEX_AT_FROG_RAD > 0 > FLEX_AT_TIP_RAD
    u = np.linspace(0.0, 1.0, 11)
    target = finger_flex_target(u)
    assert np.all(np.diff(target) < 0)
    assert target[0] == pytest.approx(FLEX_AT_FROG_RAD)
    assert target[-1] == pytest.approx(FLEX_AT_TIP_RAD)
    assert finger_flex_target(-1.0) == pytest.approx(FLEX_AT_FROG_RAD)  # clipped
    grip = BowGrip(Violinist().model)
    assert grip.lo < FLEX_AT_TIP_RAD and FLEX_AT_FROG_RAD < grip.hi


def test_a_model_without_the_grip_joints_has_no_grip():
    from violinist.sim.arm_physics import build_arm_model

    assert BowGrip.of(build_arm_model()) is None
    assert BowGrip.of(Violinist().model) is not None


def test_the_frog_sits_between_the_thumb_and_the_fingers(poses):
    body, qpos = poses
    model, data = body.model, mujoco.MjData(body.model)
    frog = model.geom("bow_frog_block")
    frog_front = float(frog.pos[0] + frog.size[0])  # where the hair leaves the frog (m)
    for q in qpos:
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        thumb = _tip(model, data, "thumb")
        assert thumb[2] < 0  # under the stick
        assert frog_front <= thumb[0] <= frog_front + 0.015  # at the frog's front end
        for finger in ("middle", "ring"):
            tip = _tip(model, data, finger)
            assert tip[1] < 0  # over the stick, down its far side
        little = _tip(model, data, "little")
        assert little[2] > 0 and little[0] < frog_front  # curved on top, over the frog
        index = _tip(model, data, "index")
        assert index[0] > thumb[0]  # toward the tip


def test_the_hand_rests_on_the_bow_without_entering_it(poses):
    body, qpos = poses
    model, data = body.model, mujoco.MjData(body.model)
    hand_bodies = {model.body(name).id for name in ("r_hand", "r_thumb_metacarpal",
                                                    "r_thumb_proximal", "r_fingers")}
    hand = [g for g in range(model.ngeom) if model.geom(g).name.startswith("right_arm_")
            and model.geom_bodyid[g] in hand_bodies
            and model.geom_group[g] == 2 and model.geom(g).name != "right_arm_palm"]
    fromto = np.zeros(6)
    for q in qpos:
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        nearest = {}
        for g in hand:
            dist = min(mujoco.mj_geomDistance(model, data, g, model.geom(b).id, 0.05, fromto)
                       for b in BOW_GEOMS)
            assert dist >= 0.0, model.geom(g).name
            nearest[model.geom(g).name] = dist
        for name in TOUCHING:
            assert nearest[name] < 0.0015, name  # resting on the bow: it sits in the fingers


def test_every_phalanx_of_the_grip_is_checked_against_the_violin_and_the_body():
    """The penetration check (and with it the bow placement's clearance) sees each finger and
    the thumb of the bow hand, not only the hand's collision box."""
    from violinist.sim.bow_placement import placement_clearance
    from violinist.sim.checks import penetration_pairs

    model = Violinist().model
    pairs = {frozenset((model.geom(a).name, model.geom(b).name))
             for a, b in penetration_pairs(model)}
    clearance = {frozenset(p) for p in placement_clearance(model).pairs}
    for finger in FINGERS:
        parts = ("metacarpal", "proximal", "distal") if finger == "thumb" else (
            "proximal", "middle", "distal")
        for part in parts:
            name = f"right_arm_{finger}_{part}"
            for other in ("violin_body_collision", "violin_waist_collision",
                          "violin_fingerboard_collision", "torso_chest_collision"):
                assert frozenset((name, other)) in pairs, (name, other)
                assert frozenset((name, other)) in clearance, (name, other)


def test_setting_the_fingers_holds_the_thumb_as_the_table_does():
    """``set_fingers`` (one pose, the placement's per-frame call) gives the pose ``hold``
    gives for the same finger angle, clipped to the joint's range."""
    body = Violinist()
    grip = BowGrip(body.model)
    for fingers in np.linspace(grip.lo - 0.1, grip.hi + 0.1, 37):
        one, table = body.home_qpos(), body.home_qpos()
        grip.set_fingers(one, fingers)
        table[grip.fingers] = np.clip(fingers, grip.lo, grip.hi)
        grip.hold(table)
        np.testing.assert_allclose(one, table, atol=1e-12)
