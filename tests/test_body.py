"""The MJCF violinist: compiles, steps cleanly, names every element, holds the violin and bow
in its home pose; body scaling and calibration."""

from __future__ import annotations

import numpy as np
import pytest

import violinist.sim  # noqa: F401
import mujoco

from violinist import assets
from violinist.models.errors import SkeletonError
from violinist.models.music import HOP, SAMPLE_RATE
from violinist.models.skeleton import BONES, JOINT_INDEX, JOINT_NAMES, bone_lengths
from violinist.sim.body import (ALL_JOINTS, LEFT_ARM_JOINTS, LEFT_FINGER_JOINTS, LEFT_FINGER_TIPS,
                                PHYSICS_TIMESTEP, RIGHT_ARM_JOINTS, TORSO_JOINTS, BodyError,
                                BodyScale, Violinist, calibrate, geom_part, load_model)
from violinist.models.music import STRINGS
from violinist.sim.bow import bow_contact

SCENES = ("violinist.xml", "scene.xml")
ARM_JOINTS = RIGHT_ARM_JOINTS + LEFT_ARM_JOINTS
SUBSTEPS = 20


@pytest.fixture(scope="module")
def violinist() -> Violinist:
    return Violinist()


@pytest.mark.parametrize("name", SCENES)
def test_every_file_compiles_and_steps_one_second_without_warnings(name: str) -> None:
    model = mujoco.MjModel.from_xml_path(str(assets.path("violinist", name)))
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
    rng = np.random.default_rng(0)
    lo, hi = model.actuator_ctrlrange[:, 0], model.actuator_ctrlrange[:, 1]
    for _ in range(int(round(1.0 / model.opt.timestep))):
        noise = rng.normal(scale=0.1 * (hi - lo))
        data.ctrl[:] = np.clip(model.key("home").ctrl + noise, lo, hi)
        mujoco.mj_step(model, data)
    assert all(w.number == 0 for w in data.warning), [w.number for w in data.warning]
    assert np.all(np.isfinite(data.qpos))


def test_timestep_gives_twenty_substeps_per_skeleton_frame() -> None:
    model = load_model(scene=False)
    assert model.opt.timestep == pytest.approx(PHYSICS_TIMESTEP, rel=1e-12)
    assert SUBSTEPS * model.opt.timestep == pytest.approx(HOP / SAMPLE_RATE, rel=1e-12)


def test_same_control_noise_gives_the_same_trajectory() -> None:
    model = load_model(scene=False)

    def run() -> np.ndarray:
        data = mujoco.MjData(model)
        mujoco.mj_resetDataKeyframe(model, data, 0)
        rng = np.random.default_rng(3)
        for _ in range(120):
            data.ctrl[:] = model.key("home").ctrl + rng.normal(scale=0.05, size=model.nu)
            mujoco.mj_step(model, data)
        return data.qpos.copy()

    np.testing.assert_array_equal(run(), run())


def test_every_element_is_named(violinist: Violinist) -> None:
    model = load_model()
    for kind, count in ((mujoco.mjtObj.mjOBJ_BODY, model.nbody), (mujoco.mjtObj.mjOBJ_JOINT, model.njnt),
                        (mujoco.mjtObj.mjOBJ_SITE, model.nsite),
                        (mujoco.mjtObj.mjOBJ_ACTUATOR, model.nu),
                        (mujoco.mjtObj.mjOBJ_GEOM, model.ngeom),
                        (mujoco.mjtObj.mjOBJ_CAMERA, model.ncam)):
        start = 1 if kind == mujoco.mjtObj.mjOBJ_BODY else 0  # body 0 is the world
        names = [mujoco.mj_id2name(model, kind, i) for i in range(start, count)]
        assert all(names), (kind, names)
        assert len(set(names)) == len(names)


