"""Bow placement: the joints that do not move the wrist point put the bow on a string.

The right forearm's pronation and the wrist's flexion and deviation leave the right wrist
(and elbow) where they are, so neither A2B nor the tracking policy can say how they should
stand. This step gives them the job a player's hand has: for every frame, damped least squares
over those three joints moves the hair so that it crosses the chosen string at the sounding
point (``bridge_distance`` from the bridge), inside the joints' ranges. Where the model has
the bow hand's grip joints (:mod:`violinist.sim.bow_grip`), the fingers first take their
stroke's angle for where the hair met the string in the frame before (flexed toward the frog,
straighter toward the tip), the thumb following, and those three joints place the bow as the
fingers hold it. The string is the
planned one where a per-frame plan is given (the bowing plan's string, e.g. the performer's
``string`` annotation); elsewhere it is the one whose sounding point is nearest to the hair,
kept until another is nearer by ``STRING_SWITCH_M`` (no flicker). The bow, the hand (its
box and the grip's fingers and thumb) and the forearm keep ``CLEARANCE_M`` clear of the violin
and the body while they do (:func:`placement_clearance`): where the arm brings the frog near
the violin, e.g. a string crossing at the frog that the arm lags, the hand joints tip the bow
about its contact point instead of swinging the frog, the hand or a finger into the violin's
waist or fingerboard, and where they cannot, the
shoulder and elbow (``ARM_JOINTS``) move too, in that frame only.
Works on any model holding the violinist's right arm, bow and violin (the full body or the
arm environment's model).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.linalg.lapack import dgesv as _gesv

import violinist.sim  # noqa: F401  (sets MUJOCO_GL before mujoco is imported)
import mujoco

from violinist.models.errors import ViolinistError
from violinist.models.music import STRINGS
from violinist.sim.bow import (DEFAULT_BRIDGE_DISTANCE, HAIR_FROG_SITE, HAIR_TIP_SITE, bowing_frame,
                               string_segments)
from violinist.sim.bow_grip import BowGrip, finger_flex_target
from violinist.sim.checks import penetration_pairs
from violinist.sim.ik import Clearance, ClearanceRows
from violinist.sim.mjcf import named_id

HAND_JOINTS: tuple[str, ...] = ("r_forearm_pro", "r_wrist_flex", "r_wrist_dev")
"""The right-arm joints that orient the bow without moving the wrist point."""
ARM_JOINTS: tuple[str, ...] = ("r_shoulder_flex", "r_shoulder_abd", "r_shoulder_rot",
                               "r_elbow_flex")
"""The right-arm joints that move the wrist point: the placement moves them only in frames where
the hand joints cannot keep the bow and the hand out of the violin and the body, or cannot
bring the hair within :data:`REACH_RETRY_M` of the sounding point."""
STRING_SWITCH_M = 0.005
"""Metres another string must be nearer (than the current one) before the bow crosses to it."""
LIMIT_MARGIN_RAD = np.radians(0.5)
"""Placement stays this far inside each joint's range."""
MAX_ITERATIONS = 10
CLEARANCE_ITERATIONS = 30
"""Iterations of a stage with the clearance rows (steps of at most ``MAX_STEP_RAD``)."""
MAX_STEP_RAD = 0.1
"""Largest joint step per iteration (rad) once the clearance rows are on: keeps the
linearisation of the geoms' distances honest."""
TOLERANCE_M = 2e-4
REACH_RETRY_M = 1e-3
"""Where the hand's joints leave the hair further than this from the sounding point (at their
limits), the arm's joints are tried too, for that frame."""
REACH_EASE_FRAMES = 5
"""Frames over which those frames' arm corrections are carried in and out (linear ramps on
each side of a run of them) before the placement runs again: 0.17 s at 30 fps."""
DAMPING = 1e-4
HAIR_RANGE = (0.03, 0.97)
"""Part of the hair (0 frog .. 1 tip) the contact may fall on."""
ANGLE_WEIGHT_M = 0.02
"""Metres of contact error worth a unit of cos(bow, string): keeps the bow across the string
(the remaining freedom once the hair passes through the sounding point)."""
CLEARANCE_M = 0.003
"""Metres the bow's and the hand's geoms (collision geoms and the grip's phalanges) keep from
the violin's and the body's."""
CLEARANCE_WEIGHT = 100.0
"""Weight of a clearance deficit against the contact error (m per m): keeping out of the
violin comes before keeping the bow square to the string."""


