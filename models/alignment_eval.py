"""Score alignment measured on the Bach Violin Dataset against its real note alignments.

For a recording ``name`` of ``info.csv``: the score is ``scores/<work>/<bwvNNNN_movM>.mxl``
(``score_filename`` without its repeat suffix); the repeats the player took are ``repeat1``,
``repeat2`` (1 taken, 0 not, ``-`` none). The true onsets are the rows of
``alignments/<collection>/<name>.csv`` plus the movement's ``start``; each row's score note is
the same row of ``notes/<collection>/<name>.csv`` (score ticks, MIDI pitch).

Correspondence is exact where it can be: every aligned note of the chosen score version gets
its (tick, pitch) from the same version read in quarter notes (tempo 60: seconds = quarters),
times the notes table's ticks per quarter (found as the value that matches most rows); a note
and a row with the same (tick, pitch) are a pair, one-to-one. Rows with no such note (the
score reader merged two voices' unison, or another repeat version was chosen) are counted as
unmatched, not guessed.

Beside each error: the *linear* control, the score stretched evenly from the first to the last
sounding frame of the recording (what an alignment that ignores the music would do).

The real alignments are estimates too, so both the aligned onsets and the real ones are also
measured against a third, independent reading of the same audio: the transcriber's onsets
(:func:`onset_distances_ms`, the nearest transcribed onset of the same pitch). Where the aligned
onsets sit near the transcribed ones and the real ones do not, it is the real alignment that
is loose. Run ``python -m violinist.models.alignment_eval`` for the table.
"""

from __future__ import annotations

import csv
import math
import os
import re
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from violinist.models.alignment import (AlignmentConfig, FRAME_RATE, align_score, audio_features)
from violinist.models.datasets import (DEFAULT_BACH_VIOLIN, bach_row_files,
                                       info_tuning_semitones, movement_audio, movement_offset,
                                       parse_clock)
from violinist.models.errors import DatasetError
from violinist.models.features import SAMPLE_RATE
from violinist.models.notes import Note
from violinist.models.scores import load_score_versions
from violinist.models.transcription import transcribe

TICKS_PER_QUARTER_CANDIDATES = (24, 48, 96, 120, 192, 240, 480, 960, 12, 4, 1)
"""Resolutions a notes table may be written in (ticks per quarter note)."""


@dataclass(frozen=True)
class AlignmentEvaluation:
    """One recording's score-alignment errors (ms) and what was aligned."""

    name: str
    score_path: Path
    played_repeats: tuple[bool, ...] | None
    chosen_repeats: tuple[bool, ...] | None
    rows: int
    matched: int
    median_ms: float
    p90_ms: float
    mean_ms: float
    within_50ms: float
    linear_median_ms: float
    linear_p90_ms: float
    aligned_to_transcription_ms: float
    """Median distance (ms) from each matched aligned onset to the transcription's
    (:func:`onset_distances_ms`)."""
    reference_to_transcription_ms: float
    """The same for the real alignment's onsets of those rows."""
    reference_lag_low_ms: float
    reference_lag_high_ms: float
    """The lowest and highest median lag (ms) of the transcription's onsets behind the real
    alignment's, over :data:`DRIFT_WINDOW_S` windows (:func:`lag_drift_ms`; every row of the
    alignment with a transcribed onset of its pitch within :data:`DRIFT_MATCH_S`)."""
    aligned_lag_low_ms: float
    aligned_lag_high_ms: float
    """The same for the aligned score's onsets behind the real alignment's (the matched
    rows): a second reading of the audio, independent of the transcriber."""
    cost: float
    mismatch: bool
    align_s: float
    audio_s: float

    def to_dict(self) -> dict[str, object]:
        out = {k: getattr(self, k) for k in self.__dataclass_fields__}
        out["score_path"] = self.score_path.name
        return out


@dataclass(frozen=True)
class BachEntry:
    """What info.csv says about one recording."""

    name: str
    audio_path: Path
    score_path: Path
    notes_path: Path
    alignment_path: Path
    start: float
    played_repeats: tuple[bool, ...] | None
    end: float = math.inf
    """The movement's end in the audio file (s; inf: the file's end)."""
    tuning_semitones: int = 0
    """How far below its score the recording sounds (1: baroque tuning, A4 = 415 Hz)."""


