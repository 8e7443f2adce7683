"""Datasets: the project's paired audio/motion folders, the Bach Violin Dataset's note
alignments, and Kao & Su's released pickles.

- A *dataset folder* holds ``<name>.<audio ext>`` + ``<name>.npz`` (a skeleton written by
  :meth:`SkeletonSequence.save`, optionally with per-frame annotations) for each recording, and
  ``index.json`` listing them: ``{"format": "violinist-dataset", "version": 1, "entries":
  [{name, piece, violinist, audio, motion, seconds, source}, ...]}``.
- The *Bach Violin Dataset* (Dong et al., ICASSP 2022): ``info.csv``, ``audio/<collection>/``,
  ``notes/<collection>/<name>.csv`` (score ticks) and ``alignments/<collection>/<name>.csv``
  (seconds from the movement's start in the audio file, one row per note row). A source file
  may hold several movements: a recording is the file's stretch from :data:`MOVEMENT_LEAD_S`
  before its ``start`` to its ``end`` (:func:`movement_audio`), and its notes count from there.
- *Kao & Su 2020*'s ``train.pkl`` / ``test.pkl``: 28-D features and 45-D (15 joints x 3)
  keypoints, reshaped here to ``(T, 15, 3)``.

Splits go by piece, never by chunks of one piece: a piece is in exactly one of train/val/test.
"""

from __future__ import annotations

import csv
import json
import math
import os
import pickle
import random
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path, PurePosixPath
from typing import Any, Generic, Protocol, TypeVar

import numpy as np

from violinist.models.errors import AudioError, DatasetError, SkeletonError
from violinist.models.features import FEATURE_DIM, SAMPLE_RATE, load_audio
from violinist.models.io import atomic_path
from violinist.models.music import BAROQUE_A4_HZ, CONCERT_A4_HZ, tuning_semitones
from violinist.models.notes import CleanReport, Note, clean_notes
from violinist.models.skeleton import NUM_JOINTS, SkeletonSequence

DEFAULT_BACH_VIOLIN = Path("..") / "shared" / "data" / "bach-violin"
"""Where the Bach Violin Dataset lives by default: ``../shared/data/bach-violin``, relative to
the working folder (the repository's when run from it; every command takes the folder as an
option)."""

INDEX_NAME = "index.json"
INDEX_FORMAT = "violinist-dataset"
INDEX_VERSION = 1
ENTRY_FIELDS: tuple[str, ...] = ("name", "piece", "violinist", "audio", "motion", "seconds",
                                 "source")
"""The keys of one index entry, in the order they are written."""
MOTION_SUFFIX = ".npz"

KEYPOINT_DIM = NUM_JOINTS * 3
"""45: Kao & Su's flattened keypoints, row-major (joint, axis)."""


# --------------------------------------------------------------------------- dataset folders


def _check_text(value: Any, what: str) -> str:
    if not isinstance(value, str) or not value.strip():
        raise DatasetError(f"{what} must be a non-empty string, got {value!r}")
    return value


def _check_inside(value: Any, what: str) -> str:
    """A file name relative to the dataset folder that stays inside it."""
    value = _check_text(value, what)
    parts = PurePosixPath(value.replace("\\", "/"))
    if parts.is_absolute() or ".." in parts.parts or Path(value).is_absolute():
        raise DatasetError(f"{what} {value!r} must be a path inside the dataset folder")
    return value


