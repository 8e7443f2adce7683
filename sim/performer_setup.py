"""What a performance on one body and bow setting needs (the home pose, bow and finger
geometry, both arms' posture tables and IK weights), built once per setting and cached:
:func:`performer_setup`."""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

import violinist.sim  # noqa: F401  (sets MUJOCO_GL before mujoco is imported)
import mujoco

from violinist.models.errors import PerformerError
from violinist.models.music import STRINGS
from violinist.sim.body import (LEFT_ARM_JOINTS, LEFT_FINGER_JOINTS, LEFT_FINGER_TIPS,
                                LEFT_FINGERS, LEFT_THUMB_JOINTS, RIGHT_ARM_JOINTS, BodyScale,
                                Violinist, geom_part, is_digit_geom, load_model)
from violinist.sim.bow import BOW_TARGET_WEIGHTS, bow_contact
from violinist.sim.checks import penetration_allowances, penetration_pairs
from violinist.sim.ik import Clearance, track_sites
from violinist.sim.playing_geometry import BowGeometry, FingerGeometry
from violinist.sim.posture_table import (IK_TOLERANCE, LEFT_TABLE_POSITIONS, LEFT_TABLE_STRINGS,
                                         RIGHT_TABLE_POSITIONS, RIGHT_TABLE_STRINGS,
                                         TABLE_STEPS_PER_FRAME, PostureTable)

POSTURE_WEIGHT = 0.05
"""IK weight of the posture targets (the right elbow; the left elbow, wrist and knuckles)
against 1 for the bow's hair ends and 0.2-3 for the fingertips: they steer only the
directions the task leaves free."""
RIGHT_POSTURE_SITES: tuple[str, ...] = ("right_elbow",)
LEFT_POSTURE_SITES: tuple[str, ...] = ("left_elbow", "left_wrist", "left_index_knuckle",
                                       "left_little_knuckle", "left_thumb_tip")
"""The left arm's posture sites: elbow, wrist, the hand's turn (two base knuckles) and the
thumb's tip (the frame's IK moves the thumb too, held weakly where the table put it: a
chord's hand, turned for its lower strings, no longer carries a fixed thumb into the violin;
on the Borea's truth pads more than 1 mm past their allowance in 25 frames, against 197 with
the thumb's joints taken from the table)."""
FINGER_JOINTS: tuple[str, ...] = tuple(j for joints in LEFT_FINGER_JOINTS for j in joints)
"""The left fingers' joints, finger 1 to 4."""
LEFT_HAND_JOINTS: tuple[str, ...] = LEFT_ARM_JOINTS + FINGER_JOINTS + LEFT_THUMB_JOINTS
"""What the left posture table solves together: the arm, the four fingers and the thumb."""
LEFT_ELBOW_AIM_M: tuple[float, float, float] = (0.20, -0.10, -0.25)
"""Where the left table's solve draws the left elbow (m, in the violin's frame: 200 mm from
the tail end toward the scroll, 100 mm toward the E side, 250 mm below the top), weakly
(:data:`LEFT_ELBOW_AIM_WEIGHT`): under the violin, as players hold it. Left free, the solve
swings the elbow out under the E side's edge to lift the hand, where the bow hand passes
near the frog on the E string (the Double's truth then had the right hand inside the left
forearm or upper arm in 150 frames; 0 with the aim)."""
LEFT_ELBOW_AIM_WEIGHT = 0.02
LEFT_THUMB_HEEL_M: tuple[float, float, float] = (0.006, 0.010, -0.014)
"""Where the left table's solve draws the thumb's tip in the middle positions (m, in the
violin's frame from its ``violin_body_neck`` site, the neck's root on the top's centre line:
6 mm up the neck, 10 mm toward the G side, 14 mm below the top): under the neck's heel, where
a player's thumb stays while the hand goes on up the string (the target is opposite the first
finger while that is above the heel). Left free, the thumb came along with the hand and its
base went into the upper bout: a run between E6 and A6 on the E string had a left phalanx
more than 5 mm inside in 38 of its 306 frames; 3 with the target. It costs the highest hand:
random single notes up to B6 had 29 such frames in four minutes, against 13 without."""
LEFT_THUMB_WEIGHT = 0.3
"""IK weight of the thumb's target in the left table's solve, from :data:`LEFT_THUMB_PLACES`
on (against 1 for the fingertips)."""
LEFT_THUMB_PLACES: tuple[float, float] = (0.33, 0.43)
"""Stopping places (fraction of the string from the nut) over which the thumb's target comes
in: :data:`LEFT_THUMB_LOW_FACTOR` of its weight up to the first (the first to the fourth
position, where the table's thumb was right without it), all of it from the second (the heel
is at 0.405)."""
LEFT_THUMB_LOW_FACTOR = 1e-6
"""The thumb's target's weight factor below :data:`LEFT_THUMB_PLACES` (an IK weight must be
above 0): the lower positions barely move (the evaluation's tables on the three shared
recordings came out the same to every digit shown)."""
RIGHT_ARM_CLEARANCE_M = 0.012
"""How far the right arm's collision geoms are kept from the violin's by the right arm's IK
(its posture table and its tracking): at the frog the forearm would otherwise cross the
lower bout; with the hand held by the bow, the IK raises the elbow instead, as players do.
More than the 5 mm that the evaluation counts, so that a policy tracking the elbow a few
millimetres off stays clear."""
RIGHT_ARM_CLEARANCE_WEIGHT = 1.0
"""IK weight of the right arm's clearance rows, as the hair ends'."""
LEFT_TABLE_CLEARANCE_M = 0.002
"""How far the left posture table's solve keeps the left arm's collision geoms and the left
hand's phalanges from the violin's geoms (:func:`left_hand_clearance`)."""
LEFT_CLEARANCE_M = 0.0015
"""The same for each frame's IK of the left arm and fingers."""
LEFT_CLEARANCE_WEIGHT = 10.0
"""IK weight of the left hand's clearance rows: above the fingertips' (at most 3), whose least
squares need not vanish (the hand cannot always lay all four exactly on one string)."""
FROG_SWEEP_FROM = 0.3
"""Bow position (0 frog .. 1 tip) from which :func:`frog_limits` sweeps toward the frog."""
FROG_SWEEP_STEP = 0.01
"""Step of that sweep (fraction of the hair)."""
FROG_MARGIN = 0.02
"""How far above the last position that held the hair on the string a frog limit lies
(fraction of the hair), so that a tracked arm does not play at the very edge of its reach."""