class BowPlacementError(ViolinistError):
    """Poses or a model the bow cannot be placed on (wrong shape, missing hand joints), or
    a string plan that does not fit the frames."""


@dataclass(frozen=True)
class BowPlacement:
    """Result: ``qpos`` (T, nq) with the hand joints placed, ``string`` (T,) index 0-3 of the
    string bowed, ``gap`` (T,) metres left between the hair and that string's sounding point."""

    qpos: np.ndarray
    string: np.ndarray
    gap: np.ndarray


def place_bow(model: mujoco.MjModel, qpos: np.ndarray, *,
              bridge_distance: float = DEFAULT_BRIDGE_DISTANCE,
              joints: Sequence[str] = HAND_JOINTS,
              mocap: np.ndarray | None = None,
              strings: np.ndarray | None = None,
              double_stops: np.ndarray | None = None,
              clearance: Clearance | None = None,
              arm_joints: Sequence[str] = ARM_JOINTS, reach: bool = True,
              finger_stroke: bool = True) -> BowPlacement:
    """Place the bow on a string in every frame of ``qpos`` (T, nq); other joints unchanged,
    but for the frames the hand cannot keep clear.

    ``mocap`` (T, nmocap, 7), position + quaternion per frame, for models whose arm hangs
    from a mocap mount. ``strings`` (T,) int, the planned string per frame (index 0-3 into
    ``violinist.models.music.STRINGS``; -1 where nothing is planned: there the nearest string is
    bowed, with hysteresis, as without a plan). ``double_stops`` (T,) bool, with ``strings``:
    the frames whose plan bows its string and the next one together; there the hair goes
    through the two strings' double-stop contact point along their bowing frame's direction
    (:func:`violinist.sim.bow.bowing_frame`), so it touches both. ``clearance`` (default
    :func:`placement_clearance` of ``joints`` and ``arm_joints``) keeps the geoms they move out
    of the others: where the hair on the string leaves one inside, the placement goes on with the
    clearance rows, first with ``joints`` alone, then (where that is not enough) with
    ``arm_joints`` too (those of them the model has: the elbow rises, the shoulder turns), for
    that frame only; ``arm_joints`` also move, for that frame, where ``joints`` at their limits
    leave the hair short of the string (kept only if they bring it nearer without leaving more
    inside; not with ``reach`` False, which leaves the arm's reach to the poses given, as the
    refiner tables measure it), their correction eased over :data:`REACH_EASE_FRAMES` frames
    on each side. Each frame starts from the previous frame's hand joints (after a double
    stop, from its own: the hand's roll across two strings is not carried to one). With
    ``finger_stroke`` and a model that has the bow hand's grip
    (:class:`violinist.sim.bow_grip.BowGrip`), each frame's fingers are set first to
    :func:`violinist.sim.bow_grip.finger_flex_target` of the hair fraction where the previous
    frame's hair met its string (the first frame: where the hair of the pose given is nearest
    it), and the thumb from them; without, the grip joints keep the poses' values. Raises
    BowPlacementError for poses or mocap of the wrong shape, a model without ``joints``, or a
    plan of the wrong shape or values.
    """
    qpos = np.array(qpos, dtype=np.float64)
    if qpos.ndim != 2 or qpos.shape[1] != model.nq or len(qpos) == 0:
        raise BowPlacementError(f"poses must be (T > 0, {model.nq}), got {qpos.shape}")
    if mocap is not None and np.shape(mocap) != (len(qpos), model.nmocap, 7):
        raise BowPlacementError(f"mocap poses must be ({len(qpos)}, {model.nmocap}, 7), got "
                                f"{np.shape(mocap)}")
    T = len(qpos)
    plan = _planned_strings(strings, T)
    double = _planned_double_stops(double_stops, plan)
    data = mujoco.MjData(model)
    grip = BowGrip.of(model) if finger_stroke else None
    extra = [j for j in arm_joints if j not in joints and mujoco.mj_name2id(
        model, mujoco.mjtObj.mjOBJ_JOINT, j) >= 0]
    if clearance is None:
        clearance = placement_clearance(model, tuple(joints) + tuple(extra))
    hand_solver = _Solver(model, joints, clearance)
    arm_solver = _Solver(model, tuple(joints) + tuple(extra), clearance) if extra else None
    qadr = hand_solver.qadr
    frog = named_id(model, mujoco.mjtObj.mjOBJ_SITE, HAIR_FROG_SITE, BowPlacementError)
    tip = named_id(model, mujoco.mjtObj.mjOBJ_SITE, HAIR_TIP_SITE, BowPlacementError)
    violin = named_id(model, mujoco.mjtObj.mjOBJ_BODY, "violin", BowPlacementError)
    points_local, along_local, pair_local = _string_frames(model, qpos[0], bridge_distance,
                                                           violin, mocap)

    placed = qpos.copy()
    bowed = np.zeros(T, dtype=np.int64)
    gaps = np.zeros(T)
    reached = np.zeros(T, dtype=bool)
    contact = np.zeros(T)  # hair fraction (0 frog .. 1 tip) where the hair meets its string

    def run(poses: np.ndarray, first: int, stop: int) -> None:
        """Place frames ``first`` .. ``stop`` - 1 of ``poses`` into ``placed``, ``bowed``,
        ``gaps`` and ``reached`` (the frames whose arm joints moved to reach the string),
        going on from frame ``first`` - 1 as placed."""
        current = int(bowed[first - 1]) if first > 0 else -1
        hand = placed[first - 1, qadr].copy() if first > 0 else None
        for t in range(first, stop):
            reached[t] = False
            data.qpos[:] = poses[t]
            if hand is not None and not (t > 0 and double[t - 1]):
                data.qpos[qadr] = hand  # after a double stop, from the pose's own hand
            if mocap is not None:
                data.mocap_pos[:] = mocap[t, :, :3]
                data.mocap_quat[:] = mocap[t, :, 3:]
            if grip is not None and t > 0:  # the fingers' stroke for where the hair last met it
                grip.set_fingers(data.qpos, finger_flex_target(contact[t - 1]))
            mujoco.mj_kinematics(model, data)
            rot = data.xmat[violin].reshape(3, 3)
            points = data.xpos[violin] + points_local @ rot.T
            if plan[t] >= 0:
                current = int(plan[t])
            else:
                current = _choose_string(points, data.site_xpos[frog], data.site_xpos[tip],
                                         current)
            point = points[current]
            along = rot @ along_local[current]
            normal = None
            if double[t]:
                pair_point, pair_along, pair_normal = pair_local[current]
                point = data.xpos[violin] + rot @ pair_point
                along, normal = rot @ pair_along, rot @ pair_normal
            if grip is not None and t == 0:  # the first: where the given pose's hair meets it
                grip.set_fingers(data.qpos, finger_flex_target(_hair_fraction(data, frog, tip,
                                                                              point)))
                mujoco.mj_kinematics(model, data)
            # The hair onto the string first; only where that leaves the bow or the hand nearer
            # than the margin to something, on from there with the clearance rows (near the
            # solution their normals are those of the final pose, not of a pose passed on the
            # way): the hand's joints, then the arm's from the best pose so far, from the first
            # one (with small and with larger steps) and from where the last frame left the arm;
            # the pose that leaves least inside is kept.
            hand_solver.solve(data, point, along, with_clearance=False, normal=normal)
            worst = hand_solver.worst_deficit(data)
            if worst > 0.0:
                start = data.qpos.copy()
                best = start
                origins = [(hand_solver, start, MAX_STEP_RAD), (arm_solver, None, MAX_STEP_RAD),
                           (arm_solver, start, MAX_STEP_RAD), (arm_solver, start, 2 * MAX_STEP_RAD)]
                if arm_solver is not None and t > 0:  # the arm where the last frame left it
                    last = start.copy()
                    last[arm_solver.qadr] = placed[t - 1, arm_solver.qadr]
                    origins.append((arm_solver, last, MAX_STEP_RAD))
                for solver, origin, max_step in origins:
                    if worst == 0.0 or solver is None:
                        continue
                    data.qpos[:] = best if origin is None else origin
                    mujoco.mj_kinematics(model, data)
                    solver.solve(data, point, along, with_clearance=True, max_step=max_step,
                                 normal=normal)
                    now = solver.worst_deficit(data)
                    if now < worst:
                        worst, best = now, data.qpos.copy()
                data.qpos[:] = best
                mujoco.mj_kinematics(model, data)
            gap = _hair_gap(data, frog, tip, point)
            if reach and gap > REACH_RETRY_M and arm_solver is not None:
                # The hand's joints at their limits short of the string (an arm that came from
                # elsewhere, e.g. a refiner's): the arm's joints too, for this frame only, kept
                # where the hair comes nearer without leaving more inside (without the
                # clearance rows first, with them where that leaves more inside).
                kept = data.qpos.copy()
                for with_clearance in (False, True):
                    data.qpos[:] = kept
                    mujoco.mj_kinematics(model, data)
                    arm_solver.solve(data, point, along, with_clearance=with_clearance,
                                     normal=normal)
                    now = _hair_gap(data, frog, tip, point)
                    if now < gap and arm_solver.worst_deficit(data) <= max(worst, 0.0):
                        gap, reached[t] = now, True
                        break
                else:
                    data.qpos[:] = kept
                    mujoco.mj_kinematics(model, data)
            gaps[t] = gap
            contact[t] = _hair_fraction(data, frog, tip, point)
            hand = data.qpos[qadr].copy()
            placed[t] = data.qpos
            bowed[t] = current

    run(qpos, 0, T)
    if reached.any():
        # Reached for frame by frame, the arm would jump in and out of the frames that
        # needed it: its correction is carried in and out over the neighbouring frames and
        # those frames placed again from there (reaching again only where still short).
        arm = arm_solver.qadr[len(qadr):]
        eased = qpos.copy()
        eased[:, arm] += _ramped(placed[:, arm] - qpos[:, arm], reached, REACH_EASE_FRAMES)
        for first, stop in _runs(_widened(reached, REACH_EASE_FRAMES)):
            run(eased, first, stop)
    return BowPlacement(qpos=placed, string=bowed, gap=gaps)


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """The runs [first, stop) of True frames of ``mask`` (T,)."""
    edges = np.flatnonzero(np.diff(np.concatenate([[0], mask.astype(np.int8), [0]])))
    return [(int(a), int(b)) for a, b in zip(edges[::2], edges[1::2])]


