"""Exports: npz keys, JSON layout, BVH round trip through its own forward kinematics."""

import json

import numpy as np
import pytest

from violinist.models.skeleton import JOINT_NAMES, NUM_JOINTS, PARENTS, SkeletonSequence
from violinist.export import ExportError, export_skeleton, read_bvh


def _axis_angle(v: np.ndarray) -> np.ndarray:
    theta = np.linalg.norm(v)
    k = v / theta
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(theta) * kx + (1 - np.cos(theta)) * kx @ kx


def rigid_skeleton(frames: int = 12, seed: int = 0) -> SkeletonSequence:
    """A skeleton whose bones keep their lengths: random joint rotations down the tree."""
    rng = np.random.default_rng(seed)
    offsets = rng.normal(size=(NUM_JOINTS, 3)) * 0.2
    joints = np.zeros((frames, NUM_JOINTS, 3))
    for t in range(frames):
        world = [np.eye(3)] * NUM_JOINTS
        for j, p in enumerate(PARENTS):
            r = _axis_angle(rng.normal(size=3) * 0.4 + 1e-3)
            if p < 0:
                joints[t, j] = [0.01 * t, 0.0, 1.0]
                world[j] = r
            else:
                joints[t, j] = joints[t, p] + world[p] @ offsets[j]
                world[j] = world[p] @ r
    return SkeletonSequence(joints.astype(np.float32))


def test_bvh_round_trip_within_a_millimetre(tmp_path):
    seq = rigid_skeleton()
    path = export_skeleton(seq, tmp_path / "take.bvh")
    back = read_bvh(path)
    assert back.fps == pytest.approx(30.0)
    assert len(back) == len(seq)
    assert np.abs(back.joints - seq.joints).max() < 1e-3
    text = path.read_text()
    assert text.startswith("HIERARCHY\nROOT hip")
    assert "Frame Time: 0.03333333" in text


def test_npz_export_has_the_project_keys(tmp_path):
    seq = rigid_skeleton(frames=5)
    path = export_skeleton(seq, tmp_path / "take.npz")
    with np.load(path) as data:
        assert data["joints"].shape == (5, 15, 3)
        assert data["joints"].dtype == np.float32
        assert float(data["fps"]) == 30.0
        assert tuple(data["joint_names"]) == JOINT_NAMES


def test_json_export_layout(tmp_path):
    seq = rigid_skeleton(frames=3)
    doc = json.loads(export_skeleton(seq, tmp_path / "take.json").read_text())
    assert doc["fps"] == 30.0 and doc["joint_names"] == list(JOINT_NAMES)
    assert np.allclose(np.array(doc["joints"]), seq.joints, atol=1e-6)


def test_bad_export_paths(tmp_path):
    seq = rigid_skeleton(frames=2)
    with pytest.raises(ExportError, match="unknown export format"):
        export_skeleton(seq, tmp_path / "take.fbx")
    with pytest.raises(ExportError, match="does not exist"):
        export_skeleton(seq, tmp_path / "missing" / "take.bvh")
    assert list(tmp_path.iterdir()) == []


@pytest.fixture(scope="module")
def played(tmp_path_factory):
    """Two seconds of the performer on the body: its skeleton, bow track and BVH with the bow
    and the hands' finger joints (whose tracks come fourth)."""
    from violinist.models.notes import Note
    from dataclasses import replace

    from violinist.sim.body import Violinist
    from violinist.sim.bow import bow_holder, stick_track
    from violinist.sim.bow_placement import place_bow
    from violinist.sim.hands import hand_tracks
    from violinist.sim.performer import perform
    from violinist.export import BowTrack

    notes = [Note(0.1 + 0.4 * i, 0.45 + 0.4 * i, p) for i, p in enumerate((67, 69, 76, 62, 74))]
    performance = perform(notes, num_frames=60)
    # Placed as the pipeline places it: the bow hand's fingers flex and turn the bow.
    qpos = place_bow(performance.model, performance.qpos).qpos
    skeleton = replace(performance.skeleton,
                       joints=Violinist(performance.model).skeleton_sequence(qpos))
    bow = BowTrack(*stick_track(performance.model, qpos), holder=bow_holder(performance.model))
    hands = hand_tracks(performance.model, qpos)
    path = export_skeleton(skeleton, tmp_path_factory.mktemp("bvh") / "take.bvh",
                           bow=bow, hands=hands)
    return skeleton, bow, path, hands


