"""The notes sources' second tuning stage: the plan-level scores and the snap and legato rules
chosen on hand-made posteriors."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from violinist.models.datasets import BachRecording
from violinist.models.notes import Note
from violinist.models.transcription import (FRAME_RATE, LOWEST_MODEL_PITCH, MODEL_PITCHES,
                                            Posteriors, TranscriptionConfig)
from violinist.notes_sources import plan_criterion, plan_scores, tune_plan_rules

LATE_FRAMES = 4
"""The lower note of each double stop is heard this many model frames (46 ms) late."""


def late_double_stops(k: int) -> tuple[BachRecording, Posteriors]:
    """Double stops D4 + A4 every 70 frames, each lower note's onset late: true notes and
    posteriors."""
    frames = 1000
    note = np.zeros((frames, MODEL_PITCHES), np.float32)
    onset = np.zeros_like(note)
    notes = []
    for start in range(20, 900, 70):
        for pitch, late in ((69, 0), (62, LATE_FRAMES)):
            note[start + late:start + 60, pitch - LOWEST_MODEL_PITCH] = 0.8
            onset[start + late, pitch - LOWEST_MODEL_PITCH] = 0.9
            notes.append(Note(start / FRAME_RATE, (start + 60) / FRAME_RATE, pitch))
    recording = BachRecording(name=f"r{k}", collection="c", audio_path=Path("x"), notes=notes,
                              piece=f"p{k}", violinist="v", work="w", movement="m", start=0.0,
                              end=frames / FRAME_RATE)
    return recording, Posteriors(note=note, onset=onset)


def test_true_notes_score_one_against_themselves():
    recording, _ = late_double_stops(0)
    scores = plan_scores(recording.notes, recording.notes, 300)
    assert scores == {"stroke_f1": 1.0, "string": 1.0, "pitch": 1.0}
    assert plan_criterion([scores]) == 1.0


def test_snapping_is_chosen_where_double_stops_come_apart():
    pairs = [late_double_stops(k) for k in range(2)]
    recordings, posts = [p[0] for p in pairs], [p[1] for p in pairs]
    grid = {"chord_snap_s": (0.0, 0.03, 0.06), "legato_gap_s": (0.0, 0.2)}
    config, score = tune_plan_rules(TranscriptionConfig(), recordings, posts, grid)
    assert config.chord_snap_s == 0.06  # 0.03 is shorter than the 46 ms lag
    off, off_score = tune_plan_rules(TranscriptionConfig(), recordings, posts,
                                     {"chord_snap_s": (0.0,), "legato_gap_s": (0.0,)})
    assert off.chord_snap_s == 0.0 and score > off_score
    assert score > 0.95


def test_jittered_notes_move_chords_together_and_keep_their_lengths():
    from violinist.models.notes import Note
    from violinist.notes_sources import jittered

    notes = [Note(1.0, 1.5, 62), Note(1.0, 1.5, 69), Note(2.0, 2.25, 71)]
    moved = jittered(notes, 0.01, seed=3)
    assert moved == jittered(notes, 0.01, seed=3)  # seeded
    assert moved[0].onset == moved[1].onset != 1.0  # the double stop stays one
    assert [round(n.offset - n.onset, 9) for n in moved] == [0.5, 0.5, 0.25]
    assert jittered(notes, 0.0) == notes


def test_timing_sensitivity_is_perfect_without_jitter_and_lower_with_it():
    from types import SimpleNamespace

    from violinist.models.notes import Note
    from violinist.notes_sources import timing_sensitivity_rows

    # A run of 0.19 s notes, right below the performer's 0.2 s slur limit.
    notes = [Note(0.5 + 0.19 * k, 0.5 + 0.19 * (k + 1), 62 + (k % 5)) for k in range(60)]
    recording = SimpleNamespace(name="run", notes=notes)
    rows = timing_sensitivity_rows([recording], [400], jitters_s=(0.0, 0.02))
    exact, noisy = rows["run: true notes, onsets +- 0 ms"], rows["run: true notes, onsets +- 20 ms"]
    assert exact == {"stroke_f1": 1.0, "string": 1.0, "pitch": 1.0}
    assert noisy["stroke_f1"] < 1.0


def test_held_out_plan_tuning_matches_each_tuning_alone_with_one_table_a_config(monkeypatch):
    import violinist.notes_sources as sources
    from violinist.notes_sources import tune_plan_rules_held_out

    pairs = [late_double_stops(k) for k in range(4)]
    recordings, posts = [p[0] for p in pairs], [p[1] for p in pairs]
    # The second recording's truth plays only the double stops' upper notes: the other
    # recordings' means differ by whether it is among them.
    solo = [n for n in recordings[1].notes if n.pitch == 69]
    recordings[1] = BachRecording(**{**vars(recordings[1]), "notes": solo})
    grid = {"chord_snap_s": (0.0, 0.03, 0.06), "legato_gap_s": (0.0, 0.2)}
    configs = [TranscriptionConfig(), TranscriptionConfig(),
               TranscriptionConfig(onset_threshold=0.4), TranscriptionConfig()]
    alone = [tune_plan_rules(config, [r for j, r in enumerate(recordings) if j != i],
                             [p for j, p in enumerate(posts) if j != i], grid)
             for i, config in enumerate(configs)]
    planned = []
    real_plan = sources.scored_plan
    monkeypatch.setattr(sources, "scored_plan",
                        lambda notes, frames: planned.append(frames) or real_plan(notes, frames))
    shared = tune_plan_rules_held_out(configs, recordings, posts, grid)
    assert shared == alone
    assert len({score for _, score in shared}) > 1
    # Two distinct configs, each one table: (6 candidates + 1 truth) x 4 recordings.
    assert len(planned) == 2 * (6 + 1) * 4
