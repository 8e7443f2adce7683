"""Kinematic validity of a motion on the MuJoCo violinist: joint limits, bone lengths,
bow-string contact and interpenetration of body parts.

A motion is a pose sequence ``qpos`` (T, nq); the skeleton is read from the body's sites, the
contact from :func:`violinist.sim.bow.bow_contact`, penetration from ``mj_geomDistance`` between the
collision geoms (class ``collision``) and the finger and thumb phalanges of the hands in
:data:`DIGIT_PARTS`, of different parts (:func:`penetration_pairs`).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

import violinist.sim  # noqa: F401  (sets MUJOCO_GL before mujoco is imported)
import mujoco

from violinist.models.errors import ViolinistError
from violinist.models.metrics import LIMIT_TOLERANCE_DEG
from violinist.models.music import STRINGS
from violinist.models.skeleton import BONE_NAMES, JOINT_NAMES, bone_lengths
from violinist.sim.body import LEFT_FINGER_TIPS, geom_part, is_digit_geom
from violinist.sim.bow import bow_contact
from violinist.sim.mjcf import named_id
PENETRATION_DEPTH = 0.001
"""Interpenetration deeper than this (m) counts."""
MAX_BONE_STD = 1e-4
""":func:`passes` threshold on the largest per-bone length std (m)."""
MIN_CONTACT_RATIO = 0.95
""":func:`passes` threshold on the bow-string contact ratio."""
COLLISION_GROUP = 3
"""Geom group of the collision class."""

INTENDED_CONTACTS: tuple[tuple[str, str], ...] = (
    ("torso_chin", "violin"),          # the chin holds the violin on the chinrest
    ("torso_chest", "violin"),         # the violin rests on the left collarbone
    ("left_arm_hand", "violin"),       # the left hand holds the neck and stops the strings
    ("right_arm_hand", "bow"),         # the right hand holds the bow
)
"""Geom-name prefix pairs whose overlap is part of playing, not a penetration (hair on the
strings is not among the collision geoms at all)."""
DIGIT_PARTS: tuple[str, ...] = ("right_arm", "left_arm")
"""The hands (geom parts) whose finger and thumb phalanges the penetration check counts by
default (:func:`penetration_pairs`): both, the bow hand's and the stopping hand's."""
PAD_COMPRESSION_M = 0.003
"""Metres a left-hand finger or thumb phalanx may overlap the fingerboard or the neck before
the overlap counts (:data:`PAD_CONTACTS`).