def test_bvh_carries_the_bow_beside_the_fifteen_joints(played) -> None:
    from violinist.export import BOW_JOINT, bvh_positions

    skeleton, bow, path, _ = played
    positions, fps = bvh_positions(path)
    assert set(positions) >= set(JOINT_NAMES) | {BOW_JOINT, f"{BOW_JOINT}/end"}
    joints = np.stack([positions[n] for n in JOINT_NAMES], axis=1)
    assert np.abs(joints - skeleton.joints).max() < 1e-4
    assert np.abs(positions[BOW_JOINT] - bow.ends[:, 0]).max() < 1e-4
    assert np.abs(positions[f"{BOW_JOINT}/end"] - bow.ends[:, 1]).max() < 1e-4
    assert np.abs(read_bvh(path).joints - skeleton.joints).max() < 1e-4
    assert fps == pytest.approx(skeleton.fps, rel=1e-6)


def test_bvh_carries_the_finger_joints_under_the_wrist(played) -> None:
    """Every jointed segment of the left hand is a BVH joint under ``left_wrist`` that follows
    its MuJoCo body; the fingertips are End Sites on the tip sites; the 15 joints are as
    without the fingers."""
    from violinist.export import bvh_positions
    from violinist.sim.body import LEFT_FINGER_TIPS, LEFT_FINGERS

    skeleton, _, path, hands = played
    (left,) = [hand for hand in hands if hand.joint == "left_wrist"]
    assert {f"l_{finger}_{segment}" for finger in LEFT_FINGERS
            for segment in ("proximal", "middle", "distal")} <= set(left.names)
    assert {"l_thumb_metacarpal", "l_thumb_proximal", "l_thumb_distal"} <= set(left.names)
    positions, _ = bvh_positions(path)
    for k, name in enumerate(left.names):
        assert np.abs(positions[name] - left.positions[:, k]).max() < 1e-4, name
    for finger, tip in zip(LEFT_FINGERS, LEFT_FINGER_TIPS):
        k = left.names.index(f"l_{finger}_distal")
        assert np.abs(positions[f"l_{finger}_distal/end"] - left.ends[:, k]).max() < 1e-4, tip
    joints = np.stack([positions[n] for n in JOINT_NAMES], axis=1)
    assert np.abs(joints - skeleton.joints).max() < 1e-4
    text = path.read_text()
    assert "JOINT l_index_proximal" in text


def test_bvh_carries_the_bow_hands_fingers_and_the_bow_in_them(played) -> None:
    """The bow hand's thumb and fingers are joints under ``right_wrist`` that follow their
    bodies, and the bow hangs from the fingers: where they flex, its frog and tip stay on the
    MuJoCo bow's."""
    from violinist.export import BOW_JOINT, bvh_positions

    _, bow, path, hands = played
    (right,) = [hand for hand in hands if hand.joint == "right_wrist"]
    assert {"r_thumb_metacarpal", "r_thumb_proximal", "r_fingers"} <= set(right.names)
    k = right.names.index("r_fingers")
    in_hand = np.swapaxes(right.rotations, -1, -2) @ right.segment_rotations[:, k]
    trace = np.einsum("tij,ij->t", in_hand, in_hand[0])  # of R(t) R(0)^T
    turned = np.degrees(np.arccos(np.clip((trace - 1) / 2, -1, 1)))
    assert turned.max() > 5.0  # the fingers flex in the hand: the bow does not follow the wrist
    positions, _ = bvh_positions(path)
    for j, name in enumerate(right.names):
        assert np.abs(positions[name] - right.positions[:, j]).max() < 1e-4, name
    assert np.abs(positions[BOW_JOINT] - bow.ends[:, 0]).max() < 1e-4
    assert np.abs(positions[f"{BOW_JOINT}/end"] - bow.ends[:, 1]).max() < 1e-4
    text = path.read_text()
    fingers_at = text.index("JOINT r_fingers")
    assert text.index(f"JOINT {BOW_JOINT}") > fingers_at  # the bow inside the fingers' joint


