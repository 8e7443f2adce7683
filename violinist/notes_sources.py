"""Where the notes rows of ``violinist evaluate --bach-violin`` get their notes: the
transcriber with the config tuned on the recordings that are not held out
(:func:`violinist.models.transcription_tuning.leave_one_out`), and the score aligned to the held-out
recording's audio. Each source is a :data:`violinist.motion_evaluation.NotesSource`."""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

POSTERIOR_SUBDIR = "posteriors"
"""Under the evaluation's cache: the transcription model's posteriors, one file a recording."""

PLAN_GRID: dict[str, tuple[float, ...]] = {
    "chord_snap_s": (0.0, 0.03, 0.05, 0.08),
    "roll_snap_s": (0.0, 0.12),
    "legato_gap_s": (0.0, 0.15, 0.3, 0.6, 1.0),
    "reattack_dip": (0.0, 0.5),
    "restrike_hold_s": (0.0, 0.2, 0.3, 0.5),
}
"""The transcription rules tuned second, on what the bowing plan makes of the notes (they
change frames and chords, which onset and note F1 do not see): every combination, on top of
the config :func:`violinist.models.transcription_tuning.leave_one_out` chose (the shipped
defaults of these fields are the best combination on all three shared recordings). Snaps stay
below 0.1 s, the onset gap of a fast run's notes (a wider snap makes a run's neighbours one
chord). The rolled-chord snap takes only notes entering above notes that still sound, so it
may reach a little further, but not to the gap of a fast run across the strings, whose notes
ring on (0.13 s in the Double's semiquavers: a reach of 0.16 s, once in this grid, joined
them when tuned on the other two recordings and lost the Double 6 % of its string
agreement). The re-strike holds start at 0.2 s: at 0.1 s the notes of a fast run ringing on
under the next are struck again too, and the Double's string agreement fell from 0.913 to
0.782 (measured on the shipped decoding)."""


def scored_plan(notes: Sequence[Any], frames: int):
    """The bowing plan :func:`plan_scores` compares: ``PerformerStyle()``'s playing of ``notes``
    (cut to ``frames`` frames at 30 fps), seed 0."""
    from violinist.models.music import FPS
    from violinist.sim.bowing_plan import plan_bowing
    from violinist.sim.performer import PerformerStyle
    from violinist.motion_evaluation import _cut_notes

    return plan_bowing(_cut_notes(list(notes), frames / FPS), PerformerStyle().playing, fps=FPS,
                       seed=0, num_frames=frames)


def plan_agreement(est: Any, truth: Any) -> dict[str, float]:
    """Two plans of :func:`scored_plan` compared: stroke-start F1 at +-3 frames
    (``stroke_f1``), string and stopped-pitch agreement over the truth's sounding frames
    (``string``, ``pitch``)."""
    from violinist.models.metrics import (event_counts, event_f1_from_counts, pitch_agreement,
                                string_agreement)
    from violinist.motion_evaluation import STROKE_TOLERANCES

    sounding = np.asarray(truth.sounding)
    return {"stroke_f1": event_f1_from_counts(event_counts(
                np.asarray(est.stroke_start_frames), np.asarray(truth.stroke_start_frames),
                max(STROKE_TOLERANCES))),
            "string": string_agreement(np.asarray(est.string_index), np.asarray(est.double_stop),
                                       np.asarray(truth.string_index),
                                       np.asarray(truth.double_stop), sounding),
            "pitch": pitch_agreement(np.asarray(est.pitch), np.asarray(truth.pitch), sounding)}


def plan_scores(notes: Sequence[Any], true_notes: Sequence[Any], frames: int) -> dict[str, float]:
    """The bowing plan (:func:`scored_plan`, ``frames`` frames) of ``notes`` against that of
    ``true_notes`` (:func:`plan_agreement`): the notes rows' columns without the arm."""
    return plan_agreement(scored_plan(notes, frames), scored_plan(true_notes, frames))


TIMING_JITTERS_S = (0.01, 0.02)
"""Standard deviations (s) of the onset noise :func:`timing_sensitivity_rows` adds."""


def jittered(notes: Sequence[Any], jitter_s: float, seed: int = 0) -> list[Any]:
    """``notes`` with every onset moved by seeded Gaussian noise of s.d. ``jitter_s`` (s), a
    note's offset with it; notes sharing an onset (a chord) move together."""
    from dataclasses import replace

    rng = np.random.default_rng(seed)
    onsets = sorted({n.onset for n in notes})
    moves = dict(zip(onsets, rng.normal(0.0, jitter_s, len(onsets))))
    return [replace(n, onset=max(0.0, n.onset + moves[n.onset]),
                    offset=max(0.0, n.onset + moves[n.onset]) + (n.offset - n.onset))
            for n in notes]


