"""The left hand's fingers of a body fitted to a skeleton, kept out of the violin.

A body fitted to a 15-joint skeleton (the a2b source: :func:`violinist.sim.ik.retarget_skeleton`)
places the left hand by its wrist and elbow alone and leaves the fingers and the thumb at
their home angles, which were solved for the home pose's hand: wherever the skeleton carries
the hand elsewhere, phalanges end up inside the neck and the fingerboard.
:func:`clear_left_fingers` moves the fingers' and the thumb's joints, frame by frame, out by
the performer's left-hand clearance, each fingertip kept as near as that allows to where the
fitted pose put it. Where the fitted wrist puts the knuckles themselves against the neck, so
that the fingers alone leave a phalanx more than :data:`TURN_DEPTH_M` inside, the hand turns
too in those frames (forearm pronation, wrist flexion and deviation: the joints that leave the
wrist point, and so the skeleton's 15 joints, where they are), eased in and out over
:data:`TURN_EASE_FRAMES` frames.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

import violinist.sim  # noqa: F401  (sets MUJOCO_GL before mujoco is imported)
import mujoco

from violinist.sim.body import LEFT_FINGER_TIPS, LEFT_THUMB_JOINTS, Violinist, is_digit_geom
from violinist.sim.checks import digit_depths
from violinist.sim.ik import Clearance, track_sites
from violinist.sim.performer_setup import FINGER_JOINTS, LEFT_CLEARANCE_M, left_hand_clearance

CLEAR_STEPS_PER_FRAME = 2
"""IK iterations per frame (warm-started from the previous frame; a frame with nothing near
the violin stops at once, as its fingertips are already where they should be). On the a2b
source's three shared recordings 4, or up to 16 more where a phalanx stays 3 mm past its
clearance, leave about as many frames inside as 2 (those where the fitted wrist puts the knuckles
themselves against the neck), in up to twice the time."""
TIP_WEIGHT = 0.02
"""IK weight of each fingertip's own position against the clearance's
(:data:`violinist.sim.performer_setup.LEFT_CLEARANCE_WEIGHT`): the fingers give way. On the
five A2B motions of the shared recordings (the shipped checkpoint on all three, the held-out
ones of ``make a2b-study`` on the Double and the Andante, the IK's right arm), 0.05 left a
phalanx more than 3 mm inside in 7 frames each of the shipped checkpoint's Double and Borea
(one of them, after the hand's turn, more than 5 mm); 0.02 leaves none in any, so the hand
turns nowhere there, with the fingertips a mean 14.5-16.5 mm from where the fitted pose put them
(0.05: 13.7-14.9 mm) and the largest step of a finger joint between frames 19-42 deg (0.05:
26-100 deg)."""
HAND_TURN_JOINTS: tuple[str, ...] = ("l_forearm_pro", "l_wrist_flex", "l_wrist_dev")
"""The left arm's joints that turn the hand about the wrist point."""
TURN_DEPTH_M = 0.003
"""A frame whose fingers alone leave a phalanx deeper than this (m, less its allowance) inside
the violin turns the hand too: below the 5 mm that the evaluation counts."""
TURN_EASE_FRAMES = 5
"""Frames on each side of such frames over which the hand's turn comes in and goes out."""
TURN_STEPS_PER_FRAME: tuple[int, ...] = (8, 32, 128)
"""IK iterations per frame where the hand turns: a first pass, then for the frames a pass left
deep, again with more."""
TURN_FIRST_FRAME_STEPS = 40
"""IK iterations on the first frame of such a run (a motion's first frame may be deep)."""


def clear_left_fingers(model: mujoco.MjModel, qpos: np.ndarray) -> np.ndarray:
    """(T, nq) poses ``qpos`` (T, nq) with only the left fingers' and thumb's joints changed,
    so that their phalanges keep the performer's left-hand clearance from the violin
    (:func:`violinist.sim.performer_setup.left_hand_clearance`, :data:`LEFT_CLEARANCE_M`),
    and the hand's :data:`HAND_TURN_JOINTS` in and around the frames where that leaves a
    phalanx deeper than :data:`TURN_DEPTH_M` inside."""
    qpos = np.asarray(qpos, dtype=np.float64)
    violinist = Violinist(model)
    tips = np.stack([violinist.site_positions(q, LEFT_FINGER_TIPS) for q in qpos])
    targets = {site: tips[:, k] for k, site in enumerate(LEFT_FINGER_TIPS)}
    weights = {site: TIP_WEIGHT for site in LEFT_FINGER_TIPS}
    cleared = track_sites(model, targets, FINGER_JOINTS + LEFT_THUMB_JOINTS, qpos[0],
                          steps_per_frame=CLEAR_STEPS_PER_FRAME,
                          first_frame_steps=CLEAR_STEPS_PER_FRAME,
                          weights=weights, clearance=_digit_clearance(model), base=qpos)
    # The hand turns too where the fingers alone could not clear, with more iterations for the
    # frames a pass leaves deep (a frame that comes suddenly near the neck needs them).
    depths = _depths(model, cleared)
    for steps in TURN_STEPS_PER_FRAME:
        if not depths.any():
            break
        cleared, depths = _turned(model, targets, weights, cleared, depths, steps)
    return cleared


def _depths(model: mujoco.MjModel, poses: np.ndarray) -> np.ndarray:
    """(T,) m: per frame of ``poses`` the deepest left phalanx (less its allowance) where it is
    deeper than :data:`TURN_DEPTH_M`, else 0."""
    return digit_depths(model, poses, ("left_arm",), penetration_depth=TURN_DEPTH_M)[0]


def _turned(model: mujoco.MjModel, targets: dict[str, np.ndarray], weights: dict[str, float],
            poses: np.ndarray, depths: np.ndarray, steps: int
            ) -> tuple[np.ndarray, np.ndarray]:
    """``poses`` (T, nq) with the fingers, the thumb and the hand's turn solved again, at
    ``steps`` IK iterations a frame, over each run of deep frames (``depths`` (T,) > 0, from
    :func:`_depths`) widened by the ease on both sides, from the pose before it; the hand's
    turn fades out over the frames after the run's last deep one, the fingers solved again
    over them. A run keeps its new poses only where they leave less depth in it in all.
    Returns the poses and their depths (as ``depths``; only the runs' frames measured again)."""
    deep = depths > 0
    turned, depths = poses.copy(), depths.copy()
    joints = FINGER_JOINTS + LEFT_THUMB_JOINTS + HAND_TURN_JOINTS
    hand = Violinist(model).qpos_addresses(HAND_TURN_JOINTS)
    clearance = left_hand_clearance(model, LEFT_CLEARANCE_M)
    fingers_clearance = _digit_clearance(model)
    widened = np.convolve(deep, np.ones(2 * TURN_EASE_FRAMES + 1))[
        TURN_EASE_FRAMES:TURN_EASE_FRAMES + len(deep)] > 0
    edges = np.flatnonzero(np.diff(np.concatenate([[0], widened.astype(np.int8), [0]])))
    for first, stop in zip(edges[::2], edges[1::2]):
        run = slice(first, stop)
        solved = track_sites(model, {site: path[run] for site, path in targets.items()},
                             joints, poses[first], steps_per_frame=steps,
                             first_frame_steps=max(steps, TURN_FIRST_FRAME_STEPS),
                             weights=weights, clearance=clearance, base=poses[run])
        turned[run] = solved
        last = first + int(np.flatnonzero(deep[run])[-1])  # the run's last deep frame
        if stop > last + 1:
            # The hand's turn fades out after it, and the fingers, solved again over those
            # frames, follow the hand as it turns back.
            tail = slice(last + 1, stop)
            faded = poses[tail].copy()
            fade = np.linspace(1.0, 0.0, stop - last)[1:, None]
            faded[:, hand] += fade * (solved[last + 1 - first:, hand] - poses[tail][:, hand])
            turned[tail] = track_sites(
                model, {site: path[tail] for site, path in targets.items()},
                FINGER_JOINTS + LEFT_THUMB_JOINTS, turned[last], steps_per_frame=steps,
                first_frame_steps=steps, weights=weights, clearance=fingers_clearance,
                base=faded)
        now = _depths(model, turned[run])
        if now.sum() < depths[run].sum():
            depths[run] = now
        else:
            turned[run] = poses[run]  # no better: the run as it was
    return turned, depths


def _digit_clearance(model: mujoco.MjModel) -> Clearance:
    """The left-hand clearance's pairs of a phalanx (the arm's and the palm's geoms do not
    move with the fingers)."""
    full = left_hand_clearance(model, LEFT_CLEARANCE_M)
    keep = [k for k, (hand, _) in enumerate(full.pairs) if is_digit_geom(hand)]
    return replace(full, pairs=tuple(full.pairs[k] for k in keep),
                   allowances_m=tuple(full.allowances_m[k] for k in keep))