def test_the_named_bodies_sites_and_geoms_exist(violinist: Violinist) -> None:
    model = violinist.model
    for body in ("pelvis", "spine", "thorax", "neck", "head", "r_upper_arm", "r_forearm",
                 "r_hand", "bow", "l_upper_arm", "l_forearm", "l_hand", "violin"):
        assert model.body(body).id > 0
    assert model.body("violin").parentid == model.body("thorax").id
    # The bow is held in the right hand's fingers (a body of the hand).
    assert model.body("bow").parentid == model.body("r_fingers").id
    assert model.body("r_fingers").parentid == model.body("r_hand").id
    sites = list(JOINT_NAMES) + ["bow_frog", "bow_tip", "bow_hair_frog", "bow_hair_tip",
                                 *LEFT_FINGER_TIPS, "left_thumb_tip"]
    sites += [f"string_{s}_{end}" for s in STRINGS for end in ("nut", "bridge")]
    for site in sites:
        violinist.site_id(site)
    geoms = ["bow_stick", "bow_hair", "violin_body", "violin_fingerboard", "violin_bridge",
             "violin_scroll", "violin_chinrest"] + [f"string_{s}" for s in STRINGS]
    for geom in geoms:
        assert model.geom(geom).id >= 0
    for s in STRINGS:
        assert model.geom(f"string_{s}").type == mujoco.mjtGeom.mjGEOM_CAPSULE
        assert model.geom(f"string_{s}").size[0] < 0.001


def test_geom_names_start_with_their_part(violinist: Violinist) -> None:
    model = violinist.model
    for g in range(model.ngeom):
        name = model.geom(g).name
        if name == "floor":
            continue
        part = geom_part(name)
        assert part, name
        body = model.body(model.geom_bodyid[g]).name
        if part == "right_arm":
            assert body.startswith("r_")
        elif part == "left_arm":
            assert body.startswith("l_")
        elif part in ("violin", "string"):
            assert body == "violin"
        elif part == "bow":
            assert body == "bow"
        else:
            assert body in ("pelvis", "spine", "thorax", "neck", "head")


def test_at_least_two_cameras_front_and_side() -> None:
    model = load_model()
    assert model.ncam >= 2
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    front, side = model.camera("front").id, model.camera("side").id
    # Cameras look along their -z axis: front looks toward +y, side toward +x.
    look_front = -data.cam_xmat[front].reshape(3, 3)[:, 2]
    look_side = -data.cam_xmat[side].reshape(3, 3)[:, 2]
    assert data.cam_xpos[front][1] < -1.0 and look_front[1] > 0.9
    assert data.cam_xpos[side][0] < -1.0 and look_side[0] > 0.9


def test_every_joint_is_a_limited_hinge_with_its_actuator(violinist: Violinist) -> None:
    model = violinist.model
    names = {model.joint(j).name for j in range(model.njnt)}
    fingers = {j for joints in LEFT_FINGER_JOINTS for j in joints}
    assert set(ALL_JOINTS) | fingers <= names
    assert len(TORSO_JOINTS) == 6 and len(RIGHT_ARM_JOINTS) == len(LEFT_ARM_JOINTS) == 7
    # Every joint outside the skeleton's 15 sits in a hand (fingers, thumb).
    hands = {model.body(n).id for n in ("l_hand", "r_hand")}
    for name in names - set(ALL_JOINTS):
        body = int(model.joint(name).bodyid[0])
        while body not in hands and body != 0:
            body = int(model.body_parentid[body])
        assert body in hands, name
    for name in names:
        j = model.joint(name)
        assert j.type == mujoco.mjtJoint.mjJNT_HINGE
        assert j.limited and j.range[0] <= 0.0 <= j.range[1] and j.range[1] > j.range[0]
        act = model.actuator(name)
        assert act.trnid[0] == j.id
        np.testing.assert_allclose(act.ctrlrange, j.range)
        assert act.gainprm[0] > 0
    assert model.nu == model.njnt


def test_arm_ranges_are_the_aaos_normal_ranges(violinist: Violinist) -> None:
    expected_deg = {"shoulder_flex": (-60, 180), "shoulder_rot": (-90, 70),
                    "elbow_flex": (0, 150), "forearm_pro": (-80, 80),
                    "wrist_flex": (-70, 80), "wrist_dev": (-30, 20)}
    for side in ("r_", "l_"):
        for joint, (lo, hi) in expected_deg.items():
            np.testing.assert_allclose(np.degrees(violinist.joint_range(side + joint)),
                                       (lo, hi), atol=0.01)
        assert np.degrees(violinist.joint_range(side + "shoulder_abd"))[1] == pytest.approx(180, abs=0.01)


def test_left_and_right_arms_mirror_each_other(violinist: Violinist) -> None:
    rng = np.random.default_rng(1)
    q = np.zeros(violinist.model.nq)
    angles = rng.uniform(0.0, 0.6, size=7)
    q[violinist.qpos_addresses(RIGHT_ARM_JOINTS)] = angles
    q[violinist.qpos_addresses(LEFT_ARM_JOINTS)] = angles
    skel = violinist.skeleton(q)
    for r, l in (("right_elbow", "left_elbow"), ("right_wrist", "left_wrist")):
        right, left = skel[JOINT_INDEX[r]], skel[JOINT_INDEX[l]]
        np.testing.assert_allclose(right * [-1, 1, 1], left, atol=1e-6)