def timing_sensitivity_rows(recordings: Sequence[Any], frames: Sequence[int],
                            jitters_s: Sequence[float] = TIMING_JITTERS_S, seed: int = 0
                            ) -> dict[str, dict[str, float]]:
    """How much of the notes rows' stroke, string and pitch agreement is lost to timing alone:
    for each recording (its ``frames``) and jitter, :func:`plan_scores` of the real notes with
    their onsets jittered (:func:`jittered`) against the real notes. A transcription whose
    onsets are good to that s.d. cannot be expected to score much above its row."""
    rows = {}
    for recording, T in zip(recordings, frames):
        truth = scored_plan(recording.notes, T)
        for jitter in jitters_s:
            rows[f"{recording.name}: true notes, onsets +- {1000 * jitter:g} ms"] = \
                plan_agreement(scored_plan(jittered(recording.notes, jitter, seed), T), truth)
    return rows


def plan_criterion(scores: Sequence[dict[str, float]]) -> float:
    """Mean over recordings of (stroke F1 + string + pitch) / 3 (:func:`plan_scores`)."""
    return float(np.mean([(s["stroke_f1"] + s["string"] + s["pitch"]) / 3 for s in scores]))


def plan_rule_table(config: Any, recordings: Sequence[Any], posts: Sequence[Any],
                    grid: dict[str, tuple[float, ...]] = PLAN_GRID
                    ) -> tuple[list[Any], np.ndarray]:
    """Every combination of ``grid`` on top of ``config`` (a TranscriptionConfig), in
    ``itertools.product`` order (the rules off first), and its score on each of ``recordings``
    (their posteriors ``posts``): (candidates, (C, N) table of (stroke F1 + string + pitch) / 3,
    :func:`plan_scores`). Each recording is decoded and planned once a candidate, so a
    leave-one-out over N recordings that reads one table costs C x N plans, not C x N x (N-1)."""
    import itertools
    from dataclasses import replace

    from violinist.models.music import FPS
    from violinist.models.transcription import decode_notes, postprocess, to_notes

    decoded = [decode_notes(post, config) for post in posts]
    frames = [int(round((r.seconds if np.isfinite(r.seconds) else post.seconds) * FPS)) + 1
              for r, post in zip(recordings, posts)]
    truths = [scored_plan(r.notes, T) for r, T in zip(recordings, frames)]
    names = list(grid)
    candidates = [replace(config, **dict(zip(names, values)))
                  for values in itertools.product(*(grid[name] for name in names))]
    table = np.array([[plan_criterion([plan_agreement(
                           scored_plan(to_notes(postprocess(d, candidate)[0]), T), truth)])
                       for d, truth, T in zip(decoded, truths, frames)]
                      for candidate in candidates]).reshape(len(candidates), len(recordings))
    return candidates, table


def best_plan_rules(candidates: Sequence[Any], table: np.ndarray,
                    columns: Sequence[int]) -> tuple[Any, float]:
    """The candidate of :func:`plan_rule_table` whose mean score over the recordings
    ``columns`` is highest -> (config, that mean); ties keep the earlier candidate."""
    means = [float(np.mean(row[list(columns)])) for row in np.asarray(table)]
    best = int(np.argmax(means))
    return candidates[best], means[best]


def tune_plan_rules(config: Any, recordings: Sequence[Any], posts: Sequence[Any],
                    grid: dict[str, tuple[float, ...]] = PLAN_GRID) -> tuple[Any, float]:
    """The combination of ``grid`` on top of ``config`` (a TranscriptionConfig) whose notes score
    best by :func:`plan_criterion` on ``recordings`` (their posteriors ``posts``) -> (config,
    criterion). Ties keep the earlier combination (the rules off come first)."""
    candidates, table = plan_rule_table(config, recordings, posts, grid)
    return best_plan_rules(candidates, table, range(len(recordings)))


def tune_plan_rules_held_out(configs: Sequence[Any], recordings: Sequence[Any],
                             posts: Sequence[Any],
                             grid: dict[str, tuple[float, ...]] = PLAN_GRID
                             ) -> list[tuple[Any, float]]:
    """For each recording ``i`` in turn held out, :func:`tune_plan_rules` on top of
    ``configs[i]`` (the decoding chosen without it) on the other recordings: the same choices,
    with one :func:`plan_rule_table` over all recordings for each distinct config (the held-out
    recordings' decodings are mostly the same config), so the cost grows as N, not N^2."""
    from violinist.models.errors import ViolinistError

    if not len(configs) == len(recordings) == len(posts):
        raise ViolinistError(f"the plan rules' leave-one-out needs one config and one "
                             f"posteriors per recording, got {len(configs)}, {len(posts)} for "
                             f"{len(recordings)}")
    tables: dict[Any, tuple[list[Any], np.ndarray]] = {}
    chosen = []
    for i, config in enumerate(configs):
        if config not in tables:
            tables[config] = plan_rule_table(config, recordings, posts, grid)
        others = [j for j in range(len(recordings)) if j != i]
        chosen.append(best_plan_rules(*tables[config], others))
    return chosen


