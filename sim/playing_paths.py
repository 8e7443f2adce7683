"""Per-frame paths of the bow and the stopping finger, from a bowing plan (no model needed).

- :func:`bow_string_coordinate`: the bowed string as a continuous coordinate ``s`` (0 = G ..
  3 = E; ``i + 0.5`` is the double stop on strings ``i`` and ``i + 1``), crossings smoothed,
  kept where the hair touches the annotated string(s).
- :func:`bow_lift_profile`, :func:`bow_positions`: how far the bow is lifted, where along the
  hair it meets the strings (carried to mid-bow after the last stroke).
- :func:`finger_lane`: the stopping finger's string coordinate; :func:`hand_lane`: the string
  coordinate the hand lies over (a chord's middle); :func:`hand_places`: where the hand lies
  along the string (its position); :func:`finger_paths`: each of the four fingers' string,
  place and lift.
"""

from __future__ import annotations

import numpy as np

from violinist.models.errors import PerformerError
from violinist.models.music import NUM_FINGERS, POSITION_FIRST_FINGER_SEMITONES, STRINGS
from violinist.sim.bowing_plan import (BOW_POSITION_MAX, BOW_POSITION_MIN, FINGER_GLIDE_S, BowingPlan,
                                      stopping_position)

CROSSING_KERNEL: tuple[float, ...] = (1 / 16, 4 / 16, 6 / 16, 4 / 16, 1 / 16)
"""Binomial kernel that smooths the string coordinate: a crossing takes about four frames
(0.13 s at 30 fps), centred on the note boundary, so the frame before a one-string crossing
is still on the old string and the frame after it on the new one."""
MAX_STRING_STEP = 1.5
"""Largest change of the string coordinate from one frame to the next, where contact allows
(strings per frame: a bow-plane turn of about 27 degrees in 1/30 s, a chord's quick roll)."""
STEP_LIMIT_ROUNDS = 16
"""Rounds of clamping and step spreading in :func:`bow_string_coordinate`."""
LIFT_RAMP_S = 0.12
"""The bow (or a finger) takes this long to rise off, or settle on, the strings (s)."""
REST_POSITION = 0.5
"""Bow position the lifted bow is carried to after the last stroke (mid-bow, where the arm
is relaxed and clear of the violin)."""
REST_CARRY_S = 0.6
"""Time the bow takes to reach :data:`REST_POSITION` once lifted after the last stroke (s)."""

STRING_KNOTS = np.arange(2 * len(STRINGS) - 1) * 0.5
"""String coordinates of the bowing-frame knots: G, GD, D, DA, A, AE, E."""



def bow_string_coordinate(plan: BowingPlan, touch_ranges: np.ndarray) -> np.ndarray:
    """(T,) string coordinate (0 G .. 3 E, ``i + 0.5`` the double stop on ``i, i + 1``).

    The plan's strings, crossings smoothed by :data:`CROSSING_KERNEL`; then, alternately,
    every sounding frame is clamped into the interval of coordinates where the hair touches
    its string(s) (``touch_ranges`` (7, 2), one row per knot G, GD, D, .., E, e.g.
    :attr:`BowGeometry.touch_ranges`) and steps over :data:`MAX_STRING_STEP` per frame are
    spread onto the neighbouring frames. The clamp has the last word: contact wins over the
    step limit where both cannot hold (a leap from the E string to a G-D double stop).
    """
    touch_ranges = np.asarray(touch_ranges, dtype=np.float64)
    if touch_ranges.shape != (len(STRING_KNOTS), 2):
        raise PerformerError(f"touch_ranges must have shape ({len(STRING_KNOTS)}, 2), "
                             f"got {touch_ranges.shape}")
    knot = 2 * plan.string_index + plan.double_stop.astype(np.int64)
    raw = 0.5 * knot
    lo = np.where(plan.sounding, touch_ranges[knot, 0], STRING_KNOTS[0])
    hi = np.where(plan.sounding, touch_ranges[knot, 1], STRING_KNOTS[-1])
    coordinate = np.clip(_smooth(raw, np.asarray(CROSSING_KERNEL)), lo, hi)
    for _ in range(STEP_LIMIT_ROUNDS):
        limited = np.clip(_limit_steps(coordinate, MAX_STRING_STEP), lo, hi)
        if np.array_equal(limited, coordinate):
            break
        coordinate = limited
    return coordinate


