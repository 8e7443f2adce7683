"""Score alignment on synthesized performances with known timing, the multi-resolution plan,
repeats, score slurs into the bowing plan, and (slow) the shared recordings."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from violinist.models.alignment import (FRAME_RATE, AlignmentConfig, align_score,
                                        audio_features, dtw_plan, score_features)
from violinist.models.datasets import DEFAULT_BACH_VIOLIN
from violinist.models.errors import ScoreError
from violinist.models.notes import NO_SLUR, Note
from violinist.models.scores import load_score, load_score_versions
from violinist.sim.bowing_plan import MAX_SLURRED_STROKE_S, plan_bowing
from violinist.sim.synth import synthesize

LEAD_IN_S = 0.7
"""Silence before the performance's first note."""


def _melody(n: int, step: float, seed: int) -> list[Note]:
    """``n`` notes of ``step`` seconds, random pitches G3-E6 with no repeated pitch."""
    rng = np.random.default_rng(seed)
    pitches = [int(rng.integers(55, 89))]
    while len(pitches) < n:
        p = int(rng.integers(55, 89))
        if p != pitches[-1]:
            pitches.append(p)
    return [Note(i * step, (i + 1) * step, p, 80) for i, p in enumerate(pitches)]


def _tempo_change(t: np.ndarray | float, at: float, slower: float) -> np.ndarray:
    """Performance time of score time ``t``: as written until ``at``, then ``slower`` times
    as long, after LEAD_IN_S of silence."""
    t = np.asarray(t, dtype=np.float64)
    return LEAD_IN_S + np.where(t <= at, t, at + (t - at) * slower)


def _perform(score: list[Note], at: float, slower: float) -> list[Note]:
    return [replace(n, onset=float(_tempo_change(n.onset, at, slower)),
                    offset=float(_tempo_change(n.offset, at, slower))) for n in score]


def test_synthesized_tempo_change_is_aligned_back():
    score = _melody(40, 0.25, seed=1)
    played = _perform(score, at=5.0, slower=1.4)
    audio = synthesize(played, seed=0)
    result = align_score(audio, score)
    onsets = np.array([n.onset for n in result.notes])
    truth = np.array([n.onset for n in played])
    errors = np.abs(onsets - truth)
    assert np.median(errors) < 0.03 and errors.max() < 0.1, errors
    assert [n.pitch for n in result.notes] == [n.pitch for n in score]
    assert np.all(np.diff(onsets) > 0)
    assert all(n.offset > n.onset for n in result.notes)
    assert not result.mismatch and result.warning is None
    assert result.plan.factor == 1


def test_coarse_to_fine_path_matches_the_full_one():
    score = _melody(40, 0.25, seed=2)
    played = _perform(score, at=4.0, slower=0.8)
    audio = synthesize(played, seed=1)
    small = AlignmentConfig(max_cells=40_000, window=100, overlap=50)
    result = align_score(audio, score, small)
    assert result.plan.factor > 1 and result.plan.largest_cells <= small.max_cells
    errors = np.abs(np.array([n.onset for n in result.notes])
                    - np.array([n.onset for n in played]))
    assert np.median(errors) < 0.03 and errors.max() < 0.1, errors


def test_wrong_score_is_flagged():
    played = _melody(40, 0.25, seed=3)
    audio = synthesize(played, seed=0)
    other = _melody(40, 0.25, seed=4)
    wrong = align_score(audio, other)
    right = align_score(audio, played)
    assert wrong.mismatch and wrong.warning is not None and "cost" in wrong.warning
    assert not right.mismatch and right.cost < wrong.cost


def test_thirty_minutes_never_builds_a_full_resolution_matrix():
    config = AlignmentConfig()
    frames = int(1800 * FRAME_RATE)
    plan = dtw_plan(frames + 100, frames, config)
    assert plan.factor > 1
    assert plan.largest_cells <= config.max_cells
    assert plan.largest_cells < frames * frames / 1000
    assert dtw_plan(100, 120, config).factor == 1


def test_score_features_shapes():
    features = score_features([Note(0.0, 0.5, 69), Note(1.0, 1.5, 60)])
    assert features.chroma.shape == (int(1.5 * FRAME_RATE) + 1, 13)
    np.testing.assert_allclose(np.linalg.norm(features.chroma, axis=1), 1.0, atol=1e-5)
    assert features.chroma[40, 12] == 1.0  # the rest between the notes is silence
    assert features.onset.max() == 1.0


# --------------------------------------------------------------------- MusicXML fragments