@dataclass(frozen=True, eq=False)
class PerformerSetup:
    """What a performance on one body and bow setting needs, built once and cached."""

    model: mujoco.MjModel
    home: np.ndarray
    bow: BowGeometry
    finger: FingerGeometry
    home_bow: tuple[float, float]
    right_table: PostureTable
    left_table: PostureTable
    right_weights: dict[str, float]
    right_clearance: Clearance
    left_clearance: Clearance
    """The left arm and hand against the violin, for each frame's IK of the arm and fingers
    (:func:`left_hand_clearance`, :data:`LEFT_CLEARANCE_M`)."""
    frog_limit: np.ndarray
    """(len(RIGHT_TABLE_STRINGS),) the lowest bow position (0 frog .. 1 tip) at each of the
    right posture table's string coordinates from which the right arm, kept clear of the
    violin, still holds the hair on that knot's string(s) (:func:`frog_limits`)."""


@functools.lru_cache(maxsize=16)
def performer_setup(body: BodyScale | None, bridge_distance: float, tilt: float) -> PerformerSetup:
    model = load_model(scale=body)
    _check_thorax_carries_violin_and_arms(model)
    violinist = Violinist(model)
    home = violinist.home_qpos()
    data = violinist.forward(home)
    bow = BowGeometry(model, data, bridge_distance, tilt)
    finger = FingerGeometry(model, data)
    contact = bow_contact(model, data)
    home_bow = (float(STRINGS.index(contact.nearest)), float(np.clip(contact.position, 0, 1)))
    home_hand = finger.locate(data.site_xpos[violinist.site_id(LEFT_FINGER_TIPS[0])])
    right_weights = dict(BOW_TARGET_WEIGHTS, **{s: POSTURE_WEIGHT for s in RIGHT_POSTURE_SITES})
    right_clearance = right_arm_clearance(model)
    right_table = PostureTable(
        model, home, RIGHT_ARM_JOINTS, lambda s, u: bow.targets(s, u, np.zeros(len(s))),
        dict(BOW_TARGET_WEIGHTS), RIGHT_POSTURE_SITES, RIGHT_TABLE_STRINGS,
        RIGHT_TABLE_POSITIONS, home_bow, clearance=right_clearance)
    left_table = PostureTable(
        model, home, LEFT_HAND_JOINTS, _left_table_task(model, data, finger),
        {"left_elbow": LEFT_ELBOW_AIM_WEIGHT, "left_thumb_tip": LEFT_THUMB_WEIGHT},
        LEFT_POSTURE_SITES, LEFT_TABLE_STRINGS, LEFT_TABLE_POSITIONS, home_hand,
        clearance=left_hand_clearance(model, LEFT_TABLE_CLEARANCE_M),
        task_weights=_left_thumb_weights)
    frog_limit = frog_limits(model, right_table, bow, right_weights, right_clearance)
    return PerformerSetup(model=model, home=home, bow=bow, finger=finger,
                  home_bow=home_bow, right_table=right_table, left_table=left_table,
                  right_weights=right_weights, right_clearance=right_clearance,
                  left_clearance=left_hand_clearance(model, LEFT_CLEARANCE_M),
                  frog_limit=frog_limit)