A stopping finger presses its string down onto the fingerboard, and the thumb and the base of
the index hold the neck: the pads of the fingertips and the thumb give under that pressure
(the fingertip pulp compresses by about 2-3 mm under a few newtons, Serina, Mote & Rempel
1997, J. Biomech. 30), while the model's phalanges are rigid capsules. So up to this depth the
overlap is flesh pressed flat on the wood; beyond it the finger would be inside the
instrument, and the rest of the overlap counts like any other penetration. Every other pair
of a digit (a left finger in the violin's body or bouts, a right-hand finger anywhere in the
violin, either hand in the body or the other arm) counts from the first millimetre."""
PAD_CONTACTS: tuple[tuple[str, str], ...] = (
    ("left_arm", "violin_fingerboard"),
    ("left_arm", "violin_neck"),
)
"""(part, geom-name prefix) pairs: a digit geom of that part against such a geom may overlap it
by :data:`PAD_COMPRESSION_M`."""


class ChecksError(ViolinistError):
    """Input to the kinematic checks that does not fit the model (shapes, annotations)."""


def kinematic_report(model: mujoco.MjModel, qpos: np.ndarray, *,
                     string: np.ndarray | None = None,
                     sounding: np.ndarray | None = None,
                     penetration_depth: float = PENETRATION_DEPTH,
                     digit_parts: Sequence[str] = DIGIT_PARTS) -> dict:
    """Check a motion ``qpos`` (T, nq).

    ``string`` (T,) annotates the string(s) each frame should sound: names ``"A"``, ``"DA"``
    for a double stop, ``""`` for none; or indices 0-3 into ``STRINGS`` with -1 for none.
    ``sounding`` (T,) bool marks the frames where a note sounds (default: frames with a
    string). Keys of the result: ``frames``; ``limit_violations`` (frame-joint pairs beyond
    range by more than 1 degree), ``worst_limit_excess_deg``, ``worst_limit_joint``;
    ``bone_length_std`` (bone name -> m), ``max_bone_length_std``; ``sounding_frames``,
    ``contact_ratio`` (sounding frames whose hair touches all their annotated strings),
    ``clean_contact_ratio`` (touching exactly those), both None without ``string``;
    ``penetration_frames`` (frames with a penetration deeper than ``penetration_depth`` m),
    ``worst_penetration`` (m), ``penetrating_pairs`` (names). The depth of a pair is its
    overlap less its allowance (:func:`penetration_allowances`: a left fingertip's pad on the
    fingerboard, 0 for all others); ``digit_parts`` are the hands whose phalanges count.
    """
    if not (np.isfinite(penetration_depth) and penetration_depth >= 0):
        raise ChecksError(f"penetration depth must be >= 0 m, got {penetration_depth}")
    qpos = np.asarray(qpos, dtype=np.float64)
    if qpos.ndim != 2 or qpos.shape[1] != model.nq or len(qpos) == 0:
        raise ChecksError(f"qpos must have shape (T>0, {model.nq}), got {qpos.shape}")
    if not np.all(np.isfinite(qpos)):
        raise ChecksError("qpos contains NaN or inf")
    T = len(qpos)
    wanted = _string_sets(string, T) if string is not None else None
    if sounding is None:
        sounding_mask = (np.array([bool(s) for s in wanted]) if wanted is not None
                         else np.zeros(T, dtype=bool))
    else:
        sounding_mask = np.asarray(sounding, dtype=bool).reshape(-1)
        if sounding_mask.shape != (T,):
            raise ChecksError(f"sounding must have shape ({T},), got {sounding_mask.shape}")

    report: dict = {"frames": T}
    report.update(_limit_report(model, qpos))

    data = mujoco.MjData(model)
    site_ids = [named_id(model, mujoco.mjtObj.mjOBJ_SITE, n, ChecksError) for n in JOINT_NAMES]
    pairs = penetration_pairs(model, digit_parts)
    allowance = dict(zip(map(tuple, pairs.tolist()), penetration_allowances(model, pairs)))
    skeleton = np.empty((T, len(JOINT_NAMES), 3))
    touched_all = touched_exact = 0
    penetration_frames = 0
    worst = 0.0
    bad_pairs: set[str] = set()
    for t in range(T):
        data.qpos[:] = qpos[t]
        mujoco.mj_kinematics(model, data)
        skeleton[t] = data.site_xpos[site_ids]
        if wanted is not None and sounding_mask[t] and wanted[t]:
            touched = set(bow_contact(model, data).strings)
            touched_all += wanted[t] <= touched
            touched_exact += wanted[t] == touched
        deepest = _deepest(model, data, pairs, allowance, penetration_depth, bad_pairs)
        penetration_frames += deepest > 0.0
        worst = max(worst, deepest)

    std = bone_lengths(skeleton).std(axis=0)
    report["bone_length_std"] = {name: float(s) for name, s in zip(BONE_NAMES, std)}
    report["max_bone_length_std"] = float(std.max())
    n_sounding = int(sum(1 for t in range(T) if sounding_mask[t] and wanted is not None
                         and wanted[t]))
    report["sounding_frames"] = n_sounding
    if wanted is None:
        report["contact_ratio"] = report["clean_contact_ratio"] = None
    else:
        report["contact_ratio"] = touched_all / n_sounding if n_sounding else 1.0
        report["clean_contact_ratio"] = touched_exact / n_sounding if n_sounding else 1.0
    report["penetration_frames"] = penetration_frames
    report["worst_penetration"] = worst
    report["penetrating_pairs"] = sorted(bad_pairs)
    return report


FINGER_STOP_TOLERANCE_M = 0.003
"""A stopping fingertip counts as on its string when it is this close to the stopping point."""


def plan_stops(plan) -> tuple[tuple[np.ndarray, np.ndarray, np.ndarray], ...]:
    """The stopping notes of a :class:`violinist.sim.bowing_plan.BowingPlan`, per frame: (finger,
    string, place) of its left-hand note and of a double stop's or a chord's other stopped
    notes (:meth:`violinist.sim.bowing_plan.BowingPlan.other_stops`), each (T,) (finger 0
    open, 1-4; string 0-3, -1 none; place the fraction of the string from the nut)."""
    return ((plan.finger, plan.left_string_index, plan.finger_position),) + tuple(
        (finger, string, place) for _, string, finger, place in plan.other_stops())


def finger_stop_report(model: mujoco.MjModel, qpos: np.ndarray, sounding: np.ndarray,
                       stops: Sequence[tuple[np.ndarray, np.ndarray, np.ndarray]]) -> dict:
    """How far each planned stopping fingertip is from its stopping point, on the body in
    ``qpos`` (T, nq) (the torso's sway included).

    ``stops`` holds (finger, string, place) triples of (T,) arrays (:func:`plan_stops`);
    every ``sounding`` (T,) frame with a finger > 0 on a string counts once per triple. The
    stopping point lies on the string's surface (toward the violin's top) at ``place`` of
    the string from the nut; the distance is from the finger's tip site. Keys: ``stops``,
    ``errors_m`` (stops,), ``max_m``, ``p99_m``, ``within_3mm`` (share within
    :data:`FINGER_STOP_TOLERANCE_M`; 1.0 without stops).
    """
    qpos = np.asarray(qpos, dtype=np.float64)
    if qpos.ndim != 2 or qpos.shape[1] != model.nq:
        raise ChecksError(f"qpos must have shape (T, {model.nq}), got {qpos.shape}")
    T = len(qpos)
    sounding = np.asarray(sounding, dtype=bool)
    if sounding.shape != (T,):
        raise ChecksError(f"sounding must have shape ({T},), got {sounding.shape}")
    frames = []  # (frame, finger, string, place)
    for finger, string, place in stops:
        finger, string, place = (np.asarray(x).reshape(-1) for x in (finger, string, place))
        if not finger.shape == string.shape == place.shape == (T,):
            raise ChecksError(f"each stop's finger, string and place must have shape ({T},)")
        for t in np.flatnonzero(sounding & (finger > 0) & (string >= 0)):
            frames.append((int(t), int(finger[t]), int(string[t]), float(place[t])))
    frames.sort()
    tips = [named_id(model, mujoco.mjtObj.mjOBJ_SITE, s, ChecksError) for s in LEFT_FINGER_TIPS]
    ends = [[named_id(model, mujoco.mjtObj.mjOBJ_SITE, f"string_{s}_{end}", ChecksError)
             for end in ("nut", "bridge")] for s in STRINGS]
    radius = [float(model.geom(f"string_{s}").size[0]) for s in STRINGS]
    violin = named_id(model, mujoco.mjtObj.mjOBJ_BODY, "violin", ChecksError)
    data = mujoco.MjData(model)
    errors = np.empty(len(frames))
    last = -1
    for k, (t, finger, string, place) in enumerate(frames):
        if t != last:
            data.qpos[:] = qpos[t]
            mujoco.mj_kinematics(model, data)
            last = t
        nut, bridge = data.site_xpos[ends[string][0]], data.site_xpos[ends[string][1]]
        top = data.xmat[violin].reshape(3, 3)[:, 2]
        point = nut + place * (bridge - nut) + radius[string] * top
        errors[k] = float(np.linalg.norm(data.site_xpos[tips[finger - 1]] - point))
    return {"stops": len(frames), "errors_m": errors, **finger_error_summary(errors)}


def finger_error_summary(errors_m: np.ndarray) -> dict:
    """``max_m``, ``p99_m`` and ``within_3mm`` of stopping-fingertip distances (m)."""
    errors_m = np.asarray(errors_m, dtype=np.float64)
    if errors_m.size == 0:
        return {"max_m": 0.0, "p99_m": 0.0, "within_3mm": 1.0}
    return {"max_m": float(errors_m.max()), "p99_m": float(np.percentile(errors_m, 99)),
            "within_3mm": float(np.mean(errors_m <= FINGER_STOP_TOLERANCE_M))}


def passes(report: dict) -> bool:
    """True when a report has no joint-limit violation, every bone's length std is below
    1e-4 m and (when measured) the bow-string contact ratio is at least 0.95."""
    if report["limit_violations"] != 0:
        return False
    if report["max_bone_length_std"] >= MAX_BONE_STD:
        return False
    ratio = report.get("contact_ratio")
    return ratio is None or ratio >= MIN_CONTACT_RATIO


def penetration_pairs(model: mujoco.MjModel,
                      digit_parts: Sequence[str] = DIGIT_PARTS) -> np.ndarray:
    """(P, 2) geom ids of the pairs checked for penetration: the collision geoms (group
    :data:`COLLISION_GROUP`) and the finger and thumb phalanges of the hands in
    ``digit_parts`` (:func:`violinist.sim.body.is_digit_geom`; visual geoms, the flesh as it is
    drawn), of different parts, bodies not parent and child (the right hand's fingers hold
    the bow, its child), not an intended contact (:data:`INTENDED_CONTACTS`)."""
    geoms = [g for g in range(model.ngeom) if model.geom_group[g] == COLLISION_GROUP
             or (is_digit_geom(model.geom(g).name)
                 and geom_part(model.geom(g).name) in digit_parts)]
    names = {g: model.geom(g).name for g in geoms}
    parts = {g: geom_part(names[g]) for g in geoms}
    out = []
    for i, g1 in enumerate(geoms):
        for g2 in geoms[i + 1:]:
            if not parts[g1] or not parts[g2] or parts[g1] == parts[g2]:
                continue
            b1, b2 = model.geom_bodyid[g1], model.geom_bodyid[g2]
            if b1 == b2 or model.body_parentid[b1] == b2 or model.body_parentid[b2] == b1:
                continue
            if _intended(names[g1], names[g2]):
                continue
            out.append((g1, g2))
    return np.array(out, dtype=int).reshape(-1, 2)


def digit_penetration(model: mujoco.MjModel, qpos: np.ndarray, parts: Sequence[str], *,
                      penetration_depth: float = PENETRATION_DEPTH) -> dict:
    """The penetration part of :func:`kinematic_report` for the finger and thumb phalanges of
    the hands ``parts`` alone (the pairs that hold one of them), on a motion ``qpos`` (T, nq):
    ``frames`` (frames with a phalanx deeper than ``penetration_depth`` m, less its
    allowance), ``worst`` (m), ``pairs`` (names)."""
    depths, bad = digit_depths(model, qpos, parts, penetration_depth=penetration_depth)
    return {"frames": int(np.count_nonzero(depths)), "worst": float(depths.max(initial=0.0)),
            "pairs": sorted(bad)}


def digit_depths(model: mujoco.MjModel, qpos: np.ndarray, parts: Sequence[str], *,
                 penetration_depth: float = PENETRATION_DEPTH) -> tuple[np.ndarray, set[str]]:
    """Per frame of ``qpos`` (T, nq), the deepest penetration (m, overlap less allowance) of a
    finger or thumb phalanx of the hands ``parts``, 0 where none is deeper than
    ``penetration_depth``: (T,) metres, and the names of the pairs that were."""
    qpos = np.asarray(qpos, dtype=np.float64)
    if qpos.ndim != 2 or qpos.shape[1] != model.nq:
        raise ChecksError(f"qpos must have shape (T, {model.nq}), got {qpos.shape}")
    pairs = penetration_pairs(model, parts)
    keep = [k for k, (a, b) in enumerate(pairs)
            if any(is_digit_geom(n) and geom_part(n) in parts
                   for n in (model.geom(int(a)).name, model.geom(int(b)).name))]
    pairs = pairs[keep]
    allowance = dict(zip(map(tuple, pairs.tolist()), penetration_allowances(model, pairs)))
    data = mujoco.MjData(model)
    depths, bad = np.zeros(len(qpos)), set()
    for t, q in enumerate(qpos):
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        depths[t] = _deepest(model, data, pairs, allowance, penetration_depth, bad)
    return depths, bad


def penetration_allowances(model: mujoco.MjModel, pairs: np.ndarray) -> np.ndarray:
    """(P,) metres of overlap that each of ``pairs`` (P, 2) geom ids may have as part of
    playing: :data:`PAD_COMPRESSION_M` for a digit against a geom of :data:`PAD_CONTACTS`,
    0 for every other pair."""
    out = np.zeros(len(pairs))
    for k, (g1, g2) in enumerate(np.asarray(pairs, dtype=int).reshape(-1, 2)):
        a, b = model.geom(int(g1)).name, model.geom(int(g2)).name
        for digit, other in ((a, b), (b, a)):
            if is_digit_geom(digit) and any(geom_part(digit) == part and other.startswith(prefix)
                                            for part, prefix in PAD_CONTACTS):
                out[k] = PAD_COMPRESSION_M
    return out


# --- helpers ------------------------------------------------------------------------------
def _deepest(model: mujoco.MjModel, data: mujoco.MjData, pairs: np.ndarray,
             allowance: dict[tuple[int, int], float], penetration_depth: float,
             bad_pairs: set[str]) -> float:
    """The deepest penetration (m, overlap less allowance) beyond ``penetration_depth`` among
    ``pairs`` in ``data``'s kinematics, 0 when none; adds the pairs beyond it to
    ``bad_pairs``."""
    fromto = np.zeros(6)
    deepest = 0.0
    for g1, g2 in _near_pairs(data, pairs, model.geom_rbound):
        dist = mujoco.mj_geomDistance(model, data, g1, g2, 0.01, fromto)
        depth = -dist - allowance[(int(g1), int(g2))]
        if depth > penetration_depth:
            deepest = max(deepest, depth)
            bad_pairs.add(f"{model.geom(g1).name}|{model.geom(g2).name}")
    return deepest


def _intended(a: str, b: str) -> bool:
    for p, q in INTENDED_CONTACTS:
        if (a.startswith(p) and b.startswith(q)) or (a.startswith(q) and b.startswith(p)):
            return True
    return False


def _near_pairs(data: mujoco.MjData, pairs: np.ndarray, rbound: np.ndarray):
    """Pairs whose bounding spheres overlap in ``data``'s current kinematics."""
    if len(pairs) == 0:
        return pairs
    centres = data.geom_xpos
    gap = np.linalg.norm(centres[pairs[:, 0]] - centres[pairs[:, 1]], axis=1)
    return pairs[gap < rbound[pairs[:, 0]] + rbound[pairs[:, 1]]]


