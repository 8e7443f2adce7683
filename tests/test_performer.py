"""The score-informed performer: hand-made three-note plans played on the MuJoCo violinist
(bow direction, string levels, contact, left hand), the kinematic checks, determinism and
styles; the Bach Violin Dataset's recordings (slow) with bow changes against the onsets."""

from __future__ import annotations


import numpy as np
import pytest

import violinist.sim  # noqa: F401  (sets MUJOCO_GL before mujoco is imported)

from violinist.models.errors import ScoreError
from violinist.models.notes import Note
from violinist.models.skeleton import JOINT_NAMES, bone_lengths
from violinist.sim.body import LEFT_FINGER_TIPS, RIGHT_ARM_JOINTS, BodyScale, Violinist
from violinist.models.music import STRINGS
from violinist.sim.bow import (bow_contact, hair_segment, segment_distance, string_point,
                               string_segments)
from violinist.sim.bowing_plan import plan_bowing
from violinist.sim.checks import (FINGER_STOP_TOLERANCE_M, finger_stop_report, passes,
                                  plan_stops)
from violinist.sim.performer import (PerformerError, PerformerStyle, perform, random_style,
                                     string_names)
from violinist.sim.playing_paths import bow_lift_profile

FPS = 30
G3, A4, D4 = 55, 69, 62
THREE_NOTES = [Note(0.0, 1.0, G3), Note(1.0, 2.0, A4), Note(2.0, 3.0, D4)]
"""G3 (open G), A4 (open A), D4 (open D): one second each, legato."""
STOPPED_NOTES = [Note(0.0, 1.0, 59), Note(1.0, 2.0, 72), Note(2.0, 3.0, 66)]
"""B3 (G string, 4 semitones), C5 (A string, 3), F#4 (D string, 4): the finger stops each."""
NOTE_FRAMES = [(0, 30), (30, 60), (60, 90)]
EDGE = 3
"""Frames at each end of a note left out where a crossing or a finger move may be under way."""


def _interior(note: int) -> range:
    a, b = NOTE_FRAMES[note]
    return range(a + EDGE, b - EDGE)


@pytest.fixture(scope="module")
def three():
    return perform(THREE_NOTES, PerformerStyle(), seed=0)


@pytest.fixture(scope="module")
def stopped():
    return perform(STOPPED_NOTES, PerformerStyle(), seed=0)


@pytest.fixture(scope="module")
def violinist(three) -> Violinist:
    return Violinist(three.model)


def _contacts(performance, violinist: Violinist, frames) -> list:
    return [bow_contact(performance.model, violinist.forward(performance.qpos[t]))
            for t in frames]


# --- the three-note plan ------------------------------------------------------------------
def test_plan_and_annotations_of_the_three_notes(three) -> None:
    T = three.num_frames
    assert T == 3 * FPS + 15                      # three seconds plus the plan's 0.5 s tail
    assert three.qpos.shape == (T, three.model.nq)
    assert three.skeleton.joints.shape == (T, len(JOINT_NAMES), 3)
    ann = three.skeleton.annotations
    for key in ("string", "double_stop", "bow_direction", "bow_position", "bow_speed",
                "sounding", "pitch", "finger_position", "left_string", "qpos"):
        assert len(ann[key]) == T, key
    for note, (string, pitch) in enumerate([(0, G3), (2, A4), (1, D4)]):
        a, b = NOTE_FRAMES[note]
        assert np.all(ann["string"][a:b] == string)
        assert np.all(ann["pitch"][a:b] == pitch)
        assert np.all(ann["sounding"][a:b])
    assert np.all(ann["string"][90:] == -1) and not ann["sounding"][90:].any()
    assert not ann["double_stop"].any()
    assert three.string_names[:90] == ["G"] * 30 + ["A"] * 30 + ["D"] * 30


def test_bow_direction_alternates_and_the_bow_moves_that_way(three, violinist) -> None:
    assert [d for _, _, d in three.plan.strokes] == [1, -1, 1]
    ann = three.skeleton.annotations
    for note, direction in enumerate([1, -1, 1]):
        a, b = NOTE_FRAMES[note]
        assert np.all(ann["bow_direction"][a:b] == direction)
        # The measured contact point along the hair moves toward the tip on a down-bow.
        positions = np.array([c.position for c in _contacts(three, violinist, range(a + 1, b))])
        steps = np.diff(positions)
        assert np.all(direction * steps > 0), (note, steps)
        np.testing.assert_allclose(positions, ann["bow_position"][a + 1:b], atol=0.01)