def bow_lift_profile(plan: BowingPlan) -> np.ndarray:
    """(T,) in [0, 1]: how far the bow is lifted (1 = the style's full lift).

    The bow is off the strings before the first stroke, after the last one, and in the gaps
    between strokes that last longer than the style's ``phrase_rest_s`` or in which the plan
    carries the bow to a new place; it rises and settles over :data:`LIFT_RAMP_S`.
    """
    T = plan.num_frames
    strokes = plan.strokes
    if not strokes:
        return np.ones(T)
    lifted = np.zeros(T, dtype=bool)
    lifted[:strokes[0][0]] = True
    lifted[strokes[-1][1]:] = True
    for (_, end, _), (start, _, _) in zip(strokes[:-1], strokes[1:]):
        if start <= end:
            continue
        gap_s = (start - end) / plan.fps
        carried = np.ptp(plan.bow_position[end:start + 1]) > 1e-9
        if gap_s > plan.style.phrase_rest_s or carried:
            lifted[end:start] = True
    return _ramped(lifted, plan.fps)


def bow_positions(plan: BowingPlan) -> np.ndarray:
    """(T,) contact point along the hair (0 frog .. 1 tip): the plan's, except that after the
    last stroke the lifted bow is carried to :data:`REST_POSITION` over :data:`REST_CARRY_S`
    (once it has risen, :data:`LIFT_RAMP_S`)."""
    position = plan.bow_position.astype(np.float64).copy()
    if not plan.strokes:
        return position
    end = plan.strokes[-1][1]
    after = np.arange(position.size - end) / plan.fps
    carry = _smoothstep((after - LIFT_RAMP_S) / REST_CARRY_S)
    last = position[end - 1]
    position[end:] = last + (REST_POSITION - last) * carry
    return position


FROG_COMPRESSION = 0.15
"""Fraction of the hair above the frog limit over which :func:`within_frog_reach` takes up
the plan's positions below that limit (above it the plan's positions are played as they are)."""


def within_frog_reach(position: np.ndarray, coordinate: np.ndarray, lifted: np.ndarray,
                      knots: np.ndarray, frog_limit: np.ndarray) -> np.ndarray:
    """(T,) bow positions ``position`` (0 frog .. 1 tip) kept where the arm can hold the hair
    on the string (see :func:`violinist.sim.performer_setup.frog_limits`): the plan's
    positions from BOW_POSITION_MIN to ``limit + FROG_COMPRESSION`` are mapped linearly onto
    [limit, limit + FROG_COMPRESSION]; higher ones are unchanged.

    A frame's own limit is ``frog_limit`` at string coordinates ``knots`` interpolated at its
    ``coordinate`` (T,), never below BOW_POSITION_MIN. One limit, the highest of its frames',
    holds over each run of frames with the bow on the strings (``lifted`` (T,) bool false),
    so the map is one increasing function over a run and a stroke turns exactly where the
    plan's does; while the bow is lifted the limit moves linearly to the next run's.
    Identity where every limit is at most BOW_POSITION_MIN."""
    position = np.asarray(position, dtype=np.float64)
    own = np.maximum(np.interp(coordinate, knots, frog_limit), BOW_POSITION_MIN)
    played = ~np.asarray(lifted, dtype=bool)
    edges = np.flatnonzero(np.diff(np.concatenate([[0], played.astype(np.int8), [0]])))
    limit = own.copy()
    if edges.size:
        frames, values = [], []
        for a, b in zip(edges[::2], edges[1::2]):
            limit[a:b] = own[a:b].max()
            frames += [a, b - 1]
            values += [limit[a], limit[a]]
        rest = np.flatnonzero(~played)
        limit[rest] = np.interp(rest, frames, values)
    top = limit + FROG_COMPRESSION
    squeezed = limit + (position - BOW_POSITION_MIN) * (top - limit) / (top - BOW_POSITION_MIN)
    return np.where(position < top, squeezed, position)


def finger_lane(plan: BowingPlan) -> np.ndarray:
    """(T,) string coordinate of the stopping finger (0 G .. 3 E): the plan's left-hand string,
    moving to the next string in a straight line over the plan's finger glide
    (:data:`violinist.sim.bowing_plan.FINGER_GLIDE_S`, at most half the previous note) that ends at
    the new note's first frame, so the finger is in place when the note starts."""
    return _glided(plan.left_string_index.astype(np.float64), plan.fps)


def hand_lane(plan: BowingPlan) -> np.ndarray:
    """(T,) string coordinate the hand is placed over (0 G .. 3 E): the stopping finger's
    (:func:`finger_lane`), or where a double stop or a chord stops notes on several strings,
    the mean of their strings, moving over the finger glide as it does."""
    lane = plan.left_string_index.astype(np.float64)
    total = np.where(plan.finger > 0, lane, 0.0)
    count = (plan.finger > 0).astype(np.float64)
    for _, string, finger, _ in plan.other_stops():
        stopped = (finger > 0) & (string >= 0)
        total += np.where(stopped, string, 0.0)
        count += stopped
    several = count > 1
    lane[several] = total[several] / count[several]
    return _glided(lane, plan.fps)