def _limit_report(model: mujoco.MjModel, qpos: np.ndarray) -> dict:
    limited = [j for j in range(model.njnt) if model.jnt_limited[j]
               and int(model.jnt_type[j]) in (int(mujoco.mjtJoint.mjJNT_HINGE),
                                              int(mujoco.mjtJoint.mjJNT_SLIDE))]
    if not limited:
        return {"limit_violations": 0, "worst_limit_excess_deg": 0.0, "worst_limit_joint": None}
    adr = model.jnt_qposadr[limited]
    q = qpos[:, adr]
    lo, hi = model.jnt_range[limited, 0], model.jnt_range[limited, 1]
    excess = np.degrees(np.maximum(lo - q, q - hi))  # (T, J), > 0 beyond range
    bad = excess > LIMIT_TOLERANCE_DEG
    worst_idx = np.unravel_index(int(np.argmax(excess)), excess.shape)
    worst = float(max(excess[worst_idx], 0.0))
    return {
        "limit_violations": int(bad.sum()),
        "worst_limit_excess_deg": worst,
        "worst_limit_joint": model.joint(limited[worst_idx[1]]).name if worst > 0 else None,
    }


def _string_sets(string: np.ndarray | Sequence, T: int) -> list[frozenset[str]]:
    arr = np.asarray(string).reshape(-1)
    if arr.shape != (T,):
        raise ChecksError(f"string annotation must have shape ({T},), got {arr.shape}")
    out = []
    for value in arr:
        if isinstance(value, (str, np.str_)):
            letters = frozenset(str(value))
            if not letters <= set(STRINGS):
                raise ChecksError(f"unknown string annotation {value!r}; use letters of {STRINGS}")
        else:
            idx = int(value)
            if idx == -1:
                letters = frozenset()
            elif 0 <= idx < len(STRINGS):
                letters = frozenset(STRINGS[idx])
            else:
                raise ChecksError(f"string index {idx} is not -1 or 0..{len(STRINGS) - 1}")
        out.append(letters)
    return out