def _widened(mask: np.ndarray, frames: int) -> np.ndarray:
    """``mask`` (T,) with each run of True frames grown by ``frames`` frames on each side."""
    out = mask.copy()
    for a, b in _runs(mask):
        out[max(0, a - frames):b + frames] = True
    return out


def _ramped(correction: np.ndarray, reached: np.ndarray, frames: int) -> np.ndarray:
    """(T, k) ``correction`` kept on the ``reached`` (T,) frames and carried to zero over
    ``frames`` frames on each side of each run of them (linear ramps; where two ramps meet they
    add); 0 elsewhere."""
    out = np.where(reached[:, None], correction, 0.0)
    T = len(reached)
    for a, b in _runs(reached):
        for d in range(1, frames + 1):
            w = 1.0 - d / (frames + 1)
            if a - d >= 0 and not reached[a - d]:
                out[a - d] += w * correction[a]
            if b - 1 + d < T and not reached[b - 1 + d]:
                out[b - 1 + d] += w * correction[b - 1]
    return out


def _hair_fraction(data: mujoco.MjData, frog: int, tip: int, point: np.ndarray) -> float:
    """Where along the hair (0 its frog end .. 1 its tip end) ``point`` is nearest to it."""
    h0, h1 = data.site_xpos[frog], data.site_xpos[tip]
    axis = h1 - h0
    return min(max(float((point - h0) @ axis) / float(axis @ axis), 0.0), 1.0)