def test_the_bow_hair_stays_on_the_named_string_while_each_note_sounds(three, violinist) -> None:
    for note, string in enumerate("GAD"):
        a, b = NOTE_FRAMES[note]
        for t, contact in zip(range(a, b), _contacts(three, violinist, range(a, b))):
            assert string in contact.strings, (t, contact.strings)
        # Away from the crossings the hair touches that string alone.
        for contact in _contacts(three, violinist, _interior(note)):
            assert contact.strings == (string,)
            assert contact.bridge_distance == pytest.approx(0.03, abs=1e-3)
            assert 75.0 < contact.angle <= 90.0


def test_the_right_elbow_rises_for_the_lower_strings(three, violinist) -> None:
    # The bow plane turns about the strings from the E side to the G side: on the G string
    # the hair is nearly horizontal and the frog end, the hand and the elbow are highest;
    # each string toward E tilts the bow up to the left and the right arm sinks (the
    # violinist's "arm levels"). Measured: G 1.43 m, D 1.33 m, A 1.26 m.
    elbow = violinist.site_id("right_elbow")
    height = {}
    for note, string in enumerate("GAD"):
        z = [violinist.forward(three.qpos[t]).site_xpos[elbow][2] for t in _interior(note)]
        height[string] = float(np.mean(z))
    assert height["G"] > height["D"] + 0.03 > height["A"] + 0.06


def test_the_planned_fingertip_stops_the_string_at_the_planned_place(stopped) -> None:
    violinist = Violinist(stopped.model)
    model = stopped.model
    ann = stopped.skeleton.annotations
    # B3 on the G string and F#4 on the D string: 4 semitones, the 2nd finger in first
    # position; C5 on the A string: 3 semitones, also the 2nd finger.
    for note, string in enumerate("GAD"):
        radius = float(model.geom(f"string_{string}").size[0])
        for t in range(*NOTE_FRAMES[note]):
            assert ann["left_string"][t] == STRINGS.index(string)
            assert ann["finger"][t] == 2 and ann["position"][t] == 1
            place = float(ann["finger_position"][t])
            assert 0.1 < place < 0.25
            data = violinist.forward(stopped.qpos[t])
            tip = data.site_xpos[violinist.site_id(LEFT_FINGER_TIPS[1])]
            gap = np.linalg.norm(tip - string_point(model, data, string, place))
            assert gap < radius + 0.5e-3, (t, gap)
    report = finger_stop_report(model, stopped.qpos, stopped.plan.sounding,
                                plan_stops(stopped.plan))
    assert report["stops"] == int(stopped.plan.sounding.sum())
    assert report["max_m"] < FINGER_STOP_TOLERANCE_M


def test_every_finger_of_a_four_note_chord_stops_its_string() -> None:
    """A broken chord of four stopped notes (B3, F#4, D5, B5, fingers 1-4 on G, D, A, E): all
    four fingertips on their strings at their places in every sounding frame, both the lower
    pair's roll and the top pair's hold, no left phalanx 5 mm inside anything."""
    from violinist.sim.checks import digit_penetration

    played = perform([Note(0.0, 1.5, p) for p in (59, 66, 74, 83)], PerformerStyle(), seed=0)
    plan = played.plan
    assert sorted({int(f[plan.sounding][0]) for f, _, _ in plan_stops(plan)}) == [1, 2, 3, 4]
    report = finger_stop_report(played.model, played.qpos, plan.sounding, plan_stops(plan))
    assert report["stops"] == 4 * int(plan.sounding.sum())
    assert report["max_m"] < FINGER_STOP_TOLERANCE_M
    assert digit_penetration(played.model, played.qpos, ("left_arm",),
                             penetration_depth=0.005)["frames"] == 0


def test_a_shift_over_half_the_string_leaves_no_phalanx_inside_the_fingerboard(monkeypatch
                                                                              ) -> None:
    """F#5, E6 (the fourth finger an octave up the E string), then B-flat 4 and B4 (the first
    finger near the nut): the hand jumps half the string in one frame. Warm-started from the
    high hand, the left hand's IK kept the first finger's tip phalanx 6 mm inside the
    fingerboard; solving such a frame again from the posture table's pose leaves none past
    3 mm, and the stops are still on their strings."""
    from dataclasses import replace

    import violinist.sim.performer as performer
    from violinist.sim.checks import digit_penetration

    notes = [Note(0.0, 0.3, 78), Note(0.3, 0.6, 88), Note(0.6, 1.2, 70), Note(1.2, 1.5, 71)]

    def inside(restart: bool) -> int:
        monkeypatch.setattr(performer, "STOP_REACH",
                            replace(performer.STOP_REACH, restart=restart))
        played = perform(notes, PerformerStyle(), seed=0, num_frames=60, parallel=False)
        report = finger_stop_report(played.model, played.qpos, played.plan.sounding,
                                    plan_stops(played.plan))
        assert report["max_m"] < FINGER_STOP_TOLERANCE_M
        return digit_penetration(played.model, played.qpos, ("left_arm",),
                                 penetration_depth=0.003)["frames"]

    assert inside(restart=False) > 0  # the case the restart is for
    assert inside(restart=True) == 0