def test_the_bow_track_must_fit_the_skeleton(played, tmp_path) -> None:
    from violinist.export import BowTrack

    skeleton, bow, _, _ = played
    with pytest.raises(ExportError, match="frames"):
        export_skeleton(skeleton, tmp_path / "x.bvh",
                        bow=BowTrack(bow.ends[:-1], bow.rotations[:-1]))
    with pytest.raises(ExportError):
        BowTrack(np.zeros((3, 3)), np.zeros((3, 3, 3)))
    assert not (tmp_path / "x.bvh").exists()


BLENDER_SCRIPT = r"""
import builtins, json, sys
_open = builtins.open
def _open_without_u(file, mode="r", *args, **kwargs):  # the importer asks for 'rU'
    return _open(file, mode.replace("U", ""), *args, **kwargs)
builtins.open = _open_without_u
import bpy
bvh, out = sys.argv[sys.argv.index("--") + 1:]
bpy.ops.wm.read_factory_settings(use_empty=True)
bpy.ops.import_anim.bvh(filepath=bvh, axis_forward="Y", axis_up="Z", global_scale=0.01,
                        use_fps_scale=False, update_scene_duration=True, frame_start=1)
builtins.open = _open
arm = next(o for o in bpy.data.objects if o.type == "ARMATURE")
scene = bpy.context.scene
first, last = (int(f) for f in arm.animation_data.action.frame_range)
heads = {}
for frame in range(first, last + 1):
    scene.frame_set(frame)
    for bone in arm.pose.bones:
        heads.setdefault(bone.name, []).append(list(arm.matrix_world @ bone.head))
with _open(out, "w") as fh:
    json.dump({"bones": [b.name for b in arm.data.bones], "frames": last - first + 1,
               "heads": heads}, fh)
"""


@pytest.mark.slow
def test_blender_imports_the_bvh_with_its_bones_frames_and_wrist(played, tmp_path) -> None:
    """Blender's own BVH importer (headless): the 15 joints, the bow and the hands' finger
    segments as bones, every frame, the right wrist, the frog and each finger segment where the
    export put them within 1 mm."""
    import shutil
    import subprocess

    from violinist.export import BOW_JOINT

    blender = shutil.which("blender")
    if blender is None:
        pytest.skip("blender is not installed (Debian: apt-get install blender)")
    skeleton, bow, path, hands = played
    out = tmp_path / "imported.json"
    done = subprocess.run([blender, "-b", "--factory-startup", "--python-expr", BLENDER_SCRIPT,
                           "--", str(path), str(out)], capture_output=True, text=True,
                          timeout=300)
    assert done.returncode == 0 and out.is_file(), done.stdout[-2000:] + done.stderr[-2000:]
    imported = json.loads(out.read_text())
    fingers = [name for hand in hands for name in hand.names]
    assert sorted(imported["bones"]) == sorted(list(JOINT_NAMES) + [BOW_JOINT] + fingers)
    assert imported["frames"] == len(skeleton.joints)
    wrist = np.array(imported["heads"]["right_wrist"])
    assert wrist.shape == (len(skeleton.joints), 3)
    assert np.abs(wrist - skeleton.joints[:, JOINT_NAMES.index("right_wrist")]).max() < 0.001
    frog = np.array(imported["heads"][BOW_JOINT])
    assert np.abs(frog - bow.ends[:, 0]).max() < 0.001
    for hand in hands:
        for k, name in enumerate(hand.names):
            head = np.array(imported["heads"][name])
            assert np.abs(head - hand.positions[:, k]).max() < 0.001, name