def test_zero_pose_skeleton_has_the_anthropometric_heights(violinist: Violinist) -> None:
    skel = violinist.skeleton(np.zeros(violinist.model.nq))
    height = 1.75
    assert skel.shape == (15, 3) and skel.dtype == np.float32
    assert skel[JOINT_INDEX["hip"], 2] == pytest.approx(0.530 * height, abs=1e-3)
    assert skel[JOINT_INDEX["right_shoulder"], 2] == pytest.approx(0.818 * height, abs=1e-3)
    assert skel[JOINT_INDEX["right_shoulder"], 0] < 0 < skel[JOINT_INDEX["left_shoulder"], 0]
    lengths = bone_lengths(skel[None])[0]
    upper = [i for i, (p, c) in enumerate(BONES) if JOINT_NAMES[c].endswith("elbow")]
    fore = [i for i, (p, c) in enumerate(BONES) if JOINT_NAMES[c].endswith("wrist")]
    np.testing.assert_allclose(lengths[upper], 0.186 * height, atol=1e-4)
    np.testing.assert_allclose(lengths[fore], 0.146 * height, atol=1e-4)
    assert skel[JOINT_INDEX["head"], 2] < height


def test_home_pose_holds_the_violin_and_bows_the_a_string(violinist: Violinist) -> None:
    model = violinist.model
    q = violinist.home_qpos()
    np.testing.assert_allclose(violinist.home_ctrl(), q[model.actuator_trnid[:, 0]], atol=1e-9)
    skel = violinist.skeleton(q)
    assert skel.shape == (15, 3) and np.all(np.isfinite(skel))
    data = violinist.data
    # The violin's tail sits under the chin, near the left shoulder, scroll forward-left.
    violin = model.body("violin").id
    tail = data.xpos[violin]
    chin = data.site_xpos[violinist.site_id("chin")]
    left_shoulder = skel[JOINT_INDEX["left_shoulder"]]
    assert np.linalg.norm(tail - left_shoulder) < 0.25
    rest = data.geom_xpos[model.geom("violin_chinrest").id]
    assert np.linalg.norm(chin - rest) < 0.04
    long_axis = data.xmat[violin].reshape(3, 3)[:, 0]
    assert long_axis[0] > 0.3 and long_axis[1] < -0.3 and long_axis[2] > 0
    top = data.xmat[violin].reshape(3, 3)[:, 2]
    across = data.xmat[violin].reshape(3, 3)[:, 1]  # toward the G side
    assert top[2] > 0.7 and across[2] > 0.2          # rolled: the E side is lower
    # The bow hair rests on the A string only, near the middle of the hair.
    contact = bow_contact(model, data)
    assert contact.strings == ("A",)
    assert 0.4 < contact.position < 0.6
    assert 75.0 < contact.angle <= 90.0
    # The left first finger stops the A string at B4 (2 semitones), the surface of the string.
    from violinist.sim.bow import string_point
    finger = data.site_xpos[violinist.site_id(LEFT_FINGER_TIPS[0])]
    place = 1 - 2 ** (-2 / 12)
    radius = float(model.geom("string_A").size[0])
    gap = np.linalg.norm(finger - string_point(model, data, "A", place))
    assert gap == pytest.approx(radius, abs=1e-4)


def test_home_pose_is_within_joint_limits(violinist: Violinist) -> None:
    q = violinist.home_qpos()
    for name in ALL_JOINTS:
        lo, hi = violinist.joint_range(name)
        assert lo <= q[violinist.qpos_address(name)] <= hi


def test_skeleton_sequence_matches_frame_by_frame(violinist: Violinist) -> None:
    rng = np.random.default_rng(2)
    home = violinist.home_qpos()
    qpos = home + rng.normal(scale=0.05, size=(4, home.size))
    seq = violinist.skeleton_sequence(qpos)
    assert seq.shape == (4, 15, 3)
    for t in range(4):
        np.testing.assert_array_equal(seq[t], violinist.skeleton(qpos[t]))
    with pytest.raises(BodyError):
        violinist.skeleton_sequence(np.zeros((3, 5)))
    with pytest.raises(BodyError):
        violinist.skeleton(np.zeros(3))


