"""Transcription: the model runs on synthesized notes and finds them; each violin rule on
hand-made notes or posteriors; chunking changes nothing; silence and noise give no notes; the
transcription metrics and their shifted control on hand-made cases."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from violinist.models.errors import AudioError, CheckpointError, ViolinistError
from violinist.models.metrics import shifted_transcription_scores, transcription_scores
from violinist.models.notes import Note
from violinist.models.transcription import (FRAME_RATE, HOP_FRAMES, LOWEST_MODEL_PITCH,
                                            MODEL_PITCHES, NoteEvent, Posteriors,
                                            TranscriptionConfig, decode_notes, drop_short,
                                            extend_legato, fold_into_range, limit_polyphony,
                                            merge_fragments, model_path, notes_from_posteriors,
                                            num_windows, playable, posteriors, postprocess,
                                            remove_spurious, restrike_held, roll_chords,
                                            snap_chords, transcribe)

SYNTH_NOTES = [Note(0.2, 0.6, 62, 90), Note(0.7, 1.1, 69, 90), Note(1.2, 1.6, 76, 90),
               Note(1.7, 2.3, 83, 90)]
"""D4, A4, E5, B5: one note on each string."""
ONSET_TOLERANCE_S = 0.05


def event(onset: float, offset: float, pitch: int, amplitude: float = 0.6,
          attack: float = 0.9) -> NoteEvent:
    return NoteEvent(onset, offset, pitch, amplitude, attack)


@pytest.fixture(scope="module")
def synth_audio() -> np.ndarray:
    from violinist.sim.synth import synthesize

    return synthesize(SYNTH_NOTES, seed=0)


# --------------------------------------------------------------------------- the model


def test_model_file_is_found():
    path = model_path()
    assert path.name == "nmp.onnx" and path.stat().st_size > 100_000


def test_missing_model_is_one_line_error(monkeypatch):
    import importlib.util

    monkeypatch.setattr(importlib.util, "find_spec", lambda name: None)
    with pytest.raises(CheckpointError) as info:
        model_path()
    message = str(info.value)
    assert "\n" not in message and "pip install --no-deps basic-pitch==0.4.0" in message


def test_synthesized_notes_are_found(synth_audio):
    result = transcribe(synth_audio, threads=1)
    assert len(result.notes) == len(SYNTH_NOTES)
    for found, true in zip(result.notes, SYNTH_NOTES):
        assert found.pitch == true.pitch
        assert abs(found.onset - true.onset) <= ONSET_TOLERANCE_S
        assert 1 <= found.velocity <= 127
    assert result.decoded >= len(result.notes)
    assert result.seconds == pytest.approx(synth_audio.size / 44_100, abs=0.02)


def test_chunked_model_runs_give_the_same_notes(synth_audio):
    # Over four windows: one window a model call against all windows in one call.
    audio = np.concatenate([synth_audio, synth_audio])
    assert num_windows(audio.size // 2) >= 4
    one = posteriors(audio, batch_windows=1, threads=1)
    whole = posteriors(audio, batch_windows=64, threads=1)
    np.testing.assert_allclose(one.note, whole.note, atol=1e-5)
    config = TranscriptionConfig()
    assert notes_from_posteriors(one, config).notes == notes_from_posteriors(whole, config).notes
    assert one.frames == audio.size // 2 // 256 + 1


def test_silence_and_noise_give_no_notes():
    rng = np.random.default_rng(0)
    seconds = 3 * 44_100
    assert transcribe(np.zeros(seconds, np.float32), threads=1).notes == []
    for level in (0.01, 0.1, 0.3):
        noise = (level * rng.standard_normal(seconds)).astype(np.float32)
        assert transcribe(noise, threads=1).notes == [], level
    assert transcribe(np.zeros(0, np.float32), threads=1).notes == []


def test_bad_audio_is_one_line_error():
    with pytest.raises(AudioError):
        transcribe(np.zeros((10, 2), np.float32))
    with pytest.raises(AudioError):
        transcribe(np.array([0.0, np.nan], np.float32))
    with pytest.raises(AudioError):
        transcribe(np.zeros(100, np.int16))


def test_config_checks_its_fields():
    with pytest.raises(AudioError):
        TranscriptionConfig(onset_threshold=1.5)
    with pytest.raises(AudioError):
        TranscriptionConfig(out_of_range="wrap")
    with pytest.raises(AudioError):
        TranscriptionConfig(min_note_s=-0.1)
    with pytest.raises(AudioError):
        TranscriptionConfig(chord_snap_s=-0.01)
    with pytest.raises(AudioError):
        TranscriptionConfig(legato_gap_s=float("nan"))


# ------------------------------------------------------------------------------ decoding


def hand_posteriors(frames: int, notes: list[tuple[int, int, int]], level: float = 0.8
                    ) -> Posteriors:
    """Posteriors with each (start frame, stop frame, MIDI pitch) note active and its onset
    peaking at its start."""
    note = np.zeros((frames, MODEL_PITCHES), np.float32)
    onset = np.zeros_like(note)
    for start, stop, pitch in notes:
        note[start:stop, pitch - LOWEST_MODEL_PITCH] = level
        onset[start, pitch - LOWEST_MODEL_PITCH] = 0.9
    return Posteriors(note=note, onset=onset)


def test_decoding_follows_onsets_and_frames():
    post = hand_posteriors(200, [(10, 60, 69), (60, 100, 69), (30, 80, 74)])
    events = decode_notes(post, TranscriptionConfig(gap_frames=0))
    got = [(round(e.onset * FRAME_RATE), round(e.offset * FRAME_RATE), e.pitch) for e in events]
    # The second A4 onset ends the first (a re-attack), the D5 runs its frames.
    assert got == [(10, 60, 69), (30, 80, 74), (60, 100, 69)]
    assert all(e.attack == pytest.approx(0.9) and e.amplitude == pytest.approx(0.8)
               for e in events)


def test_decoding_bridges_short_gaps_only():
    post = hand_posteriors(200, [(10, 40, 69)])
    post.note[43:70, 69 - LOWEST_MODEL_PITCH] = 0.8  # a 3-frame dip, then the note goes on
    bridged = decode_notes(post, TranscriptionConfig(gap_frames=3, frame_notes=False))
    split = decode_notes(post, TranscriptionConfig(gap_frames=2, frame_notes=False))
    assert [round(e.offset * FRAME_RATE) for e in bridged] == [70]
    assert [round(e.offset * FRAME_RATE) for e in split] == [40]


def test_low_register_onset_threshold():
    post = hand_posteriors(200, [(10, 60, 57), (80, 120, 69)])
    post.onset[10, 57 - LOWEST_MODEL_PITCH] = 0.3  # a soft G-string attack
    assert [e.pitch for e in decode_notes(post, TranscriptionConfig(frame_notes=False))] == [69]
    low = TranscriptionConfig(low_onset_threshold=0.25, frame_notes=False)
    assert [e.pitch for e in decode_notes(post, low)] == [57, 69]


def test_frame_notes_add_unattacked_notes():
    post = hand_posteriors(200, [(10, 40, 69)])
    post.note[50:90, 71 - LOWEST_MODEL_PITCH] = 0.9  # slurred: no onset peak
    only_onsets = TranscriptionConfig(frame_notes=False)
    assert [e.pitch for e in decode_notes(post, only_onsets)] == [69]
    events = decode_notes(post, TranscriptionConfig(frame_notes=True))
    assert [(e.pitch, e.attack) for e in events] == [(69, pytest.approx(0.9)), (71, 0.0)]


# ------------------------------------------------------------------------- violin rules


def test_range_folding_and_dropping():
    events = [event(0, 1, 43), event(1, 2, 60), event(2, 3, 110), event(3, 4, 30)]
    folded, n_folded, n_dropped = fold_into_range(events, "fold")
    assert [e.pitch for e in folded] == [55, 60, 98, 54 + 12] and (n_folded, n_dropped) == (3, 0)
    kept, n_folded, n_dropped = fold_into_range(events, "drop")
    assert [e.pitch for e in kept] == [60] and (n_folded, n_dropped) == (0, 3)


def test_playable_chords():
    assert playable([55, 62]) and playable([60, 67, 74, 81]) and playable([69, 76])
    assert not playable([55, 62, 69, 76, 83])  # five notes
    assert not playable([55, 58])  # both below D4: only the G string plays them
    assert not playable([57, 100])  # only on the G and the E string: not adjacent
    assert not playable([56, 80])  # wider than a tenth
    assert playable([64, 80])  # a tenth on the D and A strings
    assert not playable([50])  # below the violin


def test_more_than_four_simultaneous_notes_drops_the_weakest():
    chord = [event(1.0, 2.0, p, amplitude=a)
             for p, a in ((55, 0.9), (62, 0.8), (69, 0.7), (76, 0.6), (80, 0.2))]
    kept, dropped, truncated = limit_polyphony(chord, chord_tolerance_s=0.05)
    assert sorted(e.pitch for e in kept) == [55, 62, 69, 76] and (dropped, truncated) == (1, 0)


def test_non_adjacent_strings_end_the_earlier_note():
    # A held G3 (G string) when an E6 (E string) starts: the G3 is ended at the E6's onset.
    events = [event(0.0, 2.0, 55), event(1.0, 1.5, 88)]
    kept, dropped, truncated = limit_polyphony(events, chord_tolerance_s=0.05)
    assert [(e.onset, e.offset, e.pitch) for e in kept] == [(0.0, 1.0, 55), (1.0, 1.5, 88)]
    assert (dropped, truncated) == (0, 1)
    # Started together (a chord that cannot be played): the weaker one goes.
    together = [event(1.0, 2.0, 55, amplitude=0.9), event(1.01, 2.0, 88, amplitude=0.4)]
    kept, dropped, truncated = limit_polyphony(together, chord_tolerance_s=0.05)
    assert [e.pitch for e in kept] == [55] and (dropped, truncated) == (1, 0)
    # A playable double stop stays.
    double = [event(1.0, 2.0, 62), event(1.0, 2.0, 69)]
    assert limit_polyphony(double, chord_tolerance_s=0.05) == (double, 0, 0)


def test_minimum_note_length():
    events = [event(0.0, 0.03, 60), event(0.1, 0.5, 62)]
    kept, dropped = drop_short(events, 0.06)
    assert [e.pitch for e in kept] == [62] and dropped == 1


def test_fragments_of_one_note_are_merged():
    events = [event(0.0, 0.5, 69, amplitude=0.8), event(0.53, 1.0, 69, amplitude=0.4, attack=0.5),
              event(1.02, 1.4, 69, attack=0.95),  # a strong re-attack: a new note
              event(2.0, 2.5, 69, attack=0.5)]  # too far: a new note
    merged, count = merge_fragments(events, max_gap_s=0.05, reattack_threshold=0.7)
    assert [(e.onset, e.offset) for e in merged] == [(0.0, 1.0), (1.02, 1.4), (2.0, 2.5)]
    assert count == 1
    assert merged[0].amplitude == pytest.approx((0.8 * 0.5 + 0.4 * 0.47) / 0.97)


def test_a_repeated_note_whose_sound_broke_off_is_kept():
    events = [event(0.0, 0.5, 62), replace(event(0.5, 1.0, 62, attack=0.6), dip=0.3),
              replace(event(1.0, 1.5, 62, attack=0.6), dip=0.7),  # no dip: a fragment
              replace(event(1.5, 2.0, 62, attack=0.0), dip=0.1)]  # no onset: a fragment
    kept, merged = merge_fragments(events, 0.08, 1.0, reattack_dip=0.5)
    assert [(e.onset, e.offset) for e in kept] == [(0.0, 0.5), (0.5, 2.0)] and merged == 2
    assert merge_fragments(events, 0.08, 1.0)[1] == 3  # reattack_dip 0: all one note


def test_decoding_measures_the_dip_before_each_onset():
    # Two A4 notes back to back: the first's posterior fades to 0.2 over its last two frames.
    post = hand_posteriors(100, [(10, 40, 69), (40, 80, 69)])
    post.note[38:40, 69 - LOWEST_MODEL_PITCH] = 0.2
    first, second = decode_notes(post, TranscriptionConfig(frame_threshold=0.1,
                                                           frame_notes=False))
    assert first.dip == pytest.approx(0.0) and second.dip == pytest.approx(0.2)


def test_spurious_short_note_between_equal_pitches_is_removed():
    events = [event(0.0, 0.5, 69), event(0.5, 0.55, 71), event(0.55, 1.0, 69),
              event(1.0, 1.5, 71), event(1.5, 1.55, 74), event(1.55, 2.0, 76)]
    kept, removed = remove_spurious(events, max_s=0.12)
    # Only the B4 between two A4s goes; the D5 between B4 and E5 is a passing note.
    assert [e.pitch for e in kept] == [69, 69, 71, 74, 76] and removed == 1
    # A longer note between two equal pitches is a neighbour note, kept.
    slow = [event(0.0, 0.5, 69), event(0.5, 0.8, 71), event(0.8, 1.2, 69)]
    assert remove_spurious(slow, max_s=0.12) == (slow, 0)


def test_postprocess_counts_each_rule():
    events = [event(0.0, 0.5, 43), event(0.52, 1.0, 55, attack=0.3),  # folded, then merged
              event(1.0, 1.02, 80),  # too short
              event(2.0, 3.0, 62), event(2.0, 3.0, 88, amplitude=0.45),  # unplayable chord
              event(4.0, 5.0, 70, amplitude=0.2)]  # weak
    # The plan rules off (the next test has them): no note held over the rests.
    out, counts = postprocess(events, TranscriptionConfig(chord_snap_s=0.0, roll_snap_s=0.0,
                                                          legato_gap_s=0.0))
    assert [(e.pitch, e.onset, e.offset) for e in out] == [(55, 0.0, 1.0), (62, 2.0, 3.0)]
    assert (counts.folded, counts.merged, counts.too_short, counts.dropped, counts.weak) == \
        (1, 1, 1, 1, 1)
    assert counts.summary().startswith("1 folded, 1 dropped, 1 merged")


def test_chord_onsets_are_snapped_to_the_first_of_the_group():
    # A double stop whose lower note is heard 40 ms late, then a run note 150 ms on.
    events = [event(1.0, 2.0, 74), event(1.04, 2.0, 67), event(1.19, 1.5, 76)]
    out, moved = snap_chords(events, 0.05)
    assert moved == 1
    assert [(e.onset, e.offset, e.pitch) for e in out] == [(1.0, 2.0, 67), (1.0, 2.0, 74),
                                                            (1.19, 1.5, 76)]
    # The group is measured from its first onset, not chained from note to note.
    chained = [event(0.0, 1.0, 62), event(0.04, 1.0, 69), event(0.08, 1.0, 76)]
    out, moved = snap_chords(chained, 0.05)
    assert [e.onset for e in out] == [0.0, 0.0, 0.08] and moved == 1
    assert snap_chords(events, 0.0) == (sorted(events, key=lambda e: (e.onset, e.pitch)), 0)


def test_a_rolled_chord_starts_together_and_a_run_does_not():
    # A four-note chord broken from the G and D strings up: G3+D4, then A4 and B5 0.1 s on,
    # all still sounding; the upper pair joins the lower pair's onset.
    rolled = [event(3.03, 3.3, 55), event(3.03, 3.3, 62), event(3.13, 3.3, 69),
              event(3.14, 3.4, 83)]
    out, moved = roll_chords(rolled, 0.12)
    assert moved == 2
    assert [(e.onset, e.offset, e.pitch) for e in out] == [
        (3.03, 3.3, 55), (3.03, 3.3, 62), (3.03, 3.3, 69), (3.03, 3.4, 83)]
    # A run across the strings: each note ends as the next begins (no overlap), so nothing moves.
    run = [event(0.0, 0.1, 55), event(0.1, 0.2, 62), event(0.2, 0.3, 69)]
    assert roll_chords(run, 0.25) == (run, 0)
    # A note entering below the sounding one, one too late, or one that cannot be played with
    # the group (wider than a tenth above it) keeps its onset.
    below = [event(0.0, 1.0, 69), event(0.05, 1.0, 62)]
    assert roll_chords(below, 0.12)[1] == 0
    late = [event(0.0, 1.0, 62), event(0.2, 1.0, 69)]
    assert roll_chords(late, 0.12)[1] == 0
    unplayable = [event(0.0, 1.0, 62), event(0.05, 1.0, 80)]
    assert roll_chords(unplayable, 0.12)[1] == 0
    # The earlier notes must still sound ROLL_OVERLAP_S after the new onset.
    fading = [event(0.0, 0.12, 62), event(0.1, 1.0, 69)]
    assert roll_chords(fading, 0.12)[1] == 0


def test_legato_gaps_up_to_the_limit_are_closed():
    events = [event(0.0, 0.4, 69), event(0.5, 0.9, 71),  # a 0.1 s gap: held
              event(1.5, 2.0, 72),  # 0.6 s after the previous: a rest
              event(2.0, 2.6, 74), event(2.0, 2.3, 66),  # the lower one ends 0.2 s early
              event(2.5, 3.0, 76)]  # the upper one already sounds past this onset
    out, extended = extend_legato(events, 0.3)
    spans = {(e.pitch, e.onset): e.offset for e in out}
    assert spans == {(69, 0.0): 0.5, (71, 0.5): 0.9, (72, 1.5): 2.0, (66, 2.0): 2.5,
                     (74, 2.0): 2.6, (76, 2.5): 3.0}
    assert extended == 2
    assert extend_legato(events, 0.0)[1] == 0


def test_a_held_lower_note_is_struck_again_with_the_upper_voice():
    events = [event(0.0, 2.0, 59),  # a held B3 under three upper notes
              event(0.0, 0.6, 69), event(0.6, 1.2, 67), event(1.2, 1.8, 65),
              event(0.03, 0.5, 55)]  # starts with the chord: not cut at its own onset
    out, restruck = restrike_held(events, 0.3, 0.05)
    held = [(e.onset, e.offset, e.attack) for e in out if e.pitch == 59]
    # cut at 0.6 and 1.2 (0.8 s still to sound after 1.2 > 0.3; not at 1.8: 0.2 s left)
    assert held == [(0.0, 0.6, 0.9), (0.6, 1.2, 0.0), (1.2, 2.0, 0.0)]
    assert restruck == 2 and [e for e in out if e.pitch != 59] == _sorted_events(events[1:])
    # what sounds when is unchanged
    assert sum(e.offset - e.onset for e in out) == pytest.approx(
        sum(e.offset - e.onset for e in events))
    assert restrike_held(events, 1.0, 0.05)[1] == 1  # at 0.6 only: 1.4 s to sound, 0.8 at 1.2
    assert restrike_held(events, 1.5, 0.05)[1] == 0
    assert restrike_held([event(0.0, 2.0, 70), event(0.6, 1.2, 62)], 0.3, 0.05)[1] == 0  # below
    counts = postprocess(events, TranscriptionConfig(restrike_hold_s=0.3, legato_gap_s=0.0))[1]
    assert counts.restruck == 2 and counts.summary().endswith("2 restruck")
    assert postprocess(events, TranscriptionConfig(restrike_hold_s=0.0))[1].restruck == 0


def _sorted_events(events):
    return sorted(events, key=lambda e: (e.onset, e.pitch))


def test_postprocess_snaps_and_holds_when_set():
    events = [event(0.0, 0.5, 74), event(0.04, 0.5, 67), event(0.7, 1.2, 76)]
    plain, counts = postprocess(events, TranscriptionConfig(chord_snap_s=0.0, legato_gap_s=0.0))
    assert (counts.snapped, counts.extended) == (0, 0)
    assert [e.onset for e in plain] == [0.0, 0.04, 0.7]
    out, counts = postprocess(events, TranscriptionConfig(chord_snap_s=0.05, legato_gap_s=0.3))
    assert (counts.snapped, counts.extended) == (1, 2)
    assert postprocess(events)[1] == postprocess(events, TranscriptionConfig(
        chord_snap_s=0.08, roll_snap_s=0.12, legato_gap_s=1.0,
        restrike_hold_s=0.3))[1]  # the shipped config too
    assert [(e.onset, e.offset) for e in out] == [(0.0, 0.7), (0.0, 0.7), (0.7, 1.2)]
    assert "1 snapped, 0 rolled, 2 extended" in counts.summary()


# ------------------------------------------------------------------------------ metrics


def test_transcription_scores_on_hand_made_notes():
    reference = [Note(1.0, 1.5, 60), Note(2.0, 2.5, 62), Note(3.0, 3.5, 64), Note(4.0, 4.5, 65)]
    estimated = [Note(1.03, 1.2, 60),  # onset and pitch right (30 ms late)
                 Note(2.0, 2.1, 63),  # onset right, pitch wrong
                 Note(3.2, 3.5, 64)]  # 200 ms late
    s = transcription_scores(estimated, reference)
    assert s["onset_precision"] == pytest.approx(2 / 3) and s["onset_recall"] == 0.5
    assert s["onset_f1"] == pytest.approx(2 * (2 / 3) * 0.5 / (2 / 3 + 0.5))
    assert s["note_precision"] == pytest.approx(1 / 3) and s["note_recall"] == 0.25
    assert transcription_scores(reference, reference)["note_f1"] == 1.0
    assert transcription_scores([], reference)["onset_f1"] == 0.0
    assert transcription_scores([], [])["note_f1"] == 1.0
    # A wider tolerance takes the late note.
    assert transcription_scores(estimated, reference, 0.25)["onset_recall"] == 0.75


def test_transcription_scores_reject_bad_notes():
    with pytest.raises(ViolinistError):
        transcription_scores([Note(-1.0, 0.5, 60)], [Note(0.0, 0.5, 60)])
    with pytest.raises(ViolinistError):
        transcription_scores([Note(0.0, 0.5, 60)], [Note(0.0, 0.5, 60)], onset_tolerance_s=-1)


def test_shifted_control_is_low_for_irregular_notes():
    rng = np.random.default_rng(0)
    onsets = np.cumsum(rng.uniform(0.3, 0.9, size=100))
    reference = [Note(t, t + 0.2, int(p)) for t, p in zip(onsets, rng.integers(55, 90, 100))]
    control = shifted_transcription_scores(reference, reference)
    assert transcription_scores(reference, reference)["onset_f1"] == 1.0
    assert control["onset_f1"] < 0.25 and control["note_f1"] < 0.05
    # One shift by hand: every note moved 1 s, those before 0 s left out.
    one = shifted_transcription_scores(reference, reference, shifts_s=(-1.0,))
    moved = [replace(n, onset=n.onset - 1.0, offset=n.offset - 1.0) for n in reference
             if n.onset >= 1.0]
    assert one == transcription_scores(moved, reference)
    with pytest.raises(ViolinistError):
        shifted_transcription_scores(reference, reference, shifts_s=())


def test_hop_tiles_windows_exactly():
    # Window k keeps frames k*HOP_FRAMES .. (k+1)*HOP_FRAMES - 1: no drift over long input.
    audio = np.zeros(22_050 * 20, np.float32)
    post = posteriors(audio, sample_rate=22_050, threads=1)
    assert post.frames == audio.size // 256 + 1
    assert num_windows(audio.size) == -(-post.frames // HOP_FRAMES)


# ------------------------------------------------------------------- shared recordings


@pytest.mark.slow
def test_shared_recordings_beat_their_shifted_control(bach_dir):
    from violinist.models.datasets import load_bach_violin
    from violinist.models.features import load_audio

    recording = load_bach_violin(bach_dir)[0]
    audio = load_audio(recording.audio_path)[: 44_100 * 40]
    reference = [n for n in recording.notes if n.onset < 39.0]
    notes = transcribe(audio).notes
    scores = transcription_scores(notes, reference)
    control = shifted_transcription_scores(notes, reference)
    assert scores["onset_f1"] > control["onset_f1"] + 0.2
    assert scores["note_f1"] > control["note_f1"] + 0.4


def test_leave_one_out_tunes_on_the_others_only():
    from pathlib import Path

    from violinist.models.datasets import BachRecording
    from violinist.models.transcription_tuning import criterion, evaluate_config, grid_configs, \
        leave_one_out

    # Three recordings of one A4 line; each needs another onset threshold to find its notes.
    recordings, posts = [], []
    for k, level in enumerate((0.35, 0.45, 0.45)):
        starts = np.arange(20, 800, 60)
        post = hand_posteriors(900, [(int(s), int(s) + 40, 69) for s in starts])
        post.onset[post.onset > 0] = level
        notes = [Note(s / FRAME_RATE, (s + 40) / FRAME_RATE, 69) for s in starts]
        recordings.append(BachRecording(name=f"r{k}", collection="c", audio_path=Path("x"),
                                        notes=notes, piece=f"p{k}", violinist="v", work="w",
                                        movement="m", start=0.0, end=10.0))
        posts.append(post)
    grid = {"onset_threshold": (0.3, 0.4), "frame_notes": (False,)}
    result = leave_one_out(recordings, posts, grid)
    chosen = {name: entry["config"]["onset_threshold"]
              for name, entry in result["held_out"].items()}
    # r0 needs 0.3; held out, r1 and r2 find their notes at both thresholds: a tie, the first.
    assert chosen == {"r0": 0.3, "r1": 0.3, "r2": 0.3}
    assert result["held_out"]["r0"]["tuned"]["onset_f1"] == 1.0
    assert result["held_out"]["r0"]["untuned"]["onset_f1"] == 0.0  # 0.5 misses 0.35 onsets
    assert result["all"]["config"]["onset_threshold"] == 0.3 and result["grid_size"] == 2
    configs = grid_configs(grid)
    assert criterion([evaluate_config(configs[1], posts[0], recordings[0])]) == 0.0


def test_cached_posteriors_hear_only_their_movement(two_movements, tmp_path):
    """A file of two movements: each recording's posteriors cover its own stretch of the file
    (cached apart); the second's notes are the second movement's pitch, the first's A4 heard
    only in the lead before it (its tone lasts to 4.5 s in the file, 0.5 s into the second)."""
    from violinist.models.datasets import load_bach_violin
    from violinist.models.transcription import notes_from_posteriors
    from violinist.models.transcription_tuning import cached_posteriors

    root, _ = two_movements
    first, second = load_bach_violin(root)
    posts = [cached_posteriors(r, tmp_path / "cache") for r in (first, second)]
    assert [round(p.seconds) for p in posts] == [4, 6]
    assert len(list((tmp_path / "cache").glob("*.npz"))) == 2
    notes = notes_from_posteriors(posts[1]).notes
    assert {n.pitch for n in notes if n.offset > 0.7} == {76}
    assert all(n.offset <= 0.7 for n in notes if n.pitch == 69)
    assert cached_posteriors(second, tmp_path / "cache").note.shape == posts[1].note.shape


def test_transposed_posteriors_move_every_pitch():
    post = hand_posteriors(50, [(5, 30, 68), (10, 40, 21 + MODEL_PITCHES - 1)])
    up = post.transposed(1)
    notes = notes_from_posteriors(up).notes
    assert [n.pitch for n in notes] == [69]  # the top bin's note moved off the model's range
    assert np.array_equal(up.note[:, 1:], post.note[:, :-1]) and not up.note[:, 0].any()
    down = post.transposed(-2)
    assert np.array_equal(down.note[:, :-2], post.note[:, 2:]) and not down.onset[:, -2:].any()
    assert post.transposed(0) is post


def test_a_violin_tuned_to_415_is_transcribed_at_the_fingered_pitch(tmp_path, capsys):
    """A line played at A4 = 415 Hz (each note a semitone low): ``transcribe --a4 415`` writes
    the written notes, plain ``transcribe`` the heard ones."""
    import soundfile as sf

    from violinist.cli import main
    from violinist.models.notes_io import read_notes
    from violinist.sim.synth import synthesize

    written = [Note(0.3 + 0.5 * i, 0.75 + 0.5 * i, p) for i, p in enumerate((62, 66, 69, 74))]
    audio = synthesize([Note(n.onset, n.offset, n.pitch - 1) for n in written], seed=0)
    wav = tmp_path / "baroque.wav"
    sf.write(wav, audio, 44_100)
    for a4, shift in (("415", 0), ("440", -1)):
        out = tmp_path / f"notes{a4}.csv"
        assert main(["transcribe", str(wav), "-o", str(out), "--a4", a4, "--no-progress"]) == 0
        notes, _ = read_notes(out)
        assert [n.pitch for n in notes] == [n.pitch + shift for n in written], a4