def _hair_gap(data: mujoco.MjData, frog: int, tip: int, point: np.ndarray) -> float:
    """Metres from ``point`` to the nearest point of the hair's usable part (:data:`HAIR_RANGE`)."""
    h0, h1 = data.site_xpos[frog], data.site_xpos[tip]
    axis = h1 - h0
    u = min(max(float((point - h0) @ axis) / float(axis @ axis), HAIR_RANGE[0]), HAIR_RANGE[1])
    gap = point - (h0 + u * axis)
    return math.sqrt(float(gap @ gap))


class _Solver:
    """Damped least squares over ``joints`` that put the hair through a point, across a
    string, and (with the clearance rows) the moved geoms out of the others."""

    def __init__(self, model: mujoco.MjModel, joints: Sequence[str],
                 clearance: Clearance) -> None:
        jids = [named_id(model, mujoco.mjtObj.mjOBJ_JOINT, j, BowPlacementError)
                for j in joints]
        self.model = model
        self.qadr = np.array([model.jnt_qposadr[j] for j in jids])
        self.dadr = np.array([model.jnt_dofadr[j] for j in jids])
        self.lo = model.jnt_range[jids, 0] + LIMIT_MARGIN_RAD
        self.hi = model.jnt_range[jids, 1] - LIMIT_MARGIN_RAD
        self.frog = named_id(model, mujoco.mjtObj.mjOBJ_SITE, HAIR_FROG_SITE, BowPlacementError)
        self.tip = named_id(model, mujoco.mjtObj.mjOBJ_SITE, HAIR_TIP_SITE, BowPlacementError)
        self.bow_body = int(model.site_bodyid[self.frog])
        self.clear = ClearanceRows(model, clearance, self.dadr)
        self.jacp = np.zeros((3, model.nv))
        self.jacr = np.zeros((3, model.nv))
        self.no_rows = np.zeros((0, len(jids)))
        self.d_axis = np.zeros((3, len(jids)))

    def worst_deficit(self, data: mujoco.MjData) -> float:
        """The largest weighted clearance deficit in ``data``'s pose (0 when all are clear)."""
        mujoco.mj_comPos(self.model, data)
        deficit = self.clear.rows(data)[1]
        return float(deficit.max()) if len(deficit) else 0.0

    def solve(self, data: mujoco.MjData, point: np.ndarray, along: np.ndarray, *,
              with_clearance: bool, max_step: float = MAX_STEP_RAD,
              normal: np.ndarray | None = None) -> None:
        """Iterate in place on ``data.qpos`` (kinematics kept current); with the clearance
        rows, each step at most ``max_step`` rad. ``normal`` (a double stop's bowing-frame
        normal), when given, also turns the hair square to it, across both strings."""
        model, dadr = self.model, self.dadr
        lo, hi = self.lo, self.hi
        for _ in range(CLEARANCE_ITERATIONS if with_clearance else MAX_ITERATIONS):
            h0, h1 = data.site_xpos[self.frog], data.site_xpos[self.tip]
            axis = h1 - h0
            squared = float(axis @ axis)
            length = math.sqrt(squared)
            u = min(max(float((point - h0) @ axis) / squared, HAIR_RANGE[0]), HAIR_RANGE[1])
            near = h0 + u * axis
            cosine = float(axis @ along) / length
            tilt = 0.0 if normal is None else float(axis @ normal) / length
            gap = point - near
            residual = (np.array([gap[0], gap[1], gap[2], -ANGLE_WEIGHT_M * cosine])
                        if normal is None else
                        np.array([gap[0], gap[1], gap[2], -ANGLE_WEIGHT_M * cosine,
                                  -ANGLE_WEIGHT_M * tilt]))
            mujoco.mj_comPos(model, data)  # mj_jac reads the com-based frames
            rows, deficit = (self.clear.rows(data) if with_clearance
                             else (self.no_rows, np.zeros(0)))
            if (float(gap @ gap) < TOLERANCE_M**2 and abs(cosine) < 0.05
                    and abs(tilt) < 0.01 and len(deficit) == 0):
                break
            mujoco.mj_jac(model, data, self.jacp, self.jacr, near, self.bow_body)
            # Both hair ends ride on the bow: d(tip - frog) = omega x (tip - frog).
            w = self.jacr[:, dadr]
            d_axis = self.d_axis
            d_axis[0] = w[1] * axis[2] - w[2] * axis[1]
            d_axis[1] = w[2] * axis[0] - w[0] * axis[2]
            d_axis[2] = w[0] * axis[1] - w[1] * axis[0]
            turns = 1 if normal is None else 2
            jac = np.empty((3 + turns + len(deficit), len(dadr)))
            jac[:3] = self.jacp[:, dadr]
            jac[3] = (ANGLE_WEIGHT_M / length) * (along @ d_axis)
            if normal is not None:
                jac[4] = (ANGLE_WEIGHT_M / length) * (normal @ d_axis)
            if len(deficit):
                jac[3 + turns:] = rows
                residual = np.concatenate([residual, deficit])
            normal_matrix = jac @ jac.T
            normal_matrix.flat[::len(residual) + 1] += DAMPING
            step = jac.T @ _gesv(normal_matrix, residual, overwrite_a=1)[2]
            if with_clearance:
                step *= min(1.0, max_step / max(math.sqrt(float(step @ step)), 1e-12))
            data.qpos[self.qadr] = np.minimum(np.maximum(data.qpos[self.qadr] + step, lo), hi)
            mujoco.mj_kinematics(model, data)


