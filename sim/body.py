"""The MuJoCo violinist body: loading (optionally rescaled), joint sets and forward kinematics.

The model ships as ``assets/violinist/violinist.xml`` (the body, violin and bow) and
``scene.xml`` (floor, lights, cameras). One site per skeleton joint, named as in
:data:`violinist.models.skeleton.JOINT_NAMES`, turns any pose into the project's ``(15, 3)``
skeleton. Every skeleton bone joins two sites that stay a fixed distance apart in every pose (each
child joint site sits on the pivot of the joints that move it), so a read skeleton keeps its
bone lengths exactly.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, fields

import numpy as np

import violinist.sim  # noqa: F401  (sets MUJOCO_GL before mujoco is imported)
import mujoco

import violinist.assets
from violinist.models.errors import SkeletonError, ViolinistError
from violinist.models.skeleton import BONES, JOINT_NAMES, NUM_JOINTS, bone_lengths, validate_joints
from violinist.sim.mjcf import named_id

MODEL_FILE = "violinist.xml"
SCENE_FILE = "scene.xml"

PHYSICS_TIMESTEP = 1.0 / 600.0
"""Seconds per physics step (the model's ``<option timestep>``)."""

TORSO_JOINTS: tuple[str, ...] = (
    "spine_flex", "spine_bend", "spine_twist", "neck_flex", "neck_tilt", "neck_turn",
)
RIGHT_ARM_JOINTS: tuple[str, ...] = (
    "r_shoulder_flex", "r_shoulder_abd", "r_shoulder_rot", "r_elbow_flex", "r_forearm_pro",
    "r_wrist_flex", "r_wrist_dev",
)
LEFT_ARM_JOINTS: tuple[str, ...] = tuple("l_" + name[2:] for name in RIGHT_ARM_JOINTS)
ALL_JOINTS: tuple[str, ...] = TORSO_JOINTS + RIGHT_ARM_JOINTS + LEFT_ARM_JOINTS
"""The skeleton's joints: torso and both arms (the hands' finger joints are not among them)."""
LEFT_FINGERS: tuple[str, ...] = ("index", "middle", "ring", "little")
"""The left hand's stopping fingers, 1 to 4."""
FINGER_JOINT_KINDS: tuple[str, ...] = ("mcp", "abd", "pip", "dip")
"""Each finger's joints: MCP flexion and abduction, PIP and DIP flexion."""
LEFT_FINGER_JOINTS: tuple[tuple[str, ...], ...] = tuple(
    tuple(f"l_{finger}_{kind}" for kind in FINGER_JOINT_KINDS) for finger in LEFT_FINGERS)
"""The joints of finger 1..4, per finger."""
LEFT_FINGER_TIPS: tuple[str, ...] = tuple(f"left_{finger}_tip" for finger in LEFT_FINGERS)
"""Fingertip sites of finger 1..4 (the pad that stops the string)."""
LEFT_THUMB_JOINTS: tuple[str, ...] = ("l_thumb_cmc", "l_thumb_mcp", "l_thumb_ip")
"""The left thumb's joints, from the wrist out."""

GEOM_PARTS: tuple[str, ...] = ("torso", "left_arm", "right_arm", "bow", "violin", "string")
"""Prefixes of geom names: every geom's name starts with its part (``right_arm_forearm``)."""
HAND_DIGITS: tuple[str, ...] = LEFT_FINGERS + ("thumb",)
"""The digits of either hand; a phalanx geom is named ``<side>_arm_<digit>_<phalanx>``."""
PHALANGES: tuple[str, ...] = ("metacarpal", "proximal", "middle", "distal")
"""The bones of a digit that carry a geom (the thumb's metacarpal, proximal and distal)."""

HOME_KEY = "home"
BOW_BODY = "bow"
"""The bow's body, held in the right hand's fingers."""


class BodyError(ViolinistError):
    """The body model cannot be loaded, scaled or queried (unknown name, bad scale)."""


def is_digit_geom(name: str) -> bool:
    """True for the geom of a finger's or a thumb's phalanx, of either hand
    (``left_arm_index_distal``, ``right_arm_thumb_metacarpal``)."""
    for side in ("left_arm", "right_arm"):
        if name.startswith(side + "_"):
            digit, _, phalanx = name[len(side) + 1:].partition("_")
            return digit in HAND_DIGITS and phalanx in PHALANGES
    return False


def geom_part(name: str) -> str:
    """The part a geom belongs to, from its name prefix; ``""`` for scene geoms (floor)."""
    for part in GEOM_PARTS:
        if name == part or name.startswith(part + "_"):
            return part
    return ""


@dataclass(frozen=True)
class BodyScale:
    """Segment lengths of the body in metres: one per skeleton bone, plus the hand.

    Field order follows :data:`violinist.models.skeleton.BONES` (so :meth:`bone_lengths` lines up
    with :func:`violinist.models.skeleton.bone_lengths`); ``hand`` (wrist to the middle fingertip,
    fingers straight) is not a skeleton bone and only scales the hands' geometry.
    """

    right_hip: float        # hip - right_hip
    right_thigh: float      # right_hip - right_knee
    left_hip: float         # hip - left_hip
    left_thigh: float       # left_hip - left_knee
    spine: float            # hip - spine
    thorax: float           # spine - thorax
    neck: float             # thorax - neck (nose)
    head: float             # neck (nose) - head
    left_clavicle: float    # thorax - left_shoulder
    left_upper_arm: float   # left_shoulder - left_elbow
    left_forearm: float     # left_elbow - left_wrist
    right_clavicle: float   # thorax - right_shoulder
    right_upper_arm: float  # right_shoulder - right_elbow
    right_forearm: float    # right_elbow - right_wrist
    hand: float             # wrist - middle fingertip, fingers straight

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if not np.isfinite(value) or not MIN_SEGMENT <= value <= MAX_SEGMENT:
                raise BodyError(
                    f"segment {f.name} = {value!r} m is outside {MIN_SEGMENT}..{MAX_SEGMENT} m")

    def bone_lengths(self) -> np.ndarray:
        """The 14 skeleton bone lengths, (14,) metres, in BONES order."""
        return np.array([getattr(self, f.name) for f in fields(self)[:len(BONES)]])

    @classmethod
    def from_bone_lengths(cls, lengths: np.ndarray, hand: float) -> "BodyScale":
        """Build from 14 bone lengths (BONES order) and a hand length, metres."""
        lengths = np.asarray(lengths, dtype=np.float64).reshape(-1)
        if lengths.shape != (len(BONES),):
            raise BodyError(f"need {len(BONES)} bone lengths, got {lengths.shape}")
        names = [f.name for f in fields(cls)]
        return cls(**dict(zip(names, (float(v) for v in lengths))), hand=float(hand))

    @classmethod
    def of(cls, model: mujoco.MjModel) -> "BodyScale":
        """Measure a compiled body: its bone lengths and its hand length (wrist to the left
        middle fingertip) at the zero pose, where the fingers are straight."""
        data = mujoco.MjData(model)
        mujoco.mj_kinematics(model, data)
        ids = [_site_id(model, name) for name in JOINT_NAMES]
        joints = data.site_xpos[ids][None]
        wrist = data.site_xpos[_site_id(model, "left_wrist")]
        finger = data.site_xpos[_site_id(model, LEFT_FINGER_TIPS[1])]
        return cls.from_bone_lengths(bone_lengths(joints)[0],
                                     hand=float(np.linalg.norm(finger - wrist)))


MIN_SEGMENT = 0.01
"""Shortest accepted segment (m): anything shorter is a broken skeleton, not a body."""
MAX_SEGMENT = 1.0
"""Longest accepted segment (m)."""


def calibrate(joints: np.ndarray) -> BodyScale:
    """Body segment lengths that match a skeleton's mean bone lengths.

    ``joints`` is (T, 15, 3) metres. The hand, which the skeleton does not measure, keeps the
    shipped body's hand-to-forearm ratio (Winter: 0.108 H / 0.146 H).
    """
    joints = validate_joints(joints)
    mean = bone_lengths(joints.astype(np.float64)).mean(axis=0)
    if np.any(mean < MIN_SEGMENT):
        short = [f"{JOINT_NAMES[p]}-{JOINT_NAMES[c]}" for (p, c), m in zip(BONES, mean)
                 if m < MIN_SEGMENT]
        raise SkeletonError(f"skeleton has degenerate bones (shorter than 1 cm): {short}")
    shipped = BodyScale.of(load_model(scene=False))
    forearm = 0.5 * (mean[_bone("left_elbow")] + mean[_bone("right_elbow")])
    shipped_forearm = 0.5 * (shipped.left_forearm + shipped.right_forearm)
    return BodyScale.from_bone_lengths(mean, hand=shipped.hand * forearm / shipped_forearm)


def load_model(*, scene: bool = True, scale: BodyScale | None = None) -> mujoco.MjModel:
    """Compile the shipped violinist (with its scene by default), rescaled when ``scale`` is given."""
    path = violinist.assets.path("violinist", SCENE_FILE if scene else MODEL_FILE)
    if not path.is_file():
        raise BodyError(f"model file missing: {path}")
    try:
        if scale is None:
            return mujoco.MjModel.from_xml_path(str(path))
        spec = mujoco.MjSpec.from_file(str(path))
        current = BodyScale.of(spec.compile())
        _apply_scale(spec, current, scale)
        return spec.compile()
    except ValueError as exc:  # mujoco reports XML and compile errors as ValueError
        raise BodyError(f"cannot compile {path.name}: {str(exc).splitlines()[0]}") from None


class Violinist:
    """A compiled body with its MjData and typed accessors by name.

    ``skeleton`` and ``skeleton_sequence`` run forward kinematics in this object's own
    ``data`` (they overwrite its qpos); use a separate MjData for simulation.
    """

    def __init__(self, model: mujoco.MjModel | None = None, *,
                 scale: BodyScale | None = None) -> None:
        if model is not None and scale is not None:
            raise BodyError("give a model or a scale, not both")
        self.model: mujoco.MjModel = model if model is not None else load_model(scale=scale)
        self.data = mujoco.MjData(self.model)
        self.skeleton_site_ids: np.ndarray = self.site_ids(JOINT_NAMES)
        """Site id of each skeleton joint, (15,) in JOINT_NAMES order."""

    # --- names -> indices -------------------------------------------------------------
    def joint_id(self, name: str) -> int:
        return _named_id(self.model, mujoco.mjtObj.mjOBJ_JOINT, name)

    def qpos_address(self, name: str) -> int:
        """Index into qpos of a named (hinge) joint."""
        return int(self.model.jnt_qposadr[self.joint_id(name)])

    def qpos_addresses(self, names: Sequence[str]) -> np.ndarray:
        """(len(names),) int indices into qpos."""
        return np.array([self.qpos_address(n) for n in names], dtype=int)

    def dof_addresses(self, names: Sequence[str]) -> np.ndarray:
        """(len(names),) int indices into qvel / the Jacobian's columns."""
        return np.array([self.model.jnt_dofadr[self.joint_id(n)] for n in names], dtype=int)

    def joint_range(self, name: str) -> np.ndarray:
        """(2,) radians: the joint's lower and upper limit."""
        return self.model.jnt_range[self.joint_id(name)].copy()

    def joint_ranges(self, names: Sequence[str]) -> np.ndarray:
        """(len(names), 2) radians."""
        return np.array([self.joint_range(n) for n in names])

    def actuator_id(self, name: str) -> int:
        return _named_id(self.model, mujoco.mjtObj.mjOBJ_ACTUATOR, name)

    def actuator_ids(self, names: Sequence[str]) -> np.ndarray:
        return np.array([self.actuator_id(n) for n in names], dtype=int)

    def site_id(self, name: str) -> int:
        return _site_id(self.model, name)

    def site_ids(self, names: Sequence[str]) -> np.ndarray:
        return np.array([self.site_id(n) for n in names], dtype=int)

    def body_id(self, name: str) -> int:
        return _named_id(self.model, mujoco.mjtObj.mjOBJ_BODY, name)

    # --- poses --------------------------------------------------------------------------
    def home_qpos(self) -> np.ndarray:
        """(nq,) the ``home`` keyframe: playing position, bow on the A string at mid-bow."""
        return self.model.key(HOME_KEY).qpos.copy()

    def home_ctrl(self) -> np.ndarray:
        """(nu,) actuator targets that hold the home pose."""
        return self.model.key(HOME_KEY).ctrl.copy()

    def forward(self, qpos: np.ndarray) -> mujoco.MjData:
        """Set ``data.qpos`` and run mj_kinematics; returns this object's data."""
        qpos = np.asarray(qpos, dtype=np.float64)
        if qpos.shape != (self.model.nq,):
            raise BodyError(f"qpos must have shape ({self.model.nq},), got {qpos.shape}")
        self.data.qpos[:] = qpos
        mujoco.mj_kinematics(self.model, self.data)
        return self.data

    def site_positions(self, qpos: np.ndarray, names: Sequence[str]) -> np.ndarray:
        """(len(names), 3) world positions of named sites in pose ``qpos``."""
        self.forward(qpos)
        return self.data.site_xpos[self.site_ids(names)].copy()

    def skeleton(self, qpos: np.ndarray) -> np.ndarray:
        """(15, 3) float32 metres: the skeleton joints of pose ``qpos`` (nq,)."""
        self.forward(qpos)
        return self.data.site_xpos[self.skeleton_site_ids].astype(np.float32)

    def skeleton_sequence(self, qpos: np.ndarray) -> np.ndarray:
        """(T, 15, 3) float32 metres from poses (T, nq)."""
        qpos = np.asarray(qpos, dtype=np.float64)
        if qpos.ndim != 2 or qpos.shape[1] != self.model.nq:
            raise BodyError(f"qpos must have shape (T, {self.model.nq}), got {qpos.shape}")
        out = np.empty((len(qpos), NUM_JOINTS, 3), dtype=np.float32)
        for t, q in enumerate(qpos):
            self.data.qpos[:] = q
            mujoco.mj_kinematics(self.model, self.data)
            out[t] = self.data.site_xpos[self.skeleton_site_ids]
        return out


# --- helpers ------------------------------------------------------------------------------
def _named_id(model: mujoco.MjModel, kind: mujoco.mjtObj, name: str) -> int:
    return named_id(model, kind, name, BodyError)


def _site_id(model: mujoco.MjModel, name: str) -> int:
    return _named_id(model, mujoco.mjtObj.mjOBJ_SITE, name)


def _bone(child: str) -> int:
    """Index into BONES of the bone ending at joint ``child``."""
    c = JOINT_NAMES.index(child)
    return next(i for i, (_, cc) in enumerate(BONES) if cc == c)


def _scale_point(p: np.ndarray, factors: np.ndarray) -> np.ndarray:
    return np.asarray(p, dtype=np.float64) * factors


def _stretch_contents(body: "mujoco.MjsBody", factors: np.ndarray, *,
                      keep_sites: Sequence[str] = ()) -> None:
    """Scale, in ``body``'s own frame, the positions of its geoms, sites, child bodies and
    centre of mass by per-axis ``factors`` (3,). Radii are kept; box and ellipsoid half-sizes
    of unrotated geoms stretch with the axes."""
    factors = np.asarray(factors, dtype=np.float64)
    for geom in body.geoms:
        if not np.isnan(geom.fromto[0]):
            ft = np.asarray(geom.fromto, dtype=np.float64).copy()
            geom.fromto = np.concatenate([ft[:3] * factors, ft[3:] * factors])
        geom.pos = _scale_point(geom.pos, factors)
        if geom.type in (mujoco.mjtGeom.mjGEOM_BOX, mujoco.mjtGeom.mjGEOM_ELLIPSOID) \
                and np.allclose(geom.quat, [1, 0, 0, 0]):
            geom.size = np.asarray(geom.size, dtype=np.float64) * factors
    for site in body.sites:
        if site.name not in keep_sites:
            site.pos = _scale_point(site.pos, factors)
    for child in body.bodies:
        child.pos = _scale_point(child.pos, factors)
    body.ipos = _scale_point(body.ipos, factors)


def _apply_scale(spec: mujoco.MjSpec, current: BodyScale, target: BodyScale) -> None:
    """Edit ``spec`` (a violinist with segment lengths ``current``) to segment lengths ``target``."""
    ratio = {f.name: getattr(target, f.name) / getattr(current, f.name) for f in fields(target)}

    # Legs: x by the hip width and z below the hips by the thigh length, per side; the
    # pelvis rises or sinks with the mean leg so the feet stay on the floor.
    pelvis = spec.body("pelvis")
    side_factors = {
        -1: np.array([ratio["right_hip"], 1.0, ratio["right_thigh"]]),
        +1: np.array([ratio["left_hip"], 1.0, ratio["left_thigh"]]),
    }

    def leg_point(p: np.ndarray) -> np.ndarray:
        p = np.asarray(p, dtype=np.float64)
        if abs(p[0]) < 1e-9 or p[2] > 1e-9:
            return p
        return p * side_factors[int(np.sign(p[0]))]

    for geom in pelvis.geoms:
        if geom.name.startswith("torso_pelvis") or geom.name.startswith("torso_abdomen"):
            continue
        if not np.isnan(geom.fromto[0]):
            ft = np.asarray(geom.fromto, dtype=np.float64).copy()
            geom.fromto = np.concatenate([leg_point(ft[:3]), leg_point(ft[3:])])
        else:
            geom.pos = leg_point(geom.pos)
    for site in pelvis.sites:
        site.pos = leg_point(site.pos)
    legs = 0.5 * (ratio["right_thigh"] + ratio["left_thigh"])
    pelvis.pos = np.asarray(pelvis.pos, dtype=np.float64) * np.array([1.0, 1.0, legs])

    def set_length(element, length: float) -> None:
        pos = np.asarray(element.pos, dtype=np.float64)
        element.pos = pos * (length / np.linalg.norm(pos))

    set_length(spec.body("spine"), target.spine)
    set_length(spec.body("thorax"), target.thorax)

    # Thorax -> nose: the neck turns about the thorax joint, so the bone is the head body's
    # offset plus the nose site's; scale the head uniformly, then place its top.
    head = spec.body("head")
    nose = spec.site("neck")
    top = spec.site("head")
    neck_vec = np.asarray(head.pos) + np.asarray(nose.pos)
    a = target.neck / np.linalg.norm(neck_vec)
    head.pos = np.asarray(head.pos, dtype=np.float64) * a
    _stretch_contents(head, np.full(3, a))
    nose_pos = np.asarray(nose.pos, dtype=np.float64)
    up = np.asarray(top.pos, dtype=np.float64) - nose_pos
    top.pos = nose_pos + up * (target.head / np.linalg.norm(up))

    for side in ("r", "l"):
        long_side = "right" if side == "r" else "left"
        set_length(spec.body(f"{side}_upper_arm"), getattr(target, f"{long_side}_clavicle"))
        _stretch_contents(spec.body(f"{side}_upper_arm"),
                          np.array([1.0, 1.0, ratio[f"{long_side}_upper_arm"]]))
        _stretch_contents(spec.body(f"{side}_forearm"),
                          np.array([1.0, 1.0, ratio[f"{long_side}_forearm"]]))
        _stretch_contents(spec.body(f"{side}_hand"), np.full(3, ratio["hand"]))
        # The fingers' and the thumb's segments scale with the hand; the bow they hold
        # does not (its place in the fingers does).
        stack = list(spec.body(f"{side}_hand").bodies)
        while stack:
            child = stack.pop()
            if child.name == BOW_BODY:
                continue
            _stretch_contents(child, np.full(3, ratio["hand"]))
            stack.extend(child.bodies)