def frog_limits(model: mujoco.MjModel, table: PostureTable, bow: BowGeometry,
                weights: dict[str, float], clearance: Clearance) -> np.ndarray:
    """(len(table.grid_a),) for each string coordinate of the right arm's posture table, the
    lowest bow position reached with the hair on that knot's string(s) (a double stop's two
    at the half-way knots) by an arm that keeps ``clearance`` from the violin.

    The arm is tracked, as a performance tracks it, from the table's pose at
    :data:`FROG_SWEEP_FROM` toward the frog in steps of :data:`FROG_SWEEP_STEP`; the limit is
    the last position before the hair first leaves the string(s), plus :data:`FROG_MARGIN`
    (0 where it never leaves).
    Near the frog the forearm meets the violin's lower bout: a body that cannot raise its
    elbow far enough there cannot play at the very frog without passing through the violin.
    """
    data = mujoco.MjData(model)
    positions = np.arange(FROG_SWEEP_FROM, -1e-9, -FROG_SWEEP_STEP)
    j = int(np.argmin(np.abs(table.grid_b - FROG_SWEEP_FROM)))
    limits = np.zeros(len(table.grid_a))
    for i, s in enumerate(table.grid_a):
        k = int(round(2 * s))
        wanted = set(STRINGS[k // 2] if k % 2 == 0 else STRINGS[k // 2:k // 2 + 2])
        coordinate = np.full(positions.size, s)
        targets = bow.targets(coordinate, positions, np.zeros(positions.size))
        targets.update(table.postures(coordinate, positions))
        track = track_sites(model, targets, RIGHT_ARM_JOINTS, table.poses[i, j],
                            tol=IK_TOLERANCE, steps_per_frame=TABLE_STEPS_PER_FRAME,
                            weights=weights, clearance=clearance)
        for q, u in zip(track, positions):
            data.qpos[:] = q
            mujoco.mj_kinematics(model, data)
            if not wanted <= set(bow_contact(model, data).strings):
                limits[i] = u + FROG_SWEEP_STEP + FROG_MARGIN
                break
    return limits


def right_arm_clearance(model: mujoco.MjModel) -> Clearance:
    """The right arm's collision geoms against the violin's (the pairs the penetration check
    counts), :data:`RIGHT_ARM_CLEARANCE_M` apart (the grip's fingers are kept clear by the bow
    placement, :func:`violinist.sim.bow_placement.placement_clearance`)."""
    return Clearance(pairs=_violin_pairs(model, "right_arm")[0], margin_m=RIGHT_ARM_CLEARANCE_M,
                     weight=RIGHT_ARM_CLEARANCE_WEIGHT)


def _left_table_task(model: mujoco.MjModel, data: mujoco.MjData, finger: FingerGeometry):
    """The left posture table's targets for (string coordinate, first finger's place) (T,):
    the four fingertips on the string at the position's notes
    (:meth:`FingerGeometry.hand_targets`), the left elbow at :data:`LEFT_ELBOW_AIM_M` and the
    thumb's tip under the neck opposite the first finger, no further up than the heel
    (:data:`LEFT_THUMB_HEEL_M`), in ``data``'s (the home pose's) kinematics."""
    violin = model.body("violin").id
    origin, axes = data.xpos[violin], data.xmat[violin].reshape(3, 3)
    aim = origin + axes @ np.asarray(LEFT_ELBOW_AIM_M)
    heel = (axes.T @ (data.site_xpos[model.site("violin_body_neck").id] - origin)
            + np.asarray(LEFT_THUMB_HEEL_M))

    def task(lane: np.ndarray, place: np.ndarray) -> dict[str, np.ndarray]:
        tips = finger.hand_targets(lane, place)
        first = (tips[LEFT_FINGER_TIPS[0]] - origin) @ axes  # (T, 3) in the violin's frame
        thumb = np.tile(heel, (len(first), 1))
        thumb[:, 0] = np.maximum(first[:, 0], heel[0])
        return {**tips, "left_elbow": np.tile(aim, (len(first), 1)),
                "left_thumb_tip": origin + thumb @ axes.T}
    return task


def _left_thumb_weights(lane: np.ndarray, place: np.ndarray) -> dict[str, np.ndarray]:
    """The thumb's target's weight factor (T,) over the places (T,): :data:`LEFT_THUMB_PLACES`."""
    low, high = LEFT_THUMB_PLACES
    ramp = np.clip((np.atleast_1d(np.asarray(place, dtype=np.float64)) - low) / (high - low),
                   0.0, 1.0)
    return {"left_thumb_tip": np.maximum(ramp, LEFT_THUMB_LOW_FACTOR)}


def left_hand_clearance(model: mujoco.MjModel, margin_m: float) -> Clearance:
    """The left arm's collision geoms and the left hand's phalanges against the violin's
    geoms (the pairs the penetration check counts), ``margin_m`` apart, a phalanx against the
    fingerboard or the neck less the flesh the check allows there
    (:data:`violinist.sim.checks.PAD_COMPRESSION_M`: a stopping pad presses its string, the
    index's base and the thumb hold the neck), a finger's distal pad that whole allowance;
    pairs that cannot have come near are not measured again (``skip_clear``)."""
    pairs, allowances = _left_hand_pairs(model, margin_m)
    return Clearance(pairs=pairs, margin_m=margin_m, weight=LEFT_CLEARANCE_WEIGHT,
                     allowances_m=allowances, skip_clear=True)


def _left_hand_pairs(model: mujoco.MjModel, margin: float
                     ) -> tuple[tuple[tuple[str, str], ...], tuple[float, ...]]:
    """(left-arm geom, violin geom) pairs of the penetration check with the left hand's
    phalanges counted, and the overlap each may have: the check's allowance
    (:func:`violinist.sim.checks.penetration_allowances`), and for a finger's distal phalanx,
    whose pad presses its string onto the fingerboard, ``margin`` besides (the pad's flesh
    may give its whole allowance; the other phalanges stay ``margin`` short of it)."""
    pairs, ids = _violin_pairs(model, "left_arm", digit_parts=("left_arm",))
    pads = np.array([is_digit_geom(hand) and hand.endswith("_distal")
                     and hand[len("left_arm_"):].split("_")[0] in LEFT_FINGERS
                     for hand, _ in pairs], dtype=bool)
    allowances = penetration_allowances(model, ids)
    allowances = allowances + np.where(pads & (allowances > 0), margin, 0.0)
    return pairs, tuple(float(x) for x in allowances)


def _violin_pairs(model: mujoco.MjModel, part: str, digit_parts: tuple[str, ...] = ()
                  ) -> tuple[tuple[tuple[str, str], ...], np.ndarray]:
    """The penetration check's pairs (its digits those of ``digit_parts``) of a geom of
    ``part`` and one of the violin, as (part's geom, violin's geom) names and as geom ids
    (P, 2) in the check's order."""
    pairs, ids = [], []
    for a, b in penetration_pairs(model, digit_parts=digit_parts):
        names = {geom_part(model.geom(g).name): model.geom(g).name for g in (a, b)}
        if set(names) == {part, "violin"}:
            pairs.append((names[part], names["violin"]))
            ids.append((a, b))
    return tuple(pairs), np.array(ids, dtype=int).reshape(-1, 2)


def _check_thorax_carries_violin_and_arms(model: mujoco.MjModel) -> None:
    """The violin (without joints) and both upper arms must hang from one body."""
    parents = {int(model.body_parentid[model.body(name).id])
               for name in ("violin", "r_upper_arm", "l_upper_arm")}
    if len(parents) != 1 or int(model.body_jntnum[model.body("violin").id]) != 0:
        raise PerformerError("the performer needs the violin (without joints) and both upper "
                             "arms attached to one body")