def test_over_open_strings_every_finger_rests_above_the_strings(three, violinist) -> None:
    lift = three.style.finger_lift_m
    for t in [15, 45, 75]:
        data = violinist.forward(three.qpos[t])
        nut, bridge = string_segments(three.model, data)[STRINGS[three.plan.left_string_index[t]]]
        for site in LEFT_FINGER_TIPS:
            tip = data.site_xpos[violinist.site_id(site)]
            along = np.clip((tip - nut) @ (bridge - nut) / ((bridge - nut) @ (bridge - nut)),
                            0, 1)
            gap = np.linalg.norm(tip - (nut + along * (bridge - nut)))
            assert lift * 0.8 < gap < lift + 2e-3, (t, site, gap)


def test_the_performance_passes_the_kinematic_checks(three) -> None:
    report = three.report()
    assert passes(report)
    assert report["limit_violations"] == 0
    assert report["max_bone_length_std"] < 1e-6
    assert report["sounding_frames"] == 90 and report["contact_ratio"] == 1.0
    # The skeleton read from the body keeps the body's bone lengths.
    lengths = bone_lengths(three.skeleton.joints.astype(np.float64))
    np.testing.assert_allclose(lengths, np.broadcast_to(lengths[0], lengths.shape), atol=1e-5)


def test_the_torso_sways_and_carries_violin_and_arms(three, violinist) -> None:
    spine = violinist.qpos_addresses(["spine_bend", "spine_flex", "spine_twist"])
    sway = three.qpos[:, spine]
    assert np.ptp(sway, axis=0).max() > 1e-3
    home = violinist.home_qpos()
    np.testing.assert_allclose(sway, home[spine] + three.plan.sway, atol=1e-12)
    # Undoing the sway leaves the bow exactly where it was relative to the violin.
    still = three.qpos[20].copy()
    still[spine] = home[spine]
    a = bow_contact(three.model, violinist.forward(three.qpos[20]))
    b = bow_contact(three.model, violinist.forward(still))
    assert a.strings == b.strings == ("G",)
    assert a.position == pytest.approx(b.position, abs=1e-9)


def test_same_seed_same_motion_other_seed_other_sway() -> None:
    first = perform(THREE_NOTES, seed=3)
    again = perform(THREE_NOTES, seed=3)
    np.testing.assert_array_equal(first.qpos, again.qpos)
    np.testing.assert_array_equal(first.skeleton.joints, again.skeleton.joints)
    other = perform(THREE_NOTES, seed=4)
    assert np.abs(other.qpos - first.qpos).max() > 1e-3


def _raise_the_elbow(poses: np.ndarray) -> np.ndarray:
    """A stand-in refiner: the right elbow 0.1 rad more bent."""
    out = poses.copy()
    out[:, Violinist().qpos_address("r_elbow_flex")] += 0.1
    return out


def test_the_arms_side_by_side_play_as_one_after_the_other() -> None:
    """The right arm's IK (and a refiner of it) in a process of its own (``parallel``) gives
    the same motion."""
    apart = perform(THREE_NOTES, parallel=True, refine_right=_raise_the_elbow)
    together = perform(THREE_NOTES, parallel=False, refine_right=_raise_the_elbow)
    assert "arms" in apart.timings and "refine" in apart.timings
    np.testing.assert_array_equal(apart.qpos, together.qpos)
    np.testing.assert_array_equal(apart.refined_qpos, together.refined_qpos)
    elbow = Violinist().qpos_address("r_elbow_flex")
    np.testing.assert_allclose(apart.refined_qpos[:, elbow], apart.qpos[:, elbow] + 0.1)
    others = np.setdiff1d(np.arange(apart.qpos.shape[1]),
                          Violinist().qpos_addresses(RIGHT_ARM_JOINTS))
    np.testing.assert_array_equal(apart.refined_qpos[:, others], apart.qpos[:, others])
    assert perform(THREE_NOTES, parallel=True).refined_qpos is None


def _timings_in_a_pool_worker(_) -> dict:
    return perform(THREE_NOTES, parallel=True).timings


