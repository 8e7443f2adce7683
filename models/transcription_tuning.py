"""Tuning the transcription's thresholds on the shared Bach Violin recordings, each held out in
turn.

For each recording the :class:`~violinist.models.transcription.TranscriptionConfig` of a small grid
(:data:`GRID`) that scores best on the *other* recordings is chosen and scored on the held-out
one; the shipped default is the grid's best on all of them. The criterion is the mean over the
tuning recordings of (onset F1 + note F1) / 2 (50 ms, mir_eval, offsets ignored). Every
held-out score stands beside its shifted-in-time control and beside the untuned decoder
(:data:`UNTUNED`: basic-pitch's own default thresholds).

The model's posteriors are computed once per recording and cached in ``cache_dir`` as
``<name>.npz``, so the grid costs only decoding. Run ``python -m
violinist.models.transcription_tuning``.
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
from collections.abc import Mapping, Sequence
from dataclasses import replace
from pathlib import Path

import numpy as np

from violinist.models.datasets import DEFAULT_BACH_VIOLIN, BachRecording, load_bach_violin
from violinist.models.errors import DatasetError
from violinist.models.io import atomic_path
from violinist.models.metrics import shifted_transcription_scores, transcription_scores
from violinist.models.transcription import (FRAME_RATE, Posteriors, TranscriptionConfig,
                                            decode_notes, postprocess, posteriors, to_notes)

DEFAULT_CACHE = Path(".cache") / "transcription"
"""Where the posteriors of the shared recordings are cached (ignored by git)."""

PLAN_RULES_OFF = {"chord_snap_s": 0.0, "roll_snap_s": 0.0, "legato_gap_s": 0.0, "reattack_dip": 0.0,
                  "restrike_hold_s": 0.0}
"""The rules tuned on the bowing plan (``violinist.notes_sources.PLAN_GRID``), off: this stage
tunes the decoding without them."""

UNTUNED = TranscriptionConfig(onset_threshold=0.5, frame_threshold=0.3, gap_frames=11,
                              frame_notes=False, min_note_s=11 / FRAME_RATE, merge_gap_s=0.0,
                              reattack_threshold=0.0, spurious_max_s=0.0, min_amplitude=0.0,
                              **PLAN_RULES_OFF)
"""basic-pitch's own default thresholds (onset 0.5, frame 0.3, 11 frames of energy tolerance,
notes of at least 11 frames), notes started by onset peaks only, with no fragment merging,
spurious-note removal, noise gate, chord snapping or legato holding: the untuned baseline."""

TUNING_BASE = replace(TranscriptionConfig(), **PLAN_RULES_OFF)
"""What the grid's combinations are applied to: the shipped config with the plan rules off."""

GRID: dict[str, tuple] = {
    "onset_threshold": (0.3, 0.4, 0.5, 0.6),
    "frame_threshold": (0.2, 0.3, 0.4),
    "frame_notes": (False, True),
    "min_note_s": (0.05, 0.09, 0.13),
    "merge_gap_s": (0.03, 0.08),
    "reattack_threshold": (0.7, 1.0),
}
"""The tuning grid: every combination of these fields of TranscriptionConfig (the others keep
their defaults; ``min_amplitude``, the noise gate, is set from noise, not tuned here)."""

_DECODE_FIELDS = ("onset_threshold", "low_onset_threshold", "frame_threshold", "gap_frames",
                  "frame_notes", "frame_note_threshold", "min_note_s", "onset_shift_s")
"""The config fields :func:`decode_notes` reads (decoded events are cached on them)."""


def cached_posteriors(recording: BachRecording, cache_dir: str | os.PathLike = DEFAULT_CACHE,
                      threads: int = 0) -> Posteriors:
    """The model's posteriors for ``recording``'s audio (:meth:`BachRecording.audio`, the
    movement's stretch of its file), read at the pitches its notes write
    (:meth:`Posteriors.transposed` by :attr:`BachRecording.tuning_semitones`: a baroque-tuned
    violin sounds them a semitone low). The model's own output is kept in
    ``cache_dir/<name>.<offset>-<end>.npz``: read from there when there, else computed and
    written (atomically)."""
    cache_dir = Path(cache_dir)
    path = cache_dir / f"{recording.name}.{recording.audio_offset:.3f}-{recording.end:.3f}.npz"
    if path.is_file():
        with np.load(path) as data:
            post = Posteriors(note=data["note"], onset=data["onset"])
    else:
        post = posteriors(recording.audio(), keep_contour=False, threads=threads)
        cache_dir.mkdir(parents=True, exist_ok=True)
        with atomic_path(path) as tmp:
            np.savez(tmp, note=post.note, onset=post.onset)
    return post.transposed(recording.tuning_semitones)


def grid_configs(grid: Mapping[str, Sequence] = GRID,
                 base: TranscriptionConfig = TUNING_BASE) -> list[TranscriptionConfig]:
    """Every combination of ``grid``'s values applied to ``base``."""
    names = list(grid)
    return [replace(base, **dict(zip(names, values)))
            for values in itertools.product(*(grid[name] for name in names))]