def _write_fragment(tmp_path: Path, *, slur: tuple[int, int] | None = None,
                    repeat: bool = False) -> Path:
    """Two 4/4 bars of quarter notes C5 D5 E5 F5 | G5 A5 B5 C6 at 120/min; a slur over notes
    ``slur`` (first, last index); with ``repeat`` the first bar is repeated."""
    from music21 import bar, meter, note, spanner, stream, tempo

    part = stream.Part()
    names = ["C5", "D5", "E5", "F5", "G5", "A5", "B5", "C6"]
    notes = [note.Note(name, quarterLength=1.0) for name in names]
    for k in range(2):
        measure = stream.Measure(number=k + 1)
        if k == 0:
            measure.insert(0, meter.TimeSignature("4/4"))
            measure.insert(0, tempo.MetronomeMark(number=120))
        for n in notes[4 * k: 4 * k + 4]:
            measure.append(n)
        if repeat and k == 0:
            measure.rightBarline = bar.Repeat(direction="end")
        part.append(measure)
    if slur is not None:
        part.insert(0, spanner.Slur(notes[slur[0]: slur[1] + 1]))
    score = stream.Score([part])
    path = tmp_path / "fragment.musicxml"
    score.write("musicxml", fp=str(path))
    return path


def test_slurs_read_from_musicxml(tmp_path):
    notes = load_score(_write_fragment(tmp_path, slur=(1, 3)))
    assert [n.pitch for n in notes] == [72, 74, 76, 77, 79, 81, 83, 84]
    assert [n.slur for n in notes] == [-1, 0, 0, 0, -1, -1, -1, -1]
    plain = load_score(_write_fragment(tmp_path))
    assert all(n.slur == NO_SLUR for n in plain)


def test_score_slur_is_one_stroke_and_no_slur_plan_is_unchanged(tmp_path):
    notes = load_score(_write_fragment(tmp_path, slur=(1, 3)))
    plan = plan_bowing(notes)
    assert plan.strokes[:3] == ((0, 15, 1), (15, 60, -1), (60, 75, 1))
    assert len(plan.strokes) == 6  # 1 + the slur + 4 single notes
    unslurred = [replace(n, slur=NO_SLUR) for n in notes]
    assert plan_bowing(unslurred).strokes == plan_bowing(notes, slurs=[-1] * 8).strokes
    assert plan_bowing(unslurred).strokes != plan.strokes
    # The same groups given beside the notes.
    assert plan_bowing(unslurred, slurs=[n.slur for n in notes]).strokes == plan.strokes


def test_an_impossibly_long_slur_is_split():
    notes = [Note(float(i), float(i + 1), 69 + (i % 2) * 2, 80, slur=0) for i in range(10)]
    plan = plan_bowing(notes)
    assert len(plan.strokes) == 2
    assert all((b - a) / plan.fps <= MAX_SLURRED_STROKE_S for a, b, _ in plan.strokes)


def test_repeat_versions_and_the_played_one_is_found(tmp_path):
    path = _write_fragment(tmp_path, slur=(1, 2), repeat=True)
    versions = load_score_versions(path)
    assert set(versions) == {(True,), (False,)}
    assert len(versions[(True,)]) == 12 and len(versions[(False,)]) == 8
    taken = versions[(True,)]
    # The slur gets a new id on its second pass: two strokes, not one across the repeat.
    assert [n.slur for n in taken] == [-1, 0, 0, -1, -1, 1, 1, -1, -1, -1, -1, -1]
    played = [replace(n, onset=n.onset + LEAD_IN_S, offset=n.offset + LEAD_IN_S) for n in taken]
    result = align_score(synthesize(played, seed=0), versions)
    assert result.repeats == (True,)
    assert [n.slur for n in result.notes] == [n.slur for n in taken]
    errors = np.abs(np.array([n.onset for n in result.notes])
                    - np.array([n.onset for n in played]))
    assert np.median(errors) < 0.03


# ------------------------------------------------------------------------ shared recordings

RECORDINGS = (
    "john-garner_bwv1002_mov6",
    "john-garner_bwv1002_mov7",
    pytest.param("minji-kim_bwv1003_mov3", marks=pytest.mark.xfail(
        strict=True, reason="median onset error about 79 ms: short of the 50 ms target")),
)


@pytest.mark.slow
@pytest.mark.skipif(not (DEFAULT_BACH_VIOLIN / "info.csv").is_file(),
                    reason="Bach Violin Dataset not found at ../shared/data/bach-violin")
@pytest.mark.parametrize("name", RECORDINGS)
def test_shared_recording_median_onset_error(name):
    from violinist.models.alignment_eval import evaluate_recording

    result = evaluate_recording(name)
    assert result.chosen_repeats == result.played_repeats
    assert result.matched >= 0.99 * result.rows
    assert result.median_ms <= 50.0, result
    assert result.median_ms < result.linear_median_ms / 5


def test_a_file_that_is_no_score_is_named_for_what_a_score_may_be(tmp_path):
    from violinist.models.alignment import align_score_file

    with pytest.raises(ScoreError, match=r"take\.wav is not a score: expected one of \.mxl, "
                                         r"\.musicxml, \.xml, \.csv, \.mid"):
        align_score_file(np.zeros(44_100, np.float32), tmp_path / "take.wav")