def test_a_daemonic_process_plays_the_arms_one_after_the_other() -> None:
    """A multiprocessing.Pool worker may not start a process: the arms run in turn there."""
    import multiprocessing

    with multiprocessing.get_context("fork").Pool(1) as pool:
        timings = pool.apply(_timings_in_a_pool_worker, (None,))
    assert "right_arm" in timings and "arms" not in timings


def test_a_failing_refiner_in_the_right_arms_process_raises_here() -> None:
    def fails(poses: np.ndarray) -> np.ndarray:
        raise ValueError("no policy")

    with pytest.raises(ValueError, match="no policy"):
        perform(THREE_NOTES, parallel=True, refine_right=fails)
    with pytest.raises(PerformerError, match="poses"):
        perform(THREE_NOTES, parallel=True, refine_right=lambda poses: poses[:, :3])


def test_two_styles_make_two_different_violinists() -> None:
    a, b = random_style(1), random_style(2)
    assert a == random_style(1) and a != b
    assert isinstance(a.body, BodyScale) and a.body != b.body
    one, two = perform(THREE_NOTES, a), perform(THREE_NOTES, b)
    assert one.qpos.shape == two.qpos.shape
    assert np.abs(one.qpos - two.qpos).max() > 0.05
    # Different bodies: different bone lengths, each exact over time.
    la = bone_lengths(one.skeleton.joints.astype(np.float64))
    lb = bone_lengths(two.skeleton.joints.astype(np.float64))
    assert np.abs(la[0] - lb[0]).max() > 1e-3
    for performance in (one, two):
        assert passes(performance.report())


def test_a_long_rest_lifts_the_bow_and_repeated_notes_change_bow() -> None:
    notes = [Note(0.0, 0.5, A4), Note(0.5, 1.0, A4), Note(2.5, 3.5, A4)]
    performance = perform(notes)
    plan = performance.plan
    assert [d for _, _, d in plan.strokes] == [1, -1, 1]      # a fresh down-bow after the rest
    lift = bow_lift_profile(plan)
    assert lift[:30].max() == 0.0 and lift[52] == pytest.approx(1.0) and lift[75] == 0.0
    violinist = Violinist(performance.model)
    contact = bow_contact(performance.model, violinist.forward(performance.qpos[52]))
    assert contact.strings == () and contact.distances["A"] > 0.01
    assert passes(performance.report())


def test_a_short_rest_keeps_the_bow_on_the_string() -> None:
    notes = [Note(0.0, 0.5, A4), Note(0.7, 1.2, A4)]           # 0.2 s rest: a breath, no lift
    plan = plan_bowing(notes)
    assert [d for _, _, d in plan.strokes] == [1, -1]
    lift = bow_lift_profile(plan)
    assert np.all(lift[:36] == 0.0) and lift[-1] == pytest.approx(1.0)
    performance = perform(notes)
    violinist = Violinist(performance.model)
    for t in (16, 18, 20):                                    # inside the rest
        contact = bow_contact(performance.model, violinist.forward(performance.qpos[t]))
        assert contact.strings == ("A",)


def test_notes_out_of_range_are_handled_as_the_plan_documents() -> None:
    low = perform([Note(0.0, 1.0, 43)])                      # G2: folded up to G3
    assert low.plan.folded_notes == 1 and low.skeleton.annotations["pitch"][10] == G3
    with pytest.raises(ScoreError):
        perform([Note(0.0, 1.0, 110)])                        # above G7


def test_double_stops_touch_both_strings() -> None:
    performance = perform([Note(0.0, 1.0, 62), Note(0.0, 1.0, 69)])   # D4 + A4: open D and A
    ann = performance.skeleton.annotations
    assert ann["double_stop"][:30].all() and performance.string_names[10] == "DA"
    violinist = Violinist(performance.model)
    for t in range(30):
        assert {"D", "A"} <= set(bow_contact(performance.model,
                                             violinist.forward(performance.qpos[t])).strings)


# --- misc --------------------------------------------------------------------------------------
def test_string_names() -> None:
    assert string_names(np.array([0, 1, -1, 3]), np.array([False, True, False, False])) == \
        ["G", "DA", "", "E"]


def test_bad_input_raises() -> None:
    with pytest.raises(ScoreError):
        perform([])
    with pytest.raises(PerformerError):
        perform(THREE_NOTES, style="fast")  # type: ignore[arg-type]
    with pytest.raises(PerformerError):
        PerformerStyle(bridge_distance_m=0.2)
    with pytest.raises(PerformerError):
        PerformerStyle(bow_lift_m=0.0)
    with pytest.raises(PerformerError):
        random_style(-1)