def transcriber(cache_dir: Path | None):
    """The transcription source: for a held-out recording, the config of the tuning grid that
    scores best on the other recordings (the leave-one-out result is computed once for a set
    of recordings and kept in ``cache_dir``), decoded from the model's posteriors (cached)."""
    from violinist.models import transcription_tuning as tuning
    from violinist.models.transcription import TranscriptionConfig, notes_from_posteriors

    posterior_dir = (Path(cache_dir) if cache_dir is not None
                     else tuning.DEFAULT_CACHE.parent) / POSTERIOR_SUBDIR
    results: dict[tuple[str, ...], dict] = {}

    def tuned(recordings: Sequence[Any]) -> dict:
        names = tuple(sorted(r.name for r in recordings))
        if names in results:
            return results[names]
        from violinist.motion_evaluation import content_key

        ordered = sorted(recordings, key=lambda r: r.name)
        key = content_key("tuning", [(r.name, str(r.audio_path)) for r in ordered],
                          [np.array([[n.onset, n.offset, n.pitch] for n in r.notes])
                           for r in ordered], repr(tuning.GRID), repr(tuning.TUNING_BASE),
                          repr(PLAN_GRID))
        path = None if cache_dir is None else Path(cache_dir) / f"tuning-{key}.json"
        if path is not None and path.is_file():
            result = json.loads(path.read_text(encoding="utf-8"))
        else:
            posts = [tuning.cached_posteriors(r, posterior_dir, threads=1) for r in ordered]
            result = tuning.leave_one_out(ordered, posts, grid=tuning.GRID)
            entries = [result["held_out"][r.name] for r in ordered]
            chosen = tune_plan_rules_held_out(
                [TranscriptionConfig(**entry["config"]) for entry in entries], ordered, posts)
            for entry, (config, score) in zip(entries, chosen):
                entry["config"] = config.to_dict()
                entry["plan_criterion"] = score
            if path is not None:
                from violinist.models.io import atomic_path

                path.parent.mkdir(parents=True, exist_ok=True)
                with atomic_path(path) as tmp:
                    tmp.write_text(json.dumps(result, default=float), encoding="utf-8")
        results[names] = result
        return result

    def source(recording: Any, others: Sequence[Any], audio: np.ndarray):
        result = tuned([recording, *others])
        entry = result["held_out"][recording.name]
        config = TranscriptionConfig(**entry["config"])
        post = tuning.cached_posteriors(recording, posterior_dir, threads=1)
        notes = notes_from_posteriors(post, config).notes
        return list(notes), {"config": entry["config"], "tuned_on": [r.name for r in others],
                             "tuning_criterion": entry["tuning_criterion"],
                             "plan_criterion": entry.get("plan_criterion"),
                             "grid_size": result["grid_size"], "notes": len(notes)}

    return source


def aligner(cache_dir: Path | None):
    """The score source: the recording's score (``scores/<work>/<piece>.mxl``, every repeat
    version tried) aligned to its audio by :func:`violinist.models.alignment.align_score_file` with
    the shipped :class:`~violinist.models.alignment.AlignmentConfig`; the aligned notes (with their
    slur groups) are kept in ``cache_dir`` by the content of the audio and the score. A recording
    without a score gives no notes (None) and says why."""
    from violinist.models.alignment import AlignmentConfig, align_score_file
    from violinist.models.alignment_eval import bach_entry
    from violinist.models.notes import Note

    config = AlignmentConfig()

    def source(recording: Any, others: Sequence[Any], audio: np.ndarray):
        from violinist.motion_evaluation import content_key

        from violinist.models.errors import DatasetError

        try:
            score = bach_entry(recording.name, Path(recording.audio_path).parents[2]).score_path
        except DatasetError as exc:
            return None, {"left_out": str(exc)}
        semitones = recording.tuning_semitones
        key = content_key("alignment", np.asarray(audio), score, repr(config), semitones)
        path = None if cache_dir is None else Path(cache_dir) / f"alignment-{key}.json"
        if path is not None and path.is_file():
            done = json.loads(path.read_text(encoding="utf-8"))
        else:
            aligned = align_score_file(audio, score, config, semitones=semitones)
            done = {"score": score.name, "cost": aligned.cost, "mismatch": aligned.mismatch,
                    "repeats": aligned.repeats, "config": repr(config),
                    "notes": [[n.onset, n.offset, n.pitch, n.velocity, n.slur]
                              for n in aligned.notes]}
            if path is not None:
                from violinist.models.io import atomic_path

                path.parent.mkdir(parents=True, exist_ok=True)
                with atomic_path(path) as tmp:
                    tmp.write_text(json.dumps(done, default=float), encoding="utf-8")
        notes = [Note(float(a), float(b), int(p), int(v), slur=int(s))
                 for a, b, p, v, s in done["notes"]]
        return notes, {k: v for k, v in done.items() if k != "notes"}

    return source
