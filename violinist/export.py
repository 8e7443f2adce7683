"""Skeleton exports for animation tools: ``.npz`` (the project's format), ``.json`` and ``.bvh``.

``.npz`` and ``.json`` carry the sequence's per-frame annotations beside ``joints`` (for the
notes and score sources the performer's plan: string, double stop, bow direction, bow
position, bow speed, sounding, pitch, finger position, left-hand string; as ``violinist
synth`` writes them); ``.bvh`` holds the 15 joints and, when a :class:`BowTrack` is given,
the bow: a joint ``bow`` at the stick's frog end, its End Site at the stick's tip, turning as
the MuJoCo bow body turns, under the segment that holds it (the bow hand's fingers,
``r_fingers``, when the right hand's track is given) or else under ``right_wrist`` (the 15
joints' positions are unchanged by it; only ``right_wrist``, a leaf before, now turns toward
the frog); and, for each
:class:`violinist.sim.hands.HandTrack`, every body a hinge joint moves under the hand (the
left hand's finger and thumb segments, named as their MuJoCo bodies: ``l_index_proximal``,
``l_index_middle``, ``l_index_distal`` ..) as joints under the wrist, each turning as its body
(the wrist then turns as the hand body), the fingertips as End Sites; the right hand's
thumb segments and its fingers' segment ``r_fingers`` the same way. ``.npz`` and ``.json``
keep the 15 joints only.

BVH: the 15-joint hierarchy of violinist.models.skeleton (root ``hip`` with position channels, every
other joint with ZXY Euler rotations in degrees), offsets from the sequence's mean bone lengths and
the directions of its first frame, one motion frame per skeleton frame (1/30 s). Rotations are
solved from the joint positions: each joint's world rotation is the best rigid rotation
(Kabsch) that carries its rest child offsets onto the posed ones; a joint with one child takes
the smallest rotation from its parent's frame. For a rigid body (the simulated violinist) the
BVH's forward kinematics gives the skeleton back to well under a millimetre.
"""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from violinist.models.errors import ViolinistError
from violinist.models.io import atomic_path
from violinist.models.skeleton import (JOINT_INDEX, JOINT_NAMES, NUM_JOINTS, PARENTS,
                                       SkeletonSequence, bone_lengths)
from violinist.sim.hands import HandTrack

EXPORT_FORMATS = (".npz", ".json", ".bvh")
_CHILDREN: tuple[tuple[int, ...], ...] = tuple(
    tuple(c for c, p in enumerate(PARENTS) if p == j) for j in range(NUM_JOINTS))
_BVH_SCALE = 100.0
"""BVH files are written in centimetres (what most animation tools assume)."""


BOW_JOINT = "bow"
"""Name of the bow's joint in the BVH (a child of :data:`BOW_PARENT`)."""
BOW_PARENT = "right_wrist"


class ExportError(ViolinistError):
    """An export path with an unknown extension or an unwritable destination."""


@dataclass(frozen=True, eq=False)
class BowTrack:
    """The bow as a rigid track: ``ends`` (T, 2, 3) metres, the stick's frog end and tip, and
    ``rotations`` (T, 3, 3), the bow body's world rotation (e.g. from
    :func:`violinist.sim.bow.stick_track`); ``holder``, the body the bow hangs from (e.g. the
    bow hand's fingers, :func:`violinist.sim.bow.bow_holder`): where a hand track has that
    segment, the BVH's bow joint hangs from it, else from the wrist."""

    ends: np.ndarray
    rotations: np.ndarray
    holder: str = ""

    def __post_init__(self) -> None:
        ends, rotations = np.asarray(self.ends), np.asarray(self.rotations)
        if ends.ndim != 3 or ends.shape[1:] != (2, 3) or rotations.shape != (len(ends), 3, 3):
            raise ExportError(f"a bow track needs ends (T, 2, 3) and rotations (T, 3, 3), got "
                              f"{ends.shape} and {rotations.shape}")
        if not (np.all(np.isfinite(ends)) and np.all(np.isfinite(rotations))):
            raise ExportError("the bow track contains NaN or inf")