@dataclass(frozen=True)
class DatasetEntry:
    """One recording of a dataset folder.

    ``name`` is unique in the folder; ``piece`` is what is played (splits never share a piece);
    ``violinist`` who plays it (a person or a performer style); ``audio`` and ``motion`` are file
    names inside the folder (``<name>.<ext>``, ``<name>.npz``); ``seconds`` is the audio's
    length; ``source`` says where the pair came from (e.g. ``"bach-violin"``, ``"synth"``).
    ``folder`` is the dataset folder, set by :func:`load_dataset` and :func:`write_index`.
    """

    name: str
    piece: str
    violinist: str
    audio: str
    motion: str
    seconds: float
    source: str
    folder: Path | None = None

    def __post_init__(self) -> None:
        name = _check_text(self.name, "entry name")
        if "/" in name or "\\" in name:
            raise DatasetError(f"entry name {name!r} must not contain a path separator")
        _check_text(self.piece, f"entry {name!r}: piece")
        _check_text(self.violinist, f"entry {name!r}: violinist")
        _check_inside(self.audio, f"entry {name!r}: audio")
        motion = _check_inside(self.motion, f"entry {name!r}: motion")
        if not motion.endswith(MOTION_SUFFIX):
            raise DatasetError(f"entry {name!r}: motion {motion!r} must be a {MOTION_SUFFIX} file")
        if not isinstance(self.source, str):
            raise DatasetError(f"entry {name!r}: source must be a string, got {self.source!r}")
        if isinstance(self.seconds, bool) or not isinstance(self.seconds, (int, float)) \
                or not math.isfinite(self.seconds) or self.seconds <= 0:
            raise DatasetError(f"entry {name!r}: seconds must be a number > 0, "
                               f"got {self.seconds!r}")
        object.__setattr__(self, "seconds", float(self.seconds))
        if self.folder is not None:
            object.__setattr__(self, "folder", Path(self.folder))

    def _in_folder(self, file_name: str) -> Path:
        if self.folder is None:
            raise DatasetError(f"entry {self.name!r} belongs to no dataset folder yet")
        return self.folder / file_name

    @property
    def audio_path(self) -> Path:
        """The audio file: ``folder / audio``."""
        return self._in_folder(self.audio)

    @property
    def motion_path(self) -> Path:
        """The skeleton file: ``folder / motion``."""
        return self._in_folder(self.motion)

    def load_motion(self) -> SkeletonSequence:
        """The entry's skeleton (T, 15, 3) with its annotations."""
        path = self.motion_path
        if not path.is_file():
            raise DatasetError(f"entry {self.name!r}: motion file {path} is missing")
        try:
            return SkeletonSequence.load(path)
        except SkeletonError as exc:
            raise DatasetError(f"entry {self.name!r}: {exc}") from None

    def load_audio(self) -> np.ndarray:
        """The entry's audio, mono float32 at 44.1 kHz: (n,)."""
        path = self.audio_path
        if not path.is_file():
            raise DatasetError(f"entry {self.name!r}: audio file {path} is missing")
        return load_audio(path)

    def to_dict(self) -> dict[str, str | float]:
        """The index fields (``folder`` is implied by where the index lives)."""
        return {key: getattr(self, key) for key in ENTRY_FIELDS}

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], folder: str | os.PathLike | None = None
                  ) -> "DatasetEntry":
        """Inverse of :meth:`to_dict`; raises DatasetError for missing or extra keys."""
        if not isinstance(data, Mapping):
            raise DatasetError(f"an index entry must be an object, got {type(data).__name__}")
        missing = [key for key in ENTRY_FIELDS if key not in data]
        if missing:
            raise DatasetError(f"index entry {data.get('name', '?')!r} lacks {', '.join(missing)}")
        extra = sorted(set(data) - set(ENTRY_FIELDS))
        if extra:
            raise DatasetError(f"index entry {data['name']!r} has unknown keys {', '.join(extra)}")
        return cls(**{key: data[key] for key in ENTRY_FIELDS},
                   folder=None if folder is None else Path(folder))


def _check_folder(folder: str | os.PathLike) -> Path:
    folder = Path(folder)
    if not folder.is_dir():
        raise DatasetError(f"no dataset folder at {folder}")
    return folder


def _check_entries(folder: Path, entries: Sequence[DatasetEntry]) -> None:
    names: set[str] = set()
    for entry in entries:
        if entry.name in names:
            raise DatasetError(f"dataset {folder} lists {entry.name!r} twice")
        names.add(entry.name)
        for kind, file_name in (("audio", entry.audio), ("motion", entry.motion)):
            if not (folder / file_name).is_file():
                raise DatasetError(f"entry {entry.name!r}: {kind} file {folder / file_name} "
                                   "is missing")


def write_index(folder: str | os.PathLike, entries: Iterable[DatasetEntry]) -> list[DatasetEntry]:
    """Write ``folder/index.json`` for ``entries`` whose files are already in ``folder``.

    Written to a temporary name and renamed, so a reader never sees half an index. Returns the
    entries bound to ``folder``. Raises DatasetError for a missing folder or file, no entries,
    or a name listed twice.
    """
    folder = _check_folder(folder)
    entries = list(entries)
    if not entries:
        raise DatasetError(f"no entries to index in {folder}")
    for entry in entries:
        if not isinstance(entry, DatasetEntry):
            raise DatasetError(f"index entries must be DatasetEntry, got {type(entry).__name__}")
    _check_entries(folder, entries)
    document = {"format": INDEX_FORMAT, "version": INDEX_VERSION,
                "entries": [entry.to_dict() for entry in entries]}
    with atomic_path(folder / INDEX_NAME) as tmp, open(tmp, "w", encoding="utf-8") as fh:
        json.dump(document, fh, indent=1, ensure_ascii=False)
        fh.write("\n")
    return [replace(entry, folder=folder) for entry in entries]