def bach_entry(name: str, root: str | os.PathLike = DEFAULT_BACH_VIOLIN) -> BachEntry:
    """The files and repeats of recording ``name``; DatasetError when one is missing."""
    root = Path(root)
    info = root / "info.csv"
    if not info.is_file():
        raise DatasetError(f"{root} has no info.csv: not the Bach Violin Dataset")
    with info.open(newline="", encoding="utf-8") as fh:
        rows = [r for r in csv.DictReader(fh) if r.get("filename") == name]
    if not rows:
        raise DatasetError(f"{info} lists no recording {name!r}")
    row = rows[0]
    piece = re.match(r"(bwv\d+_mov\d+)", row.get("score_filename", ""))
    if piece is None:
        raise DatasetError(f"{info}: {name!r} has no usable score_filename")
    flags = [row.get("repeat1", "-"), row.get("repeat2", "-")]
    played = None if "-" in flags else tuple(f.strip() == "1" for f in flags)
    notes_path, alignment_path, audio_path = bach_row_files(root, row)
    entry = BachEntry(
        name=name, audio_path=audio_path,
        score_path=root / "scores" / row["work"].lower() / f"{piece.group(1)}.mxl",
        notes_path=notes_path, alignment_path=alignment_path,
        start=parse_clock(row["start"]), played_repeats=played,
        end=parse_clock(row["end"]) if row.get("end") else math.inf,
        tuning_semitones=info_tuning_semitones(row))
    for path in (entry.audio_path, entry.score_path, entry.notes_path, entry.alignment_path):
        if not path.is_file():
            raise DatasetError(f"{name!r}: {path} is missing")
    return entry


def _table(path: Path, columns: Sequence[str]) -> np.ndarray:
    try:
        with path.open(newline="", encoding="utf-8") as fh:
            return np.array([[float(r[c]) for c in columns] for r in csv.DictReader(fh)],
                            dtype=np.float64).reshape(-1, len(columns))
    except (OSError, KeyError, ValueError) as exc:
        raise DatasetError(f"cannot read {path}: {exc}") from None