REACH_STEP = 0.05
"""Step along the hair (fraction of its length) of :func:`bow_reach`'s sweep."""
REACH_POSITION_ERROR = 0.02
"""Largest error of the contact point along the hair (fraction of its length) for a bow
position to count as reached."""
REACH_BRIDGE_ERROR = 0.005
"""Largest error (m) of the contact point's distance from the bridge."""


def bow_on_string_ratio(arm_model: mujoco.MjModel, arm_qpos: np.ndarray,
                        mount: np.ndarray) -> float:
    """Fraction of frames in which the bow hair touches a string, for arm poses ``arm_qpos``
    (T, 7) of the bowing-arm model (:func:`violinist.sim.arm_physics.build_arm_model`) hung from
    mount poses ``mount`` (T, 7)."""
    from violinist.sim.arm_physics import MOUNT_BODY

    data = mujoco.MjData(arm_model)
    mocap = int(arm_model.body_mocapid[arm_model.body(MOUNT_BODY).id])
    touching = 0
    for q, m in zip(np.asarray(arm_qpos), mount):
        data.qpos[:] = q
        data.mocap_pos[mocap], data.mocap_quat[mocap] = m[:3], m[3:]
        mujoco.mj_kinematics(arm_model, data)
        touching += bow_contact(arm_model, data).touching
    return touching / len(arm_qpos)