def test_bone_lengths_do_not_change_with_pose(violinist: Violinist) -> None:
    rng = np.random.default_rng(4)
    lo, hi = violinist.model.jnt_range.T
    qpos = rng.uniform(lo, hi, size=(50, violinist.model.nq))
    lengths = bone_lengths(violinist.skeleton_sequence(qpos).astype(np.float64))
    assert lengths.std(axis=0).max() < 1e-6


def test_unknown_names_raise(violinist: Violinist) -> None:
    with pytest.raises(BodyError):
        violinist.qpos_address("r_knee")
    with pytest.raises(BodyError):
        violinist.site_id("right_ankle")
    with pytest.raises(BodyError):
        violinist.actuator_id("nope")


def test_scaled_body_has_the_requested_bone_lengths() -> None:
    shipped = BodyScale.of(load_model(scene=False))
    factors = np.linspace(0.9, 1.12, len(BONES))
    factors[[1, 3]] = 1.1  # both thighs longer
    target = BodyScale.from_bone_lengths(shipped.bone_lengths() * factors, hand=0.16)
    model = load_model(scale=target)
    measured = BodyScale.of(model)
    np.testing.assert_allclose(measured.bone_lengths(), target.bone_lengths(), atol=1e-9)
    assert measured.hand == pytest.approx(0.16, abs=1e-9)
    # Taller legs raise the pelvis so that the feet stay on the floor.
    assert model.body("pelvis").pos[2] > load_model(scene=False).body("pelvis").pos[2]


def test_calibrate_matches_a_skeleton_within_a_millimetre() -> None:
    shipped = BodyScale.of(load_model(scene=False))
    rng = np.random.default_rng(5)
    true = shipped.bone_lengths() * rng.uniform(0.85, 1.15, size=len(BONES))
    body = Violinist(scale=BodyScale.from_bone_lengths(true, hand=shipped.hand))
    lo, hi = body.model.jnt_range.T
    poses = rng.uniform(lo * 0.3, hi * 0.3, size=(30, body.model.nq))
    joints = body.skeleton_sequence(poses)
    joints = joints + rng.normal(scale=0.002, size=joints.shape).astype(np.float32)
    scale = calibrate(joints)
    calibrated = BodyScale.of(load_model(scale=scale))
    mean = bone_lengths(joints.astype(np.float64)).mean(axis=0)
    assert np.abs(calibrated.bone_lengths() - mean).max() < 1e-3
    assert np.abs(calibrated.bone_lengths() - true).max() < 3e-3


def test_calibrate_rejects_bad_skeletons() -> None:
    with pytest.raises(SkeletonError):
        calibrate(np.zeros((10, 15, 3)))
    with pytest.raises(SkeletonError):
        calibrate(np.zeros((10, 14, 3)))
    with pytest.raises(BodyError):
        BodyScale.from_bone_lengths(np.full(14, 2.0), hand=0.17)


def _in_view(model: mujoco.MjModel, data: mujoco.MjData, camera: str, point: np.ndarray,
             aspect: float = 640 / 480) -> tuple[float, float]:
    """Normalised image coordinates (-1..1 inside the frame) of a world point in a camera."""
    cam = model.camera(camera).id
    rot = data.cam_xmat[cam].reshape(3, 3)
    local = rot.T @ (point - data.cam_xpos[cam])
    half = np.tan(np.radians(model.cam_fovy[cam]) / 2)
    return (local[0] / -local[2] / (half * aspect), local[1] / -local[2] / half)


def test_the_left_hand_camera_keeps_the_fingertips_in_view() -> None:
    """From the nut to high positions on every string (the left arm's posture table), the
    four fingertips stay well inside the left-hand camera's 640x480 frame."""
    from violinist.sim.bow import DEFAULT_BRIDGE_DISTANCE
    from violinist.sim.performer_setup import performer_setup

    setup = performer_setup(None, DEFAULT_BRIDGE_DISTANCE, 0.0)
    model = setup.model
    data = mujoco.MjData(model)
    table = setup.left_table
    for i in range(len(table.grid_a)):
        for j in range(len(table.grid_b)):
            data.qpos[:] = table.poses[i, j]
            mujoco.mj_forward(model, data)
            for tip in LEFT_FINGER_TIPS:
                x, y = _in_view(model, data, "left_hand", data.site_xpos[model.site(tip).id])
                assert abs(x) < 0.8 and abs(y) < 0.8, (tip, table.grid_a[i], table.grid_b[j],
                                                       x, y)