def test_align_score_file_reads_musicxml_and_midi(tmp_path):
    from violinist.models.alignment import align_score_file
    from violinist.models.notes_io import write_notes

    path = _write_fragment(tmp_path, slur=(1, 3))
    score = load_score(path)
    played = [replace(n, onset=n.onset + LEAD_IN_S, offset=n.offset + LEAD_IN_S) for n in score]
    audio = synthesize(played, seed=0)
    from_xml = align_score_file(audio, path)
    assert from_xml.repeats == () and [n.slur for n in from_xml.notes] == [n.slur for n in score]
    midi = write_notes(tmp_path / "fragment.mid", score)
    from_midi = align_score_file(audio, midi)
    assert from_midi.repeats is None and len(from_midi.notes) == len(score)
    for result in (from_xml, from_midi):
        errors = np.abs(np.array([n.onset for n in result.notes])
                        - np.array([n.onset for n in played]))
        assert np.median(errors) < 0.03


def test_onset_distances_take_the_nearest_transcribed_onset_of_the_same_pitch():
    from violinist.models.alignment_eval import onset_distances_ms

    transcribed = [Note(1.00, 1.5, 69), Note(1.02, 1.5, 62), Note(2.05, 2.5, 69),
                   Note(5.0, 5.5, 76)]
    onsets = np.array([1.01, 2.0, 1.0, 3.5])
    pitches = np.array([69, 69, 76, 62])
    # 69 at 1.01 s -> 10 ms (not the D at 1.02); 69 at 2.0 s -> 50 ms; 76 at 1.0 s: the
    # nearest E5 lies 4 s away (beyond the search), 62 at 3.5 s: 2.48 s away -> both left out.
    np.testing.assert_allclose(onset_distances_ms(onsets, pitches, transcribed), [10.0, 50.0])
    assert onset_distances_ms(onsets, pitches, []).size == 0


def test_onset_lags_are_signed_and_say_which_onsets_they_belong_to():
    from violinist.models.alignment_eval import onset_lags_ms

    transcribed = [Note(1.00, 1.5, 69), Note(2.05, 2.5, 69)]
    rows, lags = onset_lags_ms(np.array([1.01, 2.0, 3.5]), np.array([69, 69, 62]), transcribed)
    np.testing.assert_array_equal(rows, [0, 1])
    np.testing.assert_allclose(lags, [-10.0, 50.0])  # heard 10 ms early, 50 ms late


def test_lag_drift_is_the_range_of_the_windows_medians():
    from violinist.models.alignment_eval import lag_drift_ms

    # 0-15 s: lags around +30 ms; 15-30 s: around -20 ms; 30-45 s: too few onsets to count.
    onsets = np.concatenate([np.linspace(0, 14, 9), np.linspace(15, 29, 9), [31.0, 32.0]])
    lags = np.concatenate([30.0 + np.arange(-4, 5), -20.0 + np.arange(-4, 5), [500.0, 500.0]])
    assert lag_drift_ms(onsets, lags) == (-20.0, 30.0)
    assert np.isnan(lag_drift_ms(onsets[-2:], lags[-2:])).all()
    assert np.isnan(lag_drift_ms(np.zeros(0), np.zeros(0))).all()


def test_alignment_table_command_says_a_missing_dataset_in_one_line(tmp_path, capsys):
    from violinist.models.alignment_eval import main

    assert main(["--root", str(tmp_path / "absent")]) == 1
    err = capsys.readouterr().err.strip()
    assert err.startswith("alignment_eval: error:") and "\n" not in err


def test_a_recording_tuned_a_semitone_low_aligns_when_told():
    """The score played a semitone low (a baroque-tuned violin): told so, the alignment finds
    the notes where they sound and costs what the concert-pitch one does; the rotated chroma
    reads the heard pitch class as the written one."""
    score = _melody(40, 0.25, seed=1)
    played = _perform(score, at=5.0, slower=1.4)
    low = synthesize([replace(n, pitch=n.pitch - 1) for n in played], seed=0)
    told = align_score(low, score, semitones=1)
    concert = align_score(synthesize(played, seed=0), score)
    errors = np.abs(np.array([n.onset for n in told.notes]) - [n.onset for n in played])
    assert np.median(errors) < 0.03 and errors.max() < 0.1, errors
    assert told.cost == pytest.approx(concert.cost, abs=0.05)
    assert align_score(low, score).cost > told.cost + 0.1  # untold, the chroma disagree

    features = audio_features(low)
    moved = features.transposed(1)
    np.testing.assert_array_equal(moved.chroma[:, :12], np.roll(features.chroma[:, :12], 1, 1))
    np.testing.assert_array_equal(moved.chroma[:, 12], features.chroma[:, 12])
    assert features.transposed(0) is features