def hand_places(plan: BowingPlan) -> np.ndarray:
    """(T,) where the hand lies along the string (fraction from the nut): the first finger's
    place in the plan's position (:data:`violinist.models.music.POSITION_FIRST_FINGER_SEMITONES`),
    shifting to a new position over the finger glide that ends at the note that needs it."""
    first = np.asarray(POSITION_FIRST_FINGER_SEMITONES, dtype=np.float64)[plan.position - 1]
    return _glided(stopping_position(first, 0.0), plan.fps)


def finger_paths(plan: BowingPlan) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per finger 1-4, per frame: string coordinate, place along the string (fraction from
    the nut) and how far it is raised (0 on the string .. 1 the style's finger lift), each
    (4, T).

    A finger the plan names (``finger``, and a double stop's or a chord's ``second_finger``,
    ``third_finger``, ``fourth_finger``) lies on its string at its stopping
    place (with the plan's glides and vibrato) on every sounding frame; the others rest above
    the hand's string (:func:`finger_lane`) over the middle of their own pair of semitones in
    the plan's position (:func:`hand_places`' position), rising off and settling over
    :data:`LIFT_RAMP_S` in the frames around their notes."""
    T = plan.num_frames
    first = np.asarray(POSITION_FIRST_FINGER_SEMITONES, dtype=np.float64)[plan.position - 1]
    lane = np.tile(finger_lane(plan), (NUM_FINGERS, 1))
    place = np.empty((NUM_FINGERS, T))
    down = np.zeros((NUM_FINGERS, T), dtype=bool)
    stopped = plan.finger_position > 0.0
    for f in range(1, NUM_FINGERS + 1):
        place[f - 1] = stopping_position(first + 2 * (f - 1) - 0.5, 0.0)
        main = stopped & (plan.finger == f)
        lane[f - 1, main] = plan.left_string_index[main]
        place[f - 1, main] = plan.finger_position[main]
        down[f - 1] = main
        for _, strings, fingers, places in plan.other_stops():
            other = (strings >= 0) & (fingers == f) & ~down[f - 1]
            lane[f - 1, other] = strings[other]
            place[f - 1, other] = places[other]
            down[f - 1] |= other
    lift = np.stack([_ramped(~d, plan.fps) for d in down])
    return lane, place, lift


def _glided(values: np.ndarray, fps: float) -> np.ndarray:
    """(T,) ``values`` with each change spread linearly over the finger glide that ends at
    the changed frame (at most half the previous run)."""
    changes = np.flatnonzero(np.diff(values)) + 1
    if changes.size == 0:
        return values.copy()
    glide = max(1, int(round(FINGER_GLIDE_S * fps)))
    previous = np.diff(np.concatenate([[0], changes]))
    start = changes - np.minimum(glide, previous // 2)
    knots = np.concatenate([[0], np.stack([start, changes], axis=1).ravel(), [values.size - 1]])
    held = np.concatenate([[values[0]], np.stack([values[changes - 1], values[changes]],
                                                 axis=1).ravel(), [values[-1]]])
    return np.interp(np.arange(values.size), knots, held)


def _smooth(signal: np.ndarray, kernel: np.ndarray) -> np.ndarray:
    """Centred convolution with a normalised odd-length ``kernel``, edges held."""
    half = len(kernel) // 2
    padded = np.pad(signal, half, mode="edge")
    return np.convolve(padded, kernel / kernel.sum(), mode="valid")


def _limit_steps(signal: np.ndarray, max_step: float, max_passes: int = 64) -> np.ndarray:
    """Spread steps larger than ``max_step`` over the neighbouring frames, symmetrically: each
    pass moves both ends of every too-large step toward each other by half the excess."""
    out = signal.astype(np.float64).copy()
    for _ in range(max_passes):
        step = np.diff(out)
        excess = np.abs(step) - max_step
        bad = excess > 1e-12
        if not bad.any():
            break
        shift = np.where(bad, 0.5 * np.sign(step) * excess, 0.0)
        out[:-1] += shift
        out[1:] -= shift
    return out


def _ramped(mask: np.ndarray, fps: float) -> np.ndarray:
    """(T,) in [0, 1]: 1 inside ``mask`` farther than :data:`LIFT_RAMP_S` from its edges,
    rising and falling smoothly (smoothstep) across that time, 0 outside."""
    ramp = max(1.0, LIFT_RAMP_S * fps)
    return _smoothstep(np.minimum(1.0, _distance_from(~mask) / ramp))


def _distance_from(mask: np.ndarray) -> np.ndarray:
    """(T,) frames from each frame to the nearest frame where ``mask`` is True (0 there; inf
    when ``mask`` is all False)."""
    index = np.arange(mask.size, dtype=np.float64)
    last = np.maximum.accumulate(np.where(mask, index, -np.inf))
    following = np.minimum.accumulate(np.where(mask, index, np.inf)[::-1])[::-1]
    return np.minimum(index - last, following - index)


def _smoothstep(x: np.ndarray) -> np.ndarray:
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)