def bow_reach(violinist, strings: Sequence[str] = STRINGS, *,
              bridge_distance: float | None = None,
              step: float = REACH_STEP) -> dict[str, dict]:
    """Sweep the bowing point along the hair on each string with the right arm alone.

    From the home pose the hair is placed at position 0.5 by IK
    (:func:`violinist.sim.bow.bow_targets`), then moved in steps of ``step`` toward the frog (0) and
    the tip (1), each solve warm-started from the last. A position is reached when
    :func:`violinist.sim.bow.bow_contact` reports exactly that string, touched within 0.02 of the
    position along the hair and 5 mm of the bridge distance, and the pose is within the joint
    limits. Returns per string: ``low``/``high`` (the reached interval around 0.5), ``positions``,
    ``reached`` (bool per position), ``penetrations`` (positions whose pose interpenetrates body
    parts), and ``poses`` (qpos per position).
    """
    from violinist.sim.body import RIGHT_ARM_JOINTS
    from violinist.sim.bow import BOW_TARGET_WEIGHTS, DEFAULT_BRIDGE_DISTANCE, bow_targets
    from violinist.sim.ik import solve_ik

    distance = DEFAULT_BRIDGE_DISTANCE if bridge_distance is None else bridge_distance
    model = violinist.model
    data = mujoco.MjData(model)
    n = int(round(0.5 / step))
    positions = np.round(np.linspace(0.0, 1.0, 2 * n + 1), 6)
    out: dict[str, dict] = {}
    for string in strings:
        reached = np.zeros(len(positions), dtype=bool)
        poses = np.zeros((len(positions), model.nq))
        for order in (range(n, -1, -1), range(n, len(positions))):
            q = violinist.home_qpos()
            for k in order:
                data.qpos[:] = q
                mujoco.mj_kinematics(model, data)
                targets = bow_targets(model, data, string, positions[k], distance)
                result = solve_ik(model, q, targets, RIGHT_ARM_JOINTS,
                                  weights=BOW_TARGET_WEIGHTS, max_steps=200)
                q = result.qpos
                data.qpos[:] = q
                mujoco.mj_kinematics(model, data)
                contact = bow_contact(model, data)
                reached[k] = (contact.strings == (string,)
                              and abs(contact.position - positions[k]) <= REACH_POSITION_ERROR
                              and abs(contact.bridge_distance - distance) <= REACH_BRIDGE_ERROR)
                poses[k] = q
        report = kinematic_report(model, poses)
        penetrating = [float(p) for p, q in zip(positions, poses)
                       if kinematic_report(model, q[None])["penetration_frames"]]
        reached &= report["limit_violations"] == 0
        low = high = n
        while low > 0 and reached[low - 1]:
            low -= 1
        while high < len(positions) - 1 and reached[high + 1]:
            high += 1
        ok = bool(reached[n])
        out[string] = {
            "low": float(positions[low]) if ok else None,
            "high": float(positions[high]) if ok else None,
            "positions": positions,
            "reached": reached,
            "penetrations": penetrating,
            "poses": poses,
        }
    return out