# --- the Bach Violin Dataset (real alignments) -------------------------------------------------
ONSET_WINDOW = 1
"""A bow change counts as on an onset when within this many frames (33 ms each) of one."""


def _onset_frames(audio: np.ndarray) -> np.ndarray:
    import librosa

    from violinist.models.music import HOP, SAMPLE_RATE

    return librosa.onset.onset_detect(y=audio, sr=SAMPLE_RATE, hop_length=HOP, units="frames")


def _gaps(changes: np.ndarray, onsets: np.ndarray) -> np.ndarray:
    """Frames from each change to the nearest onset."""
    return np.abs(changes[:, None] - onsets[None, :]).min(axis=1)


def _measured_reversals(performance) -> np.ndarray:
    """Frames where the measured contact point along the hair turns back. The point is
    measured against the frame's annotated (lower) string, the nearest one in rests: against
    whichever string is nearest, a double stop's contact point jumps by a centimetre or two of
    hair each time the nearer of its two strings changes."""
    violinist = Violinist(performance.model)
    strings = performance.skeleton.annotations["string"]
    u = np.empty(performance.num_frames)
    for t, q in enumerate(performance.qpos):
        data = violinist.forward(q)
        if strings[t] < 0:
            u[t] = bow_contact(performance.model, data).position
            continue
        nut, bridge = string_segments(performance.model, data)[STRINGS[strings[t]]]
        u[t] = segment_distance(*hair_segment(performance.model, data), bridge, nut)[1]
    du = np.diff(u)
    moving = np.flatnonzero(np.abs(du) > 1e-4)
    turns = np.sign(du[moving[1:]]) != np.sign(du[moving[:-1]])
    return moving[1:][turns]


@pytest.mark.slow
def test_bach_recordings_pass_the_checks_and_bow_changes_meet_onsets(bach_dir) -> None:
    # The recordings' onsets are dense (one every 4-11 frames), so a random shift of the bow
    # changes lands near some onset often; the aligned changes must still do clearly better.
    # Measured (default style): within 1 frame 0.85 / 0.66 / 0.42 of the bow changes against
    # 0.61 / 0.39 / 0.26 shifted (mov6, mov7, bwv1003 mov3).
    from violinist.models.datasets import load_bach_violin
    from violinist.models.features import load_audio, num_frames

    rng = np.random.default_rng(0)
    for rec in load_bach_violin(bach_dir):
        audio = load_audio(rec.audio_path)
        performance = perform(rec.notes, random_style(7), num_frames=num_frames(len(audio)))
        report = performance.report()
        assert passes(report), (rec.name, {k: v for k, v in report.items()
                                           if k != "bone_length_std"})
        assert report["contact_ratio"] > 0.99
        onsets = _onset_frames(audio)
        changes = performance.plan.bow_change_frames
        assert changes.size > 100
        aligned = _gaps(changes, onsets)
        shifted = [_gaps(changes + rng.integers(5, 60), onsets) for _ in range(20)]
        on_time = np.mean(aligned <= ONSET_WINDOW)
        by_chance = np.mean([np.mean(g <= ONSET_WINDOW) for g in shifted])
        assert on_time > by_chance + 0.1, (rec.name, on_time, by_chance)
        assert aligned.mean() < 0.85 * np.mean([g.mean() for g in shifted])
        # The body's bow turns where the plan changes bow.
        reversals = _measured_reversals(performance)
        assert np.all(_gaps(changes, reversals) <= 1)


def test_no_arm_through_the_violin_on_a_real_recording() -> None:
    """At the frog on the E string the forearm used to cross the lower bout (11 frames deeper
    than 5 mm on this recording): the right arm's IK now keeps it clear."""
    from violinist.models.datasets import DEFAULT_BACH_VIOLIN, load_bach_violin
    from violinist.sim.checks import kinematic_report

    if not DEFAULT_BACH_VIOLIN.is_dir():
        pytest.skip(f"no Bach Violin Dataset at {DEFAULT_BACH_VIOLIN}")
    recording = next(r for r in load_bach_violin() if r.name == "john-garner_bwv1002_mov6")
    performance = perform(recording.notes, PerformerStyle())
    report = kinematic_report(performance.model, performance.qpos,
                              string=performance.string_names,
                              sounding=performance.skeleton.annotations["sounding"],
                              penetration_depth=0.005)
    assert report["penetration_frames"] == 0
    assert report["limit_violations"] == 0
    assert report["contact_ratio"] >= 0.95
