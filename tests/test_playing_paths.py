"""Per-frame paths from a bowing plan: the string coordinate keeps contact and limits its steps,
the bow's lift, its position after the last stroke, the finger's hover and lane."""

from __future__ import annotations

import numpy as np
import pytest

from violinist.models.errors import PerformerError
from violinist.models.notes import Note
from violinist.sim.bowing_plan import plan_bowing
from violinist.sim.playing_paths import (MAX_STRING_STEP, REST_POSITION, bow_lift_profile,
                                         bow_positions, bow_string_coordinate, finger_lane,
                                         finger_paths, hand_lane, hand_places)
from test_playing_geometry import geometry, violinist  # noqa: F401  (fixtures)


def test_string_coordinate_keeps_contact_and_limits_steps(geometry) -> None:
    # B5 (E string) then a G3+D4 double stop then B5: leaps that the step limit cannot fully
    # spread; then A4 and D4, a one-string crossing at frame 45.
    notes = [Note(0.0, 0.3, 83), Note(0.3, 0.6, 55), Note(0.3, 0.6, 62), Note(0.6, 1.0, 83),
             Note(1.0, 1.5, 69), Note(1.5, 2.0, 62)]
    plan = plan_bowing(notes)
    assert plan.note_strings == (3, 0, 1, 3, 2, 1)
    s = bow_string_coordinate(plan, geometry.touch_ranges)
    knot = 2 * plan.string_index + plan.double_stop
    lo, hi = geometry.touch_ranges[knot].T
    sounding = plan.sounding
    assert np.all((s[sounding] >= lo[sounding] - 1e-12) & (s[sounding] <= hi[sounding] + 1e-12))
    steps = np.abs(np.diff(s))
    # One-string crossings (A -> D) stay under the limit; only the E <-> G-D leaps exceed it,
    # by no more than the contact ranges force.
    assert steps[25:].max() <= MAX_STRING_STEP + 1e-9
    assert steps[8] > MAX_STRING_STEP                         # E -> G-D at frame 9
    forced = (lo[1:] - hi[:-1]).clip(min=0) + (lo[:-1] - hi[1:]).clip(min=0)
    assert np.all(steps <= np.maximum(MAX_STRING_STEP, forced) + 1e-9)
    with pytest.raises(PerformerError):
        bow_string_coordinate(plan, np.zeros((4, 2)))


def test_lift_and_hover_profiles_on_a_hand_made_plan() -> None:
    plan = plan_bowing([Note(0.0, 1.0, 59), Note(1.0, 2.0, 69), Note(3.0, 4.0, 59)],
                       num_frames=150)
    lift = bow_lift_profile(plan)
    assert np.all(lift[:60] == 0.0)                          # on the string while playing
    assert lift[75] == pytest.approx(1.0)                    # lifted in the 1 s rest
    assert np.all(lift[90:120] == 0.0) and lift[-1] == pytest.approx(1.0)
    assert np.all(np.abs(np.diff(lift)) < 0.5)               # rises and settles smoothly
    position = bow_positions(plan)
    np.testing.assert_array_equal(position[:120], plan.bow_position[:120])
    assert position[-1] == pytest.approx(REST_POSITION)       # carried to mid-bow in 1 s
    # B3 on the G string is the 2nd finger in first position; A4 is open.
    lanes, places, lifts = finger_paths(plan)
    assert np.all(lifts[1, :30] == 0.0) and lifts[1, 45] == pytest.approx(1.0)
    np.testing.assert_allclose(places[1, :30], plan.finger_position[:30])
    assert np.all(lanes[1, :30] == 0.0)
    for f in (0, 2, 3):                        # the others rest above their own notes
        assert np.all(lifts[f] == pytest.approx(1.0))
        np.testing.assert_allclose(places[f], 1 - 2 ** (-(2 + 2 * f - 0.5) / 12))
    np.testing.assert_allclose(hand_places(plan), 1 - 2 ** (-2 / 12))  # first position
    lane = finger_lane(plan)
    assert lane[0] == 0.0 and lane[30] == 2.0 and 0.0 < lane[29] < 2.0
    np.testing.assert_array_equal(hand_lane(plan), lane)  # single notes: the finger's string


def test_the_hand_lies_over_the_middle_of_a_chords_stopped_strings() -> None:
    # B3 alone (G string, finger 2), then B3-F#4-D5-B5 (every string stopped), then D4-B4
    # (the D open: one stopped string), then B3-F#4 (G and D stopped).
    notes = [Note(0.0, 1.0, 59), Note(1.0, 2.0, 59), Note(1.0, 2.0, 66), Note(1.0, 2.0, 74),
             Note(1.0, 2.0, 83), Note(2.0, 3.0, 62), Note(2.0, 3.0, 71), Note(3.0, 4.0, 59),
             Note(3.0, 4.0, 66)]
    plan = plan_bowing(notes, num_frames=120)
    lane, fingers = hand_lane(plan), finger_lane(plan)
    assert lane[15] == fingers[15] == 0.0
    assert fingers[45] == 3.0 and lane[45] == pytest.approx(1.5)   # the chord: G to E
    assert lane[75] == fingers[75] == 2.0                          # one stopped note
    assert lane[105] == pytest.approx(0.5) and fingers[105] == 1.0  # G and D
    assert np.all(np.abs(np.diff(lane)) <= 1.5)                    # glided, no jump of 3


def test_within_frog_reach_takes_up_the_frog_end_above_the_limit() -> None:
    from violinist.sim.bowing_plan import BOW_POSITION_MAX, BOW_POSITION_MIN
    from violinist.sim.playing_paths import FROG_COMPRESSION, within_frog_reach

    knots = np.array([0.0, 3.0])
    limit = np.array([0.0, 0.2])            # G: no limit; E: 0.2
    lo, hi, top = BOW_POSITION_MIN, BOW_POSITION_MAX, 0.2 + FROG_COMPRESSION
    # Two runs on the strings with a lifted frame between: the first on the G string only
    # (identity), the second crossing from G to E, which takes the E string's limit throughout.
    position = np.array([lo, 0.5, hi, 0.1, lo, 0.2, 0.5, hi])
    coordinate = np.array([0.0, 0.0, 0.0, 1.5, 0.0, 0.0, 0.0, 3.0])
    lifted = np.array([False, False, False, True, False, False, False, False])
    out = within_frog_reach(position, coordinate, lifted, knots, limit)
    np.testing.assert_allclose(out[:3], position[:3])
    np.testing.assert_allclose(out[4:], [0.2, 0.2 + 0.15 * (top - 0.2) / (top - lo), 0.5, hi])
    mid = 0.125                              # the lifted frame: the limit half-way
    np.testing.assert_allclose(out[3], mid + 0.05 * FROG_COMPRESSION / (mid + FROG_COMPRESSION - lo))
    # Within a run the map is one increasing function: the stroke turns where the plan's turns.
    u = np.concatenate([np.linspace(lo, hi, 25), np.linspace(hi, lo, 25)])
    s = np.linspace(0.0, 3.0, 50)
    out = within_frog_reach(u, s, np.zeros(50, bool), knots, limit)
    assert np.all(np.diff(out[:25]) > 0) and np.all(np.diff(out[25:]) < 0)
    assert out.min() >= 0.2 - 1e-12