def write_text_atomic(path: Path, text: str) -> None:
    """Write ``text`` (UTF-8) to a temporary name beside ``path``, then rename it (a failed
    write: WriteError naming the file, nothing left behind)."""
    path = Path(path)
    if not path.parent.is_dir():
        raise ExportError(f"output folder does not exist: {path.parent}")
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")


def export_skeleton(sequence: SkeletonSequence, path: str | os.PathLike, *,
                    bow: BowTrack | None = None, hands: Sequence[HandTrack] = ()) -> Path:
    """Write ``sequence`` to ``path``; the format follows the extension (.npz, .json, .bvh).
    ``bow`` (its frames those of ``sequence``) goes into a ``.bvh`` as the joint ``bow``,
    ``hands`` (:func:`violinist.sim.hands.hand_tracks`) as the fingers' joints."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in EXPORT_FORMATS:
        raise ExportError(f"unknown export format {suffix!r}: use one of {', '.join(EXPORT_FORMATS)}")
    if not path.parent.is_dir():
        raise ExportError(f"output folder does not exist: {path.parent}")
    if not os.access(path.parent, os.W_OK):
        raise ExportError(f"output folder is not writable: {path.parent}")
    if suffix == ".npz":
        sequence.save(path)
    elif suffix == ".json":
        write_text_atomic(path, to_json(sequence))
    else:
        write_text_atomic(path, to_bvh(sequence, bow=bow, hands=hands))
    return path


def to_json(sequence: SkeletonSequence) -> str:
    """JSON: ``{"fps", "joint_names", "units": "m", "joints": [[[x,y,z] x 15] x T]}``, plus
    ``"annotations": {name: [value x T]}`` when the sequence has per-frame annotations (the
    performer's plan: string, bow direction, bow position, sounding, pitch, ...)."""
    doc = {
        "fps": sequence.fps,
        "units": "m",
        "axes": "z up, facing -y",
        "joint_names": list(JOINT_NAMES),
        "parents": list(PARENTS),
        "joints": np.round(sequence.joints.astype(np.float64), 6).tolist(),
    }
    if sequence.annotations:
        doc["annotations"] = {name: _json_values(value)
                              for name, value in sequence.annotations.items()}
    return json.dumps(doc, separators=(",", ":"))


def _json_values(value: np.ndarray) -> list:
    """Per-frame values as JSON lists: booleans and integers as they are, floats to 6 places."""
    value = np.asarray(value)
    if np.issubdtype(value.dtype, np.floating):
        return np.round(value.astype(np.float64), 6).tolist()
    return value.tolist()


# ----------------------------------------------------------------------------- rotations


def _kabsch(rest: np.ndarray, posed: np.ndarray) -> np.ndarray:
    """Rotation R (3,3) minimising sum |R rest_i - posed_i|^2 over rows (k,3)."""
    h = rest.T @ posed
    u, _, vt = np.linalg.svd(h)
    d = np.sign(np.linalg.det(vt.T @ u.T)) or 1.0
    return vt.T @ np.diag([1.0, 1.0, d]) @ u.T


def _swing(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Smallest rotation (3,3) taking direction a onto direction b."""
    a = a / np.linalg.norm(a)
    b = b / np.linalg.norm(b)
    v = np.cross(a, b)
    c = float(np.dot(a, b))
    if c < -1 + 1e-9:  # opposite: rotate pi about any axis perpendicular to a
        axis = np.cross(a, [1.0, 0, 0])
        if np.linalg.norm(axis) < 1e-6:
            axis = np.cross(a, [0, 1.0, 0])
        axis /= np.linalg.norm(axis)
        return 2 * np.outer(axis, axis) - np.eye(3)
    vx = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    return np.eye(3) + vx + vx @ vx / (1 + c)


def _euler_zxy(r: np.ndarray) -> np.ndarray:
    """R = Rz(a) Rx(b) Ry(c) -> (a, b, c) degrees (BVH channel order Zrotation Xrotation Yrotation)."""
    b = np.arcsin(np.clip(r[2, 1], -1.0, 1.0))
    if abs(r[2, 1]) < 1 - 1e-9:
        a = np.arctan2(-r[0, 1], r[1, 1])
        c = np.arctan2(-r[2, 0], r[2, 2])
    else:  # gimbal lock: put everything in a
        a = np.arctan2(r[1, 0], r[0, 0])
        c = 0.0
    return np.degrees([a, b, c])


def _rot_zxy(angles_deg: np.ndarray) -> np.ndarray:
    a, b, c = np.radians(angles_deg)
    rz = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])
    rx = np.array([[1, 0, 0], [0, np.cos(b), -np.sin(b)], [0, np.sin(b), np.cos(b)]])
    ry = np.array([[np.cos(c), 0, np.sin(c)], [0, 1, 0], [-np.sin(c), 0, np.cos(c)]])
    return rz @ rx @ ry


def _rest_offsets(joints: np.ndarray) -> np.ndarray:
    """(15,3) offsets of each joint from its parent: first frame's directions, mean lengths."""
    lengths = bone_lengths(joints).mean(axis=0)
    offsets = np.zeros((NUM_JOINTS, 3))
    bone = 0
    for child, parent in enumerate(PARENTS):
        if parent < 0:
            continue
        d = joints[0, child] - joints[0, parent]
        offsets[child] = d / max(np.linalg.norm(d), 1e-9) * lengths[bone]
        bone += 1
    return offsets


def _world_rotations(joints: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """(T,15,3,3) world rotation of each joint's frame for every frame."""
    T = len(joints)
    rots = np.tile(np.eye(3), (T, NUM_JOINTS, 1, 1))
    for t in range(T):
        for j in range(NUM_JOINTS):
            kids = _CHILDREN[j]
            parent_r = rots[t, PARENTS[j]] if PARENTS[j] >= 0 else np.eye(3)
            if not kids:
                rots[t, j] = parent_r
            elif len(kids) == 1:
                k = kids[0]
                rest = parent_r @ offsets[k]
                rots[t, j] = _swing(rest, joints[t, k] - joints[t, j]) @ parent_r
            else:
                rest = offsets[list(kids)]
                posed = joints[t, list(kids)] - joints[t, j]
                rots[t, j] = _kabsch(rest, posed)
    return rots


def to_bvh(sequence: SkeletonSequence, *, bow: BowTrack | None = None,
           hands: Sequence[HandTrack] = ()) -> str:
    """BVH text of the sequence (centimetres, ZXY Euler degrees, frame time 1/fps), with the
    bow's joint when ``bow`` is given and the hands' jointed segments (fingers, thumb) under
    their wrists for each of ``hands`` (see the module's docstring)."""
    joints = sequence.joints.astype(np.float64)
    offsets = _rest_offsets(joints)
    rots = _world_rotations(joints, offsets)
    wrist = JOINT_INDEX[BOW_PARENT]
    if bow is not None:
        ends = np.asarray(bow.ends, dtype=np.float64)
        turns = np.asarray(bow.rotations, dtype=np.float64)
        if len(ends) != len(joints):
            raise ExportError(f"the bow track has {len(ends)} frames, the skeleton "
                              f"{len(joints)}")
        bow_offset = ends[0, 0] - joints[0, wrist]
        stick = ends[0, 1] - ends[0, 0]
        # The wrist, a leaf of the skeleton, turns toward the frog; the bow turns as its body.
        bow_world = turns @ turns[0].T
        for t in range(len(joints)):
            parent_r = rots[t, PARENTS[wrist]]
            rots[t, wrist] = _swing(parent_r @ bow_offset, ends[t, 0] - joints[t, wrist]) \
                @ parent_r
    holder: tuple[int, int] | None = None  # (wrist, segment) the bow hangs from
    by_wrist: dict[int, tuple[HandTrack, np.ndarray]] = {}
    for hand in hands:
        if len(hand.rotations) != len(joints):
            raise ExportError(f"the {hand.joint} hand track has {len(hand.rotations)} frames, "
                              f"the skeleton {len(joints)}")
        w = JOINT_INDEX[hand.joint]
        # A wrist is a leaf of the skeleton: it turns as its hand body (relative to frame 0),
        # and each segment as its body.
        rots[:, w] = hand.rotations @ hand.rotations[0].T
        by_wrist[w] = (hand, hand.segment_rotations @ np.swapaxes(hand.segment_rotations[:1],
                                                                  -1, -2))
        if bow is not None and w == wrist and bow.holder in hand.names:
            k = hand.names.index(bow.holder)
            holder = (w, k)
            bow_offset = ends[0, 0] - hand.positions[0, k]
    lines = ["HIERARCHY"]
    nodes: list[tuple] = []  # file order: ("joint", j) | ("bow",) | ("segment", wrist, k)

    def end_site(pad: str, offset: np.ndarray) -> None:
        off = offset * _BVH_SCALE
        lines.append(f"{pad}  End Site")
        lines.append(f"{pad}  {{")
        lines.append(f"{pad}    OFFSET {off[0]:.6f} {off[1]:.6f} {off[2]:.6f}")
        lines.append(f"{pad}  }}")

    def emit(name: str, offset: np.ndarray, root: bool, depth: int, node: tuple, body) -> None:
        pad = "  " * depth
        nodes.append(node)
        lines.append(f"{pad}{'ROOT' if root else 'JOINT'} {name}")
        lines.append(f"{pad}{{")
        off = offset * _BVH_SCALE
        lines.append(f"{pad}  OFFSET {off[0]:.6f} {off[1]:.6f} {off[2]:.6f}")
        if root:
            lines.append(f"{pad}  CHANNELS 6 Xposition Yposition Zposition "
                         "Zrotation Xrotation Yrotation")
        else:
            lines.append(f"{pad}  CHANNELS 3 Zrotation Xrotation Yrotation")
        body(pad, depth)
        lines.append(f"{pad}}}")

    def emit_segment(w: int, k: int, depth: int) -> None:
        hand = by_wrist[w][0]
        parent = hand.parents[k]
        start = joints[0, w] if parent < 0 else hand.positions[0, parent]
        kids = [c for c, p in enumerate(hand.parents) if p == k]

        def body(pad: str, depth: int) -> None:
            for c in kids:
                emit_segment(w, c, depth + 1)
            if holder == (w, k):
                emit(BOW_JOINT, bow_offset, False, depth + 1, ("bow",),
                     lambda p, _: end_site(p, stick))
            elif not kids:
                end_site(pad, hand.ends[0, k] - hand.positions[0, k])

        emit(hand.names[k], hand.positions[0, k] - start, False, depth, ("segment", w, k), body)

    def emit_joint(j: int, depth: int) -> None:
        def body(pad: str, depth: int) -> None:
            for k in _CHILDREN[j]:
                emit_joint(k, depth + 1)
            if j == wrist and bow is not None and holder is None:
                emit(BOW_JOINT, bow_offset, False, depth + 1, ("bow",),
                     lambda p, _: end_site(p, stick))
            if j in by_wrist:
                for k, parent in enumerate(by_wrist[j][0].parents):
                    if parent < 0:
                        emit_segment(j, k, depth + 1)
            if not _CHILDREN[j] and not (j == wrist and bow is not None) and j not in by_wrist:
                end_site(pad, np.zeros(3))

        emit(JOINT_NAMES[j], offsets[j], PARENTS[j] < 0, depth, ("joint", j), body)

    emit_joint(0, 0)
    lines.append("MOTION")
    lines.append(f"Frames: {len(joints)}")
    lines.append(f"Frame Time: {1.0 / sequence.fps:.8f}")
    for t in range(len(joints)):
        values = list(joints[t, 0] * _BVH_SCALE)
        for node in nodes:
            if node[0] == "joint":
                j = node[1]
                parent_r = rots[t, PARENTS[j]] if PARENTS[j] >= 0 else np.eye(3)
                local = parent_r.T @ rots[t, j]
            elif node[0] == "bow":
                parent_r = (rots[t, wrist] if holder is None
                            else by_wrist[holder[0]][1][t, holder[1]])
                local = parent_r.T @ bow_world[t]
            else:
                _, w, k = node
                hand, segment_r = by_wrist[w]
                parent = hand.parents[k]
                parent_r = rots[t, w] if parent < 0 else segment_r[t, parent]
                local = parent_r.T @ segment_r[t, k]
            values.extend(_euler_zxy(local))
        lines.append(" ".join(f"{v:.6f}" for v in values))
    return "\n".join(lines) + "\n"


def _bvh_order() -> list[int]:
    """Joints in the depth-first order their channels appear in the file."""
    order: list[int] = []

    def walk(j: int) -> None:
        order.append(j)
        for k in _CHILDREN[j]:
            walk(k)

    walk(0)
    return order


def read_bvh(path: str | os.PathLike) -> SkeletonSequence:
    """Parse a BVH written by :func:`to_bvh` and run its forward kinematics -> (T,15,3) metres."""
    positions, fps = bvh_positions(path)
    ordered = np.stack([positions[n] for n in JOINT_NAMES], axis=1)
    return SkeletonSequence(joints=ordered.astype(np.float32), fps=fps)


def bvh_positions(path: str | os.PathLike) -> tuple[dict[str, np.ndarray], float]:
    """Forward kinematics of a BVH written by :func:`to_bvh`: every joint's world positions
    (T, 3) metres by name (the bow's too, and ``<joint>/end`` for each End Site), and fps."""
    text = Path(path).read_text(encoding="utf-8").split()
    names: list[str] = []
    parents: list[int] = []
    offsets: list[np.ndarray] = []
    stack: list[int] = []
    end_offsets: dict[int, np.ndarray] = {}
    i = 0
    in_end = False
    while text[i] != "MOTION":
        tok = text[i]
        if tok in ("ROOT", "JOINT"):
            names.append(text[i + 1])
            parents.append(stack[-1] if stack else -1)
            i += 2
            continue
        if tok == "End":
            in_end = True
            i += 2
            continue
        if tok == "{":
            if not in_end:
                stack.append(len(names) - 1)
        elif tok == "}":
            if in_end:
                in_end = False
            else:
                stack.pop()
        elif tok == "OFFSET":
            value = np.array([float(x) for x in text[i + 1:i + 4]]) / _BVH_SCALE
            if in_end:
                end_offsets[len(names) - 1] = value
            else:
                offsets.append(value)
            i += 4
            continue
        elif tok == "CHANNELS":
            i += 2 + int(text[i + 1])
            continue
        i += 1
    n_frames = int(text[i + 2])
    fps = 1.0 / float(text[i + 5])
    values = np.array([float(x) for x in text[i + 6:]]).reshape(n_frames, -1)
    joints = np.zeros((n_frames, len(names), 3))
    ends = {k: np.zeros((n_frames, 3)) for k in end_offsets}
    for t in range(n_frames):
        world_r: dict[int, np.ndarray] = {}
        col = 3
        for k in range(len(names)):  # names are in file (depth-first) order
            local = _rot_zxy(values[t, col:col + 3])
            col += 3
            if parents[k] < 0:
                joints[t, k] = values[t, :3] / _BVH_SCALE
                world_r[k] = local
            else:
                p = parents[k]
                joints[t, k] = joints[t, p] + world_r[p] @ offsets[k]
                world_r[k] = world_r[p] @ local
            if k in ends:
                ends[k][t] = joints[t, k] + world_r[k] @ end_offsets[k]
    positions = {n: joints[:, k] for k, n in enumerate(names)}
    positions.update({f"{names[k]}/end": v for k, v in ends.items()})
    return positions, fps