def load_dataset(folder: str | os.PathLike) -> list[DatasetEntry]:
    """Read ``folder/index.json`` -> its entries, in index order, each with its files present.

    Raises DatasetError for a missing folder or index, an index that is not this format, or an
    entry whose audio or motion file is missing.
    """
    folder = _check_folder(folder)
    index = folder / INDEX_NAME
    if not index.is_file():
        raise DatasetError(f"dataset folder {folder} has no {INDEX_NAME}")
    try:
        document = json.loads(index.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise DatasetError(f"cannot read {index}: {exc}") from None
    if not isinstance(document, dict) or document.get("format") != INDEX_FORMAT:
        raise DatasetError(f"{index} is not a {INDEX_FORMAT} index")
    if document.get("version") != INDEX_VERSION:
        raise DatasetError(f"{index} has version {document.get('version')!r}; this code reads "
                           f"version {INDEX_VERSION}")
    raw = document.get("entries")
    if not isinstance(raw, list) or not raw:
        raise DatasetError(f"{index} lists no entries")
    entries = [DatasetEntry.from_dict(item, folder) for item in raw]
    _check_entries(folder, entries)
    return entries


# --------------------------------------------------------------------------------- splits


class HasPiece(Protocol):
    """Anything split by piece: a DatasetEntry, a BachRecording."""

    @property
    def piece(self) -> str: ...


ItemT = TypeVar("ItemT", bound=HasPiece)


class SizedPiece(HasPiece, Protocol):
    """Anything split by piece and frames: a TrainingSequence."""

    def __len__(self) -> int: ...


SizedT = TypeVar("SizedT", bound=SizedPiece)
VAL_FRACTION = 0.2
"""Share of the frames :func:`split_by_frames` holds out for validation by default."""


@dataclass(frozen=True)
class Split(Generic[ItemT]):
    """Train/validation/test items; no piece appears in two of them. Order follows the input."""

    train: tuple[ItemT, ...]
    val: tuple[ItemT, ...]
    test: tuple[ItemT, ...]

    def pieces(self) -> dict[str, frozenset[str]]:
        """The pieces of each part: ``{"train": ..., "val": ..., "test": ...}``."""
        return {part: frozenset(item.piece for item in getattr(self, part))
                for part in ("train", "val", "test")}


def split_by_piece(items: Iterable[ItemT], val_pieces: Iterable[str] = (),
                   test_pieces: Iterable[str] = ()) -> Split[ItemT]:
    """Put every item of a ``val_pieces`` piece in val, of a ``test_pieces`` piece in test, the
    rest in train.

    Raises DatasetError for no items, a piece named in both lists, a named piece that no item
    plays, or no piece left for training.
    """
    items = list(items)
    if not items:
        raise DatasetError("nothing to split: no items")
    val, test = set(val_pieces), set(test_pieces)
    both = val & test
    if both:
        raise DatasetError(f"pieces in both validation and test: {', '.join(sorted(both))}")
    known = {item.piece for item in items}
    unknown = (val | test) - known
    if unknown:
        raise DatasetError(f"no item plays the piece(s) {', '.join(sorted(unknown))}")
    if not known - val - test:
        raise DatasetError("every piece is held out: no piece left for training")
    return Split(train=tuple(i for i in items if i.piece not in val and i.piece not in test),
                 val=tuple(i for i in items if i.piece in val),
                 test=tuple(i for i in items if i.piece in test))


def split_by_frames(items: Iterable[SizedT], val_fraction: float = VAL_FRACTION, *,
                    seed: int = 0) -> Split[SizedT]:
    """Hold out whole pieces for validation, shuffled with ``seed``, until they hold at least
    ``val_fraction`` of the frames (``len(item)``): at least one piece, and at least one left
    for training. The same seed gives the same split.

    Raises DatasetError for fewer than two pieces or a fraction outside (0, 1).
    """
    items = list(items)
    pieces = sorted({item.piece for item in items})
    if len(pieces) < 2:
        raise DatasetError(f"a split by piece needs at least 2 pieces, got {len(pieces)}")
    if not 0.0 < val_fraction < 1.0:
        raise DatasetError(f"val_fraction must be in (0, 1), got {val_fraction}")
    frames = {p: 0 for p in pieces}
    for item in items:
        frames[item.piece] += len(item)
    order = list(pieces)
    random.Random(seed).shuffle(order)
    total = sum(frames.values())
    chosen, held = [], 0
    for piece in order[:-1]:
        chosen.append(piece)
        held += frames[piece]
        if held >= val_fraction * total:
            break
    return split_by_piece(items, val_pieces=chosen)


def _held_out_count(fraction: float, n_pieces: int, what: str) -> int:
    if not (isinstance(fraction, (int, float)) and 0.0 <= fraction < 1.0):
        raise DatasetError(f"{what} fraction must be in [0, 1), got {fraction!r}")
    return 0 if fraction == 0 else max(1, round(fraction * n_pieces))


def split_by_fraction(items: Iterable[ItemT], val_fraction: float = 0.1,
                      test_fraction: float = 0.1, *, seed: int = 0) -> Split[ItemT]:
    """Hold out about ``val_fraction`` / ``test_fraction`` of the *pieces* (at least one each
    when the fraction is > 0), chosen by ``seed``; the same seed gives the same split.

    Raises DatasetError when there are too few pieces to leave one for training.
    """
    items = list(items)
    pieces = sorted({item.piece for item in items})
    n_val = _held_out_count(val_fraction, len(pieces), "validation")
    n_test = _held_out_count(test_fraction, len(pieces), "test")
    if n_val + n_test >= len(pieces):
        raise DatasetError(f"{len(pieces)} piece(s) cannot give {n_val} validation and {n_test} "
                           "test piece(s) and still leave one for training")
    order = [pieces[i] for i in np.random.default_rng(seed).permutation(len(pieces))]
    return split_by_piece(items, val_pieces=order[:n_val], test_pieces=order[n_val:n_val + n_test])


# ------------------------------------------------------------------- Bach Violin Dataset


@dataclass(frozen=True)
class BachRecording:
    """One aligned recording of the Bach Violin Dataset.

    ``start``/``end`` (s) bound the movement in the audio file, which may hold other movements
    too; the recording's audio is the file from :attr:`audio_offset` to ``end``
    (:meth:`audio`). ``notes`` are sorted by (onset, pitch), in seconds of that audio's clock
    (the alignment's times plus ``start - audio_offset``), cleaned by
    :func:`violinist.models.notes.clean_notes`; ``clean_report`` says what the cleaner repaired or
    dropped. ``piece`` is e.g. ``"bwv1002_mov6"``. ``tuning_semitones``: how far below its
    (written) notes the recording sounds, :func:`info_tuning_semitones`.
    """

    name: str
    collection: str
    audio_path: Path
    notes: list[Note]
    piece: str
    violinist: str
    work: str
    movement: str
    start: float
    end: float
    clean_report: CleanReport = CleanReport()
    tuning_semitones: int = 0

    @property
    def audio_offset(self) -> float:
        """Where the recording's audio starts in the file (s): :func:`movement_offset`."""
        return movement_offset(self.start)

    @property
    def seconds(self) -> float:
        """The recording's length (s) from :attr:`audio_offset` to ``end`` (inf when info.csv
        gives no end: the file's end)."""
        return self.end - self.audio_offset

    def audio(self) -> np.ndarray:
        """The movement's samples (n,), mono float32 at 44.1 kHz: :func:`movement_audio`."""
        return movement_audio(self.audio_path, self.start, self.end)


MOVEMENT_LEAD_S = 1.0
"""Audio kept before a movement's listed start (s): info.csv gives starts to the second (the
shared files of one movement each begin 1 s before theirs), and a movement's first note needs
its attack heard whole."""


def movement_offset(start: float) -> float:
    """Where a movement listed at ``start`` s begins in its file (s): ``start -``
    :data:`MOVEMENT_LEAD_S`, at least 0."""
    return max(0.0, float(start) - MOVEMENT_LEAD_S)


def movement_audio(path: str | os.PathLike, start: float, end: float = math.inf) -> np.ndarray:
    """The samples (n,) (mono float32, 44.1 kHz) of the movement listed from ``start`` to
    ``end`` s in the audio file ``path``: from :func:`movement_offset` to ``end`` (or the file's
    end), a copy of the file's samples there. The movements of one file share one decoding
    (:func:`_decoded_file`). AudioError (one line) when the file does not decode or the stretch
    holds nothing."""
    audio = _decoded_file(path)
    first = int(round(movement_offset(start) * SAMPLE_RATE))
    last = len(audio) if not math.isfinite(end) else min(len(audio), int(round(end * SAMPLE_RATE)))
    if last <= first:
        raise AudioError(f"{path}: the movement from {start:g} s to {end:g} s lies past the "
                         f"audio's end ({len(audio) / SAMPLE_RATE:.1f} s)")
    return audio[first:last].copy()


_LAST_DECODED: list[tuple[tuple[str, int, int], np.ndarray]] = []
"""The audio file :func:`_decoded_file` decoded last: ((resolved path, size, mtime ns), its
samples, read-only)."""


def _decoded_file(path: str | os.PathLike) -> np.ndarray:
    """``load_audio(path)``, read-only; a file decoded last and unchanged since (same size and
    modification time) is not decoded again. A file of several movements (the full dataset's
    ``emil-telmanyi_bwv1001.mp3`` holds a whole sonata, 18 min) is then decoded once for all of
    them, not once a movement."""
    try:
        stat = Path(path).stat()
        key = (str(Path(path).resolve()), stat.st_size, stat.st_mtime_ns)
    except OSError:
        return load_audio(path)  # load_audio says what is wrong with it, in one line
    if _LAST_DECODED and _LAST_DECODED[0][0] == key:
        return _LAST_DECODED[0][1]
    _LAST_DECODED.clear()  # the previous file's samples go before the next is decoded
    audio = load_audio(path)
    audio.setflags(write=False)
    _LAST_DECODED.append((key, audio))
    return audio


def info_tuning_semitones(row: Mapping[str, str]) -> int:
    """How far below its notes an info.csv row's recording sounds (semitones,
    :func:`violinist.models.music.tuning_semitones`): 1 where ``baroque_tuning`` is 1 (the
    violin tuned to A4 = 415 Hz), else 0."""
    baroque = (row.get("baroque_tuning") or "0").strip() == "1"
    return tuning_semitones(BAROQUE_A4_HZ if baroque else CONCERT_A4_HZ)


def parse_clock(text: str) -> float:
    """``"h:mm:ss"`` (or ``"m:ss"``, ``"ss"``, seconds may have decimals) -> seconds."""
    parts = str(text).strip().split(":")
    try:
        values = [float(p) for p in parts]
    except ValueError:
        raise DatasetError(f"not a h:mm:ss time: {text!r}") from None
    if not 1 <= len(values) <= 3 or any(v < 0 or not math.isfinite(v) for v in values):
        raise DatasetError(f"not a h:mm:ss time: {text!r}")
    seconds = 0.0
    for value in values:
        seconds = seconds * 60.0 + value
    return seconds


def _read_csv(path: Path, columns: Sequence[str]) -> list[dict[str, str]]:
    try:
        with path.open(newline="", encoding="utf-8") as fh:
            reader = csv.DictReader(fh)
            missing = [c for c in columns if c not in (reader.fieldnames or ())]
            if missing:
                raise DatasetError(f"{path} lacks the column(s) {', '.join(missing)}")
            return list(reader)
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise DatasetError(f"cannot read {path}: {exc}") from None


def _numbers(rows: list[dict[str, str]], columns: Sequence[str]
             ) -> list[tuple[float, ...] | None]:
    """The ``columns`` of each row as floats (NaN and inf kept), or None for a row where one
    of them is missing or not a number."""
    table: list[tuple[float, ...] | None] = []
    for row in rows:
        try:
            table.append(tuple(float(row[c]) for c in columns))
        except (KeyError, TypeError, ValueError):
            table.append(None)
    return table


def _aligned_notes(notes_path: Path, alignment_path: Path, start: float
                   ) -> tuple[list[Note], CleanReport]:
    """The score's notes at the alignment's times (+ ``start``, the movement's start in its
    recording's audio), cleaned -> (notes, report).

    A row of either file that holds no number where one belongs (or a pitch or velocity that is
    not finite) loses its note, counted as unreadable; bad times (zero length, NaN, overlaps,
    duplicates) are the cleaner's to repair or drop. Raises DatasetError when the two files
    differ in row count or no note is left.
    """
    score = _numbers(_read_csv(notes_path, ("onset", "offset", "pitch", "velocity")),
                     ("pitch", "velocity"))
    times = _numbers(_read_csv(alignment_path, ("start", "end")), ("start", "end"))
    if len(score) != len(times):
        raise DatasetError(f"{notes_path} has {len(score)} notes but {alignment_path} aligns "
                           f"{len(times)}")
    notes, unreadable = [], 0
    for tone, span in zip(score, times):
        if tone is None or span is None or not all(math.isfinite(v) for v in tone):
            unreadable += 1
            continue
        (pitch, velocity), (t0, t1) = tone, span
        notes.append(Note(onset=float(start + t0), offset=float(start + t1),
                          pitch=int(round(pitch)), velocity=int(round(velocity))))
    notes, report = clean_notes(notes, unreadable=unreadable)
    if not notes:
        raise DatasetError(f"{alignment_path} holds no playable note ({report.summary()})")
    return notes, report


def load_bach_violin(root: str | os.PathLike = DEFAULT_BACH_VIOLIN) -> list[BachRecording]:
    """The recordings of ``root`` that have notes, an alignment and their audio, sorted by name.

    Recordings without a notes or alignment file, or whose audio file is absent (some
    collections must be downloaded separately), are left out. Each recording's notes are
    cleaned (estimated alignments hold zero-length notes, duplicate and overlapping rows): see
    its ``clean_report``. Raises DatasetError for a missing
    root or ``info.csv``, a malformed file, or no usable recording at all.
    """
    root = Path(root)
    if not root.is_dir():
        raise DatasetError(f"no Bach Violin Dataset at {root}")
    info = root / "info.csv"
    if not info.is_file():
        raise DatasetError(f"{root} has no info.csv: not the Bach Violin Dataset")
    recordings = []
    for row in _read_csv(info, INFO_COLUMNS):
        name, collection = row["filename"], row["collection"]
        files = bach_row_files(root, row)
        if _missing(files) is not None:
            continue
        notes_path, alignment_path, audio_path = files
        start = parse_clock(row["start"])
        end = parse_clock(row["end"]) if row.get("end") else math.inf
        work = row.get("work") or ""
        mov = row.get("mov") or ""
        notes, report = _aligned_notes(notes_path, alignment_path,
                                       start - movement_offset(start))
        recordings.append(BachRecording(
            name=name, collection=collection, audio_path=audio_path, notes=notes,
            piece=f"{work.lower()}_mov{mov}" if work and mov else name,
            violinist=row.get("violinist_name") or row.get("violinist") or collection,
            work=work, movement=row.get("movement") or "", start=start, end=end,
            clean_report=report, tuning_semitones=info_tuning_semitones(row)))
    if not recordings:
        raise DatasetError(f"no recording in {root} has notes, an alignment and audio")
    return sorted(recordings, key=lambda r: r.name)


INFO_COLUMNS = ("filename", "collection", "source_filename", "start")
"""The info.csv columns every loader of the Bach Violin Dataset reads."""
NO_SCORE_FILES = "no notes or alignment file"
NO_AUDIO_FILE = "no audio file"
"""Why :func:`bach_left_out` leaves an info.csv row out (the full dataset's
``shunske-sato`` and ``young-talents`` collections must be downloaded separately, so their
audio is often absent)."""


def bach_row_files(root: Path, row: Mapping[str, str]) -> tuple[Path, Path, Path]:
    """An info.csv row's notes, alignment and audio files under ``root``: the dataset's
    layout, in one place for every reader of it."""
    name, collection = row["filename"], row["collection"]
    return (root / "notes" / collection / f"{name}.csv",
            root / "alignments" / collection / f"{name}.csv",
            root / "audio" / collection / row["source_filename"])


def _missing(files: tuple[Path, Path, Path]) -> str | None:
    """Why :func:`load_bach_violin` leaves out the row of these files (:func:`bach_row_files`):
    :data:`NO_SCORE_FILES`, :data:`NO_AUDIO_FILE`, or None."""
    notes_path, alignment_path, audio_path = files
    if not (notes_path.is_file() and alignment_path.is_file()):
        return NO_SCORE_FILES
    return None if audio_path.is_file() else NO_AUDIO_FILE


def bach_left_out(root: str | os.PathLike = DEFAULT_BACH_VIOLIN) -> dict[str, str]:
    """The rows of ``root``'s info.csv that :func:`load_bach_violin` leaves out -> {name: why}."""
    root = Path(root)
    return {row["filename"]: why for row in _read_csv(root / "info.csv", INFO_COLUMNS)
            if (why := _missing(bach_row_files(root, row))) is not None}


def bach_clean_summary(recordings: Sequence[BachRecording],
                       left_out: Mapping[str, str] | None = None) -> str:
    """One line: the notes cleaner's counts summed over ``recordings``, e.g. ``"3 recordings:
    notes: 1633 kept; repaired 2 zero-length; dropped 3 duplicates"``, and, when ``left_out``
    (:func:`bach_left_out`) names any, how many info.csv rows were left out and why, e.g.
    ``"; left out 2 of info.csv's 5 rows (2 with no audio file)"``."""
    total = sum((rec.clean_report for rec in recordings), CleanReport())
    count = f"{len(recordings)} recording{'' if len(recordings) == 1 else 's'}"
    line = f"{count}: {total.summary()}"
    if left_out:
        reasons = [f"{n} with {why}" for why in (NO_SCORE_FILES, NO_AUDIO_FILE)
                   if (n := sum(1 for v in left_out.values() if v == why))]
        rows = len(recordings) + len(left_out)
        line += f"; left out {len(left_out)} of info.csv's {rows} rows ({', '.join(reasons)})"
    return line


# -------------------------------------------------------------------- Kao & Su's pickles


@dataclass(frozen=True)
class KaoSuSequences:
    """Variable-length pairs: ``features[i]`` (T_i, 28), ``keypoints[i]`` (T_i, 15, 3), float32.

    Values are as stored by Kao & Su (both z-scored; see :meth:`KaoSuTest.denormalize`).
    """

    features: tuple[np.ndarray, ...]
    keypoints: tuple[np.ndarray, ...]

    def __len__(self) -> int:
        return len(self.features)

    @property
    def lengths(self) -> np.ndarray:
        """(N,) frames per sequence."""
        return np.array([len(f) for f in self.features], dtype=np.int64)


@dataclass(frozen=True)
class KaoSuTrain:
    """``train.pkl``: the training and validation sequences."""

    train: KaoSuSequences
    val: KaoSuSequences


@dataclass(frozen=True)
class KaoSuTake:
    """One violinist playing one test piece: ``features`` (T, 28), ``keypoints`` (T, 15, 3)
    (z-scored, as stored), ``sample_frame`` (T,) the frame indices in the recording at 30 fps."""

    piece: str
    violinist: str
    features: np.ndarray
    keypoints: np.ndarray
    sample_frame: np.ndarray


@dataclass(frozen=True)
class KaoSuTest:
    """``test.pkl``: the keypoint statistics, (15, 3) each, and the takes sorted by
    (piece, violinist)."""

    keypoints_mean: np.ndarray
    keypoints_std: np.ndarray
    takes: tuple[KaoSuTake, ...]

    def denormalize(self, keypoints: np.ndarray) -> np.ndarray:
        """Z-scored (T, 15, 3) -> Kao & Su's world coordinates (T, 15, 3): ``k * std + mean``."""
        keypoints = np.asarray(keypoints, dtype=np.float32)
        return (keypoints * self.keypoints_std + self.keypoints_mean).astype(np.float32)

    def take(self, piece: str, violinist: str) -> KaoSuTake:
        """The take of ``violinist`` playing ``piece``; DatasetError when there is none."""
        for take in self.takes:
            if take.piece == piece and take.violinist == violinist:
                return take
        raise DatasetError(f"no test take of {violinist!r} playing {piece!r}")


def _load_pickle(path: str | os.PathLike) -> dict:
    path = Path(path)
    if not path.is_file():
        raise DatasetError(f"no pickle file at {path}")
    try:
        with path.open("rb") as fh:
            data = pickle.load(fh)  # noqa: S301 - trusted files only, see the callers' docstrings
    except Exception as exc:  # UnpicklingError, EOFError, ImportError, ...: all mean "not ours"
        raise DatasetError(f"cannot read pickle {path}: {type(exc).__name__}: {exc}") from None
    if not isinstance(data, dict):
        raise DatasetError(f"{path} holds a {type(data).__name__}, not a dict")
    return data


def _key(mapping: Any, key: str, where: str) -> Any:
    if not isinstance(mapping, Mapping):
        raise DatasetError(f"{where} is a {type(mapping).__name__}, not a dict")
    if key not in mapping:
        raise DatasetError(f"{where} lacks the key {key!r}")
    return mapping[key]


def _array(value: Any, where: str, dtype: type = np.float32) -> np.ndarray:
    try:
        array = np.asarray(value, dtype=dtype)
    except (TypeError, ValueError) as exc:
        raise DatasetError(f"{where} is not a numeric array ({exc})") from None
    if not np.all(np.isfinite(array)):
        raise DatasetError(f"{where} holds NaN or inf")
    return array


def _sequences(split: Any, where: str) -> KaoSuSequences:
    aud = _array(_key(split, "aud", where), f"{where}['aud']")
    keypoints = _array(_key(split, "keypoints", where), f"{where}['keypoints']")
    seq_len = _array(_key(split, "seq_len", where), f"{where}['seq_len']", np.float64)
    if aud.ndim != 3 or aud.shape[2] != FEATURE_DIM:
        raise DatasetError(f"{where}['aud'] must be (N, T, {FEATURE_DIM}), got {aud.shape}")
    if keypoints.ndim != 3 or keypoints.shape[2] != KEYPOINT_DIM:
        raise DatasetError(f"{where}['keypoints'] must be (N, T, {KEYPOINT_DIM}), "
                           f"got {keypoints.shape}")
    if keypoints.shape[:2] != aud.shape[:2]:
        raise DatasetError(f"{where}: 'aud' {aud.shape[:2]} and 'keypoints' "
                           f"{keypoints.shape[:2]} differ in (N, T)")
    seq_len = seq_len.reshape(-1)
    if seq_len.shape != (aud.shape[0],) or np.any(seq_len != np.round(seq_len)) \
            or np.any(seq_len < 1) or np.any(seq_len > aud.shape[1]):
        raise DatasetError(f"{where}['seq_len'] must hold N = {aud.shape[0]} whole lengths in "
                           f"1..{aud.shape[1]}")
    lengths = seq_len.astype(np.int64)
    return KaoSuSequences(
        features=tuple(np.ascontiguousarray(aud[i, :n]) for i, n in enumerate(lengths)),
        keypoints=tuple(np.ascontiguousarray(keypoints[i, :n]).reshape(n, NUM_JOINTS, 3)
                        for i, n in enumerate(lengths)))


def load_kao_su_train(path: str | os.PathLike) -> KaoSuTrain:
    """Read Kao & Su's ``train.pkl``: ``{'train'|'val': {'aud': (N,T,28), 'keypoints': (N,T,45),
    'seq_len': (N,)}}`` -> sequences cut to ``seq_len``, keypoints as (T, 15, 3).

    Loading a pickle runs code stored in it: load only files you trust (Kao & Su's release).
    Raises DatasetError for a missing or corrupt file, or missing keys or wrong shapes.
    """
    data = _load_pickle(path)
    return KaoSuTrain(train=_sequences(_key(data, "train", str(path)), f"{path}['train']"),
                      val=_sequences(_key(data, "val", str(path)), f"{path}['val']"))


def _squeeze_leading(array: np.ndarray, ndim: int, where: str) -> np.ndarray:
    """Drop leading size-1 axes (Kao & Su store one take as a batch of one)."""
    while array.ndim > ndim and array.shape[0] == 1:
        array = array[0]
    if array.ndim != ndim:
        raise DatasetError(f"{where} has shape {array.shape}")
    return array


def _statistic(data: dict, key: str, path: str) -> np.ndarray:
    value = _array(_key(data, key, path), f"{path}[{key!r}]")
    if value.size != KEYPOINT_DIM:
        raise DatasetError(f"{path}[{key!r}] must hold {KEYPOINT_DIM} values, got {value.shape}")
    return value.reshape(NUM_JOINTS, 3)


def load_kao_su_test(path: str | os.PathLike) -> KaoSuTest:
    """Read Kao & Su's ``test.pkl``: ``{'keypoints_mean', 'keypoints_std', 'Data': {piece:
    {violinist: {'aud': (1,T,28), 'keypoints': (1,T,45), 'sample_frame': (T,)}}}}`` (the batch
    axis of one may be absent) -> takes with keypoints as (T, 15, 3).

    Loading a pickle runs code stored in it: load only files you trust (Kao & Su's release).
    Raises DatasetError for a missing or corrupt file, or missing keys or wrong shapes.
    """
    data = _load_pickle(path)
    where = str(path)
    mean = _statistic(data, "keypoints_mean", where)
    std = _statistic(data, "keypoints_std", where)
    pieces = _key(data, "Data", where)
    if not isinstance(pieces, Mapping) or not pieces:
        raise DatasetError(f"{where}['Data'] must be a non-empty dict of pieces")
    takes = []
    for piece, players in pieces.items():
        if not isinstance(players, Mapping) or not players:
            raise DatasetError(f"{where}['Data'][{piece!r}] must be a non-empty dict of violinists")
        for violinist, take in players.items():
            at = f"{where}['Data'][{piece!r}][{violinist!r}]"
            aud = _squeeze_leading(_array(_key(take, "aud", at), f"{at}['aud']"), 2, f"{at}['aud']")
            keypoints = _squeeze_leading(_array(_key(take, "keypoints", at), f"{at}['keypoints']"),
                                         2, f"{at}['keypoints']")
            frames = _squeeze_leading(_array(_key(take, "sample_frame", at),
                                             f"{at}['sample_frame']", np.float64),
                                      1, f"{at}['sample_frame']")
            if aud.shape[1] != FEATURE_DIM or keypoints.shape[1] != KEYPOINT_DIM:
                raise DatasetError(f"{at}: 'aud' must be (T, {FEATURE_DIM}) and 'keypoints' "
                                   f"(T, {KEYPOINT_DIM}), got {aud.shape} and {keypoints.shape}")
            if not len(aud) == len(keypoints) == len(frames):
                raise DatasetError(f"{at}: 'aud', 'keypoints' and 'sample_frame' differ in length "
                                   f"({len(aud)}, {len(keypoints)}, {len(frames)})")
            takes.append(KaoSuTake(
                piece=str(piece), violinist=str(violinist), features=np.ascontiguousarray(aud),
                keypoints=np.ascontiguousarray(keypoints).reshape(len(keypoints), NUM_JOINTS, 3),
                sample_frame=frames.astype(np.int64)))
    takes.sort(key=lambda t: (t.piece, t.violinist))
    return KaoSuTest(keypoints_mean=mean, keypoints_std=std, takes=tuple(takes))