def placement_clearance(model: mujoco.MjModel, joints: Sequence[str] = HAND_JOINTS, *,
                        margin_m: float = CLEARANCE_M,
                        weight: float = CLEARANCE_WEIGHT) -> Clearance:
    """The pairs of the penetration check (:func:`violinist.sim.checks.penetration_pairs`) that
    ``joints`` change: a geom they move (the bow's, the hand's box and fingers, the arm's)
    against one that they do not (the violin's, the body's), ``margin_m`` apart."""
    joint_bodies = {int(model.jnt_bodyid[named_id(model, mujoco.mjtObj.mjOBJ_JOINT, j,
                                                  BowPlacementError)]) for j in joints}
    moved = set()  # the bodies the joints move
    for body in range(model.nbody):
        b = body
        while b > 0 and b not in joint_bodies:
            b = int(model.body_parentid[b])
        if b > 0:
            moved.add(body)
    pairs = []
    for a, b in penetration_pairs(model):
        a_moves, b_moves = (int(model.geom_bodyid[g]) in moved for g in (a, b))
        if a_moves != b_moves:
            mover, obstacle = (a, b) if a_moves else (b, a)
            pairs.append((model.geom(mover).name, model.geom(obstacle).name))
    return Clearance(pairs=tuple(pairs), margin_m=margin_m, weight=weight)