def evaluate_config(config: TranscriptionConfig, post: Posteriors, recording: BachRecording,
                    decoded_cache: dict | None = None, shifted: bool = False) -> dict[str, float]:
    """Scores of ``config`` on one recording: the keys of
    :func:`~violinist.models.metrics.transcription_scores`, ``notes`` and ``true_notes``, with
    ``shifted=True`` also ``shifted_onset_f1`` and ``shifted_note_f1``, and the post-processing
    counts."""
    key = tuple(getattr(config, name) for name in _DECODE_FIELDS)
    if decoded_cache is not None and key in decoded_cache:
        decoded = decoded_cache[key]
    else:
        decoded = decode_notes(post, config)
        if decoded_cache is not None:
            decoded_cache[key] = decoded
    events, counts = postprocess(decoded, config)
    notes = to_notes(events)
    scores = transcription_scores(notes, recording.notes)
    scores.update(notes=float(len(notes)), true_notes=float(len(recording.notes)),
                  decoded=float(len(decoded)))
    if shifted:
        control = shifted_transcription_scores(notes, recording.notes)
        scores.update(shifted_onset_f1=control["onset_f1"], shifted_note_f1=control["note_f1"])
        scores.update({f"count_{name}": float(value) for name, value in vars(counts).items()})
    return scores


def criterion(scores: Sequence[Mapping[str, float]]) -> float:
    """Mean over recordings of (onset F1 + note F1) / 2."""
    return float(np.mean([(s["onset_f1"] + s["note_f1"]) / 2 for s in scores]))


def leave_one_out(recordings: Sequence[BachRecording], posts: Sequence[Posteriors],
                  grid: Mapping[str, Sequence] = GRID) -> dict:
    """Tune on all but one recording, score the held-out one, for each in turn; and tune on
    all (the shipped default).

    Returns ``{"held_out": {name: {"config", "tuned", "untuned", "tuned_in_sample"}},
    "all": {"config", "criterion"}, "grid_size"}``: ``tuned`` and ``untuned`` are
    :func:`evaluate_config` results (with the shifted control) on the held-out recording.
    """
    if len(recordings) < 2 or len(recordings) != len(posts):
        raise DatasetError("leave-one-out tuning needs at least two recordings with posteriors")
    configs = grid_configs(grid)
    caches: list[dict] = [{} for _ in recordings]
    table = np.array([[criterion([evaluate_config(c, p, r, cache)])
                       for p, r, cache in zip(posts, recordings, caches)] for c in configs])
    result: dict = {"held_out": {}, "grid_size": len(configs)}
    for i, (recording, post) in enumerate(zip(recordings, posts)):
        others = [j for j in range(len(recordings)) if j != i]
        best = int(np.argmax(table[:, others].mean(axis=1)))
        config = configs[best]
        result["held_out"][recording.name] = {
            "config": config.to_dict(),
            "tuned": evaluate_config(config, post, recording, shifted=True),
            "untuned": evaluate_config(UNTUNED, post, recording, shifted=True),
            "tuning_criterion": float(table[best, others].mean()),
        }
    best = int(np.argmax(table.mean(axis=1)))
    result["all"] = {"config": configs[best].to_dict(),
                     "criterion": float(table[best].mean())}
    return result


def format_report(result: Mapping) -> str:
    """The leave-one-out result as a Markdown table (held-out scores, shifted controls, note
    counts) plus the configs chosen."""
    lines = ["| held out | config | onset F1 | note F1 | shifted onset F1 | shifted note F1 "
             "| notes | true notes |", "| --- | --- | ---: | ---: | ---: | ---: | ---: | ---: |"]
    for name, entry in result["held_out"].items():
        for which in ("untuned", "tuned"):
            s = entry[which]
            lines.append(f"| {name} | {which} | {s['onset_f1']:.3f} | {s['note_f1']:.3f} | "
                         f"{s['shifted_onset_f1']:.3f} | {s['shifted_note_f1']:.3f} | "
                         f"{s['notes']:.0f} | {s['true_notes']:.0f} |")
    lines.append("")
    for name, entry in result["held_out"].items():
        lines.append(f"- tuned without {name}: {_changed(entry['config'])}")
    lines.append(f"- tuned on all ({result['grid_size']} configs): "
                 f"{_changed(result['all']['config'])}")
    return "\n".join(lines)


def _changed(config: Mapping) -> str:
    return ", ".join(f"{key}={value}" for key, value in config.items()
                     if key in GRID or key in ("gap_frames",))


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m violinist.models.transcription_tuning",
                                     description=" ".join(__doc__.split("\n\n")[0].split()))
    parser.add_argument("--data", type=Path, default=DEFAULT_BACH_VIOLIN,
                        help="Bach Violin Dataset folder (default ../shared/data/bach-violin)")
    parser.add_argument("--cache", type=Path, default=DEFAULT_CACHE,
                        help="posterior cache folder (default .cache/transcription)")
    parser.add_argument("--json", type=Path, default=None, help="also write the result as JSON")
    parser.add_argument("--threads", type=int, default=0, help="onnxruntime threads (0: all)")
    args = parser.parse_args(argv)
    recordings = load_bach_violin(args.data)
    posts = [cached_posteriors(r, args.cache, args.threads) for r in recordings]
    result = leave_one_out(recordings, posts)
    print(format_report(result))
    if args.json is not None:
        with atomic_path(args.json) as tmp:
            tmp.write_text(json.dumps(result, indent=1, default=float), encoding="utf-8")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