def matched_onset_errors(aligned: Sequence[Note], quarters: Sequence[Note],
                         row_ticks: np.ndarray, row_pitch: np.ndarray,
                         row_onset_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """One-to-one pairs of aligned notes and true rows by (tick, pitch).

    ``aligned[i]`` and ``quarters[i]`` are the same note (times in audio seconds and in
    quarter notes); rows give score ticks (R,), pitch (R,) and true onset in audio seconds
    (R,). Returns the (M,) signed errors (aligned - true, seconds) and the (M,) row indices.
    """
    best: tuple[np.ndarray, np.ndarray] = (np.zeros(0), np.zeros(0, dtype=np.int64))
    for tpq in TICKS_PER_QUARTER_CANDIDATES:
        free: dict[tuple[int, int], list[int]] = {}
        for r, (tick, pitch) in enumerate(zip(row_ticks, row_pitch)):
            free.setdefault((int(round(tick)), int(round(pitch))), []).append(r)
        errors, rows = [], []
        for note, q in zip(aligned, quarters):
            key = (int(round(q.onset * tpq)), q.pitch)
            if free.get(key):
                r = free[key].pop(0)
                errors.append(note.onset - row_onset_s[r])
                rows.append(r)
        if len(rows) > len(best[1]):
            best = (np.array(errors), np.array(rows, dtype=np.int64))
    return best


TRANSCRIPTION_SEARCH_S = 1.0
"""An onset with no transcribed note of its pitch within this (s) is left out of
:func:`onset_distances_ms` (a note the transcriber missed says nothing about timing)."""


def onset_lags_ms(onsets_s: np.ndarray, pitches: np.ndarray, transcribed: Sequence[Note],
                  search_s: float = TRANSCRIPTION_SEARCH_S) -> tuple[np.ndarray, np.ndarray]:
    """For each onset (N,) s with its MIDI pitch (N,): the nearest transcribed onset of the
    same pitch minus it (ms, > 0 when the transcription hears it later), for those with one
    within ``search_s`` -> (their indices (M,), lags (M,) ms)."""
    by_pitch: dict[int, list[float]] = {}
    for note in transcribed:
        by_pitch.setdefault(int(note.pitch), []).append(float(note.onset))
    sorted_onsets = {p: np.sort(np.asarray(v, dtype=np.float64)) for p, v in by_pitch.items()}
    rows, lags = [], []
    for k, (onset, pitch) in enumerate(zip(np.asarray(onsets_s, dtype=np.float64),
                                           np.asarray(pitches))):
        candidates = sorted_onsets.get(int(round(pitch)))
        if candidates is None:
            continue
        lag = candidates[int(np.argmin(np.abs(candidates - onset)))] - onset
        if abs(lag) <= search_s:
            rows.append(k)
            lags.append(lag * 1000.0)
    return np.asarray(rows, dtype=np.int64), np.asarray(lags, dtype=np.float64)


def onset_distances_ms(onsets_s: np.ndarray, pitches: np.ndarray, transcribed: Sequence[Note],
                       search_s: float = TRANSCRIPTION_SEARCH_S) -> np.ndarray:
    """For each onset (N,) s with its MIDI pitch (N,): the distance (ms) to the nearest
    transcribed onset of the same pitch, for those with one within ``search_s`` -> (M,) ms."""
    return np.abs(onset_lags_ms(onsets_s, pitches, transcribed, search_s)[1])


DRIFT_WINDOW_S = 15.0
"""The stretch (s) over which :func:`lag_drift_ms` takes one median lag."""
DRIFT_MIN_ONSETS = 8
"""Fewest matched onsets a window of :func:`lag_drift_ms` needs to count."""
DRIFT_MATCH_S = 0.2
"""How far (s) :func:`lag_drift_ms` looks for the transcription's onset of a note: a lag is
a small shift, not a missed note."""


def lag_drift_ms(onsets_s: np.ndarray, lags_ms: np.ndarray, window_s: float = DRIFT_WINDOW_S,
                 min_onsets: int = DRIFT_MIN_ONSETS) -> tuple[float, float]:
    """The median lag (ms) of each ``window_s`` stretch of the onsets (M,) s with at least
    ``min_onsets`` lags (M,) ms -> (lowest, highest) of those medians (nan when none counts).
    Lags that wander from window to window, where another reading of the audio wanders with
    them, are the reference's drift."""
    onsets_s, lags_ms = np.asarray(onsets_s, dtype=np.float64), np.asarray(lags_ms, np.float64)
    medians = []
    if onsets_s.size:
        windows = np.floor(onsets_s / window_s).astype(np.int64)
        for w in np.unique(windows):
            inside = lags_ms[windows == w]
            if inside.size >= min_onsets:
                medians.append(float(np.median(inside)))
    if not medians:
        return float("nan"), float("nan")
    return min(medians), max(medians)


def _linear(notes: Sequence[Note], sounding: np.ndarray) -> list[Note]:
    """The notes stretched evenly over the recording's sounding span (the control)."""
    frames = np.flatnonzero(sounding)
    first, last = frames[0] / FRAME_RATE, frames[-1] / FRAME_RATE
    t0, t1 = min(n.onset for n in notes), max(n.offset for n in notes)
    scale = (last - first) / max(t1 - t0, 1e-9)
    return [Note(first + (n.onset - t0) * scale, first + (n.offset - t0) * scale, n.pitch)
            for n in notes]


def evaluate_recording(name: str, root: str | os.PathLike = DEFAULT_BACH_VIOLIN,
                       config: AlignmentConfig = AlignmentConfig(), *,
                       score_path: str | os.PathLike | None = None) -> AlignmentEvaluation:
    """Align recording ``name``'s score (or ``score_path``) and measure onset errors (ms)."""
    entry = bach_entry(name, root)
    score_path = Path(score_path) if score_path is not None else entry.score_path
    audio = movement_audio(entry.audio_path, entry.start, entry.end)
    versions = load_score_versions(score_path)
    in_quarters = load_score_versions(score_path, tempo_bpm=60.0)
    started = time.perf_counter()
    features = audio_features(audio)
    result = align_score(audio, versions, config, features=features,
                         semitones=entry.tuning_semitones)
    align_s = time.perf_counter() - started
    notes_table = _table(entry.notes_path, ("onset", "pitch"))
    times = (_table(entry.alignment_path, ("start",))[:, 0]
             + entry.start - movement_offset(entry.start))
    if len(notes_table) != len(times):
        raise DatasetError(f"{entry.notes_path} and {entry.alignment_path} differ in rows")
    quarters = in_quarters[result.repeats]
    errors, rows = matched_onset_errors(result.notes, quarters, notes_table[:, 0],
                                        notes_table[:, 1], times)
    transcribed = transcribe(audio, semitones=entry.tuning_semitones).notes
    aligned_onsets = times[rows] + errors
    to_transcription = onset_distances_ms(aligned_onsets, notes_table[rows, 1], transcribed)
    reference_to_transcription = onset_distances_ms(times[rows], notes_table[rows, 1],
                                                    transcribed)
    lagged, lags = onset_lags_ms(times, notes_table[:, 1], transcribed, DRIFT_MATCH_S)
    drift_low, drift_high = lag_drift_ms(times[lagged], lags)
    aligned_low, aligned_high = lag_drift_ms(times[rows], errors * 1000.0)
    sounding = features.chroma[:, 12] < 0.5
    control, _ = matched_onset_errors(_linear(versions[result.repeats], sounding), quarters,
                                      notes_table[:, 0], notes_table[:, 1], times)
    abs_ms, control_ms = np.abs(errors) * 1000.0, np.abs(control) * 1000.0
    nan = float("nan")
    return AlignmentEvaluation(
        name=name, score_path=score_path, played_repeats=entry.played_repeats,
        chosen_repeats=result.repeats, rows=len(times), matched=int(errors.size),
        median_ms=float(np.median(abs_ms)) if abs_ms.size else nan,
        p90_ms=float(np.percentile(abs_ms, 90)) if abs_ms.size else nan,
        mean_ms=float(abs_ms.mean()) if abs_ms.size else nan,
        within_50ms=float(np.mean(abs_ms <= 50.0)) if abs_ms.size else nan,
        linear_median_ms=float(np.median(control_ms)) if control_ms.size else nan,
        linear_p90_ms=float(np.percentile(control_ms, 90)) if control_ms.size else nan,
        aligned_to_transcription_ms=_median(to_transcription),
        reference_to_transcription_ms=_median(reference_to_transcription),
        reference_lag_low_ms=drift_low, reference_lag_high_ms=drift_high,
        aligned_lag_low_ms=aligned_low, aligned_lag_high_ms=aligned_high,
        cost=result.cost, mismatch=result.mismatch, align_s=align_s,
        audio_s=audio.size / SAMPLE_RATE)


def _median(values: np.ndarray) -> float:
    return float(np.median(values)) if values.size else float("nan")


def evaluate_bach_violin(root: str | os.PathLike = DEFAULT_BACH_VIOLIN,
                         config: AlignmentConfig = AlignmentConfig(),
                         names: Sequence[str] | None = None) -> dict[str, AlignmentEvaluation]:
    """:func:`evaluate_recording` for ``names`` (default: every recording of ``root`` with
    notes, an alignment, audio and a score)."""
    if names is None:
        info = Path(root) / "info.csv"
        try:
            with info.open(newline="", encoding="utf-8") as fh:
                candidates = [r["filename"] for r in csv.DictReader(fh)]
        except (OSError, KeyError, UnicodeDecodeError) as exc:
            raise DatasetError(f"cannot read the recordings' index {info}: "
                               f"{getattr(exc, 'strerror', None) or exc}") from None
        names = []
        for name in candidates:
            try:
                bach_entry(name, root)
            except DatasetError:
                continue
            names.append(name)
    return {name: evaluate_recording(name, root, config) for name in names}


TABLE_COLUMNS = (("median (ms)", "median_ms"), ("90th percentile (ms)", "p90_ms"),
                 ("linear stretch, median (ms)", "linear_median_ms"),
                 ("aligned to transcription, median (ms)", "aligned_to_transcription_ms"),
                 ("real alignment to transcription, median (ms)",
                  "reference_to_transcription_ms"),
                 (f"transcription behind the real alignment, lowest {DRIFT_WINDOW_S:.0f}-s "
                  "median (ms)", "reference_lag_low_ms"),
                 ("the same, highest (ms)", "reference_lag_high_ms"),
                 (f"aligned score behind the real alignment, lowest {DRIFT_WINDOW_S:.0f}-s "
                  "median (ms)", "aligned_lag_low_ms"),
                 ("the same, highest (ms)", "aligned_lag_high_ms"))


def format_table(results: dict[str, AlignmentEvaluation]) -> str:
    """Markdown: one row a recording, the columns of :data:`TABLE_COLUMNS` and the repeats."""
    head = ["recording", *(title for title, _ in TABLE_COLUMNS), "repeats found as played"]
    lines = ["| " + " | ".join(head) + " |",
             "| --- | " + " | ".join("---:" for _ in TABLE_COLUMNS) + " | --- |"]
    for name, result in results.items():
        cells = [f"{getattr(result, key):.1f}" for _, key in TABLE_COLUMNS]
        found = "yes" if result.chosen_repeats == result.played_repeats else "no"
        lines.append("| " + " | ".join([name, *cells, found]) + " |")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    """Print :func:`format_table` for the shared recordings (or ``--root DIR``)."""
    import argparse
    import sys

    from violinist.models.errors import ViolinistError

    parser = argparse.ArgumentParser(prog="python -m violinist.models.alignment_eval",
                                     description=__doc__.splitlines()[0])
    parser.add_argument("--root", default=str(DEFAULT_BACH_VIOLIN),
                        help="Bach Violin Dataset folder (default: %(default)s)")
    args = parser.parse_args(argv)
    try:
        print(format_table(evaluate_bach_violin(args.root)))
    except ViolinistError as exc:
        print(f"alignment_eval: error: {exc}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