def _planned_double_stops(double_stops: np.ndarray | None, plan: np.ndarray) -> np.ndarray:
    """(T,) bool: the frames whose plan bows its string and the next one (all False without
    a plan of double stops; never on the E string, which has no next one)."""
    if double_stops is None:
        return np.zeros(len(plan), dtype=bool)
    double = np.asarray(double_stops)
    if double.shape != plan.shape:
        raise BowPlacementError(f"the double stops must be ({len(plan)},), got {double.shape}")
    return double.astype(bool) & (plan >= 0) & (plan < len(STRINGS) - 1)


def _planned_strings(strings: np.ndarray | None, frames: int) -> np.ndarray:
    """The per-frame plan as (T,) int64 in -1..3 (all -1 when there is none)."""
    if strings is None:
        return np.full(frames, -1, dtype=np.int64)
    plan = np.asarray(strings)
    if plan.shape != (frames,) or not np.issubdtype(plan.dtype, np.integer):
        raise BowPlacementError(f"the string plan must be ({frames},) integers, got "
                                f"{plan.shape} {plan.dtype}")
    if plan.size and (plan.min() < -1 or plan.max() >= len(STRINGS)):
        raise BowPlacementError(f"planned strings must be -1 (none) or 0-{len(STRINGS) - 1}")
    return plan.astype(np.int64)


def _string_frames(model: mujoco.MjModel, qpos0: np.ndarray, bridge_distance: float,
                   violin: int, mocap: np.ndarray | None
                   ) -> tuple[np.ndarray, np.ndarray, list[tuple[np.ndarray, ...]]]:
    """Each string's sounding point (4, 3) and nut-ward direction (4, 3) in the violin's
    frame, and for each pair of neighbouring strings (G-D, D-A, A-E, by the lower one's index)
    its double-stop contact point (from the violin's origin), the two directions' mean and
    its bowing frame's normal: fixed to the violin, so computed once and moved with it."""
    data = mujoco.MjData(model)
    data.qpos[:] = qpos0
    if mocap is not None:
        data.mocap_pos[:] = mocap[0, :, :3]
        data.mocap_quat[:] = mocap[0, :, 3:]
    mujoco.mj_kinematics(model, data)
    rot, origin = data.xmat[violin].reshape(3, 3), data.xpos[violin]
    segments = string_segments(model, data)
    points, along = [], []
    for name in STRINGS:
        nut, bridge = segments[name]
        points.append(bowing_frame(model, data, (name,), bridge_distance)[0])
        along.append((nut - bridge) / np.linalg.norm(nut - bridge))
    pairs = []
    for k in range(len(STRINGS) - 1):
        contact, _, normal = bowing_frame(model, data, STRINGS[k:k + 2], bridge_distance)
        mean = along[k] + along[k + 1]
        pairs.append(((contact - origin) @ rot, (mean / np.linalg.norm(mean)) @ rot,
                      normal @ rot))
    return (np.array(points) - origin) @ rot, np.array(along) @ rot, pairs


def _choose_string(points: np.ndarray, h0: np.ndarray, h1: np.ndarray, current: int) -> int:
    """Index of the string to bow: the one whose sounding point (of ``points`` (4, 3)) is
    nearest to the hair segment h0-h1, with hysteresis."""
    axis = h1 - h0
    u = np.clip((points - h0) @ axis / (axis @ axis), 0.0, 1.0)
    dist = np.linalg.norm(points - (h0 + u[:, None] * axis), axis=1)
    best = int(np.argmin(dist))
    if current < 0 or dist[best] < dist[current] - STRING_SWITCH_M:
        return best
    return current
