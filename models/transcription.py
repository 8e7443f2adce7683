"""Transcription: violin audio -> notes, with basic-pitch's pretrained model (ONNX) and violin
post-processing.

The model is basic-pitch 0.4.0's ``nmp.onnx`` (Bittner et al., ICASSP 2022), run with
onnxruntime. The ``basic-pitch`` package is installed without its dependencies only for that
file; nothing of it is imported. The model reads 2-s windows of 22,050 Hz audio,
``(batch, 43844, 1)`` float32, and gives per window 172 frames (hop 256 samples, frame ``i`` at
``i * 256 / 22050`` s from the window's start) of note posteriors ``(172, 88)``, onset
posteriors ``(172, 88)`` (MIDI 21-108) and a pitch contour ``(172, 264)`` (3 bins a semitone).

Steps, each a public function:

1. :func:`posteriors`: resample to 22,050 Hz, cut overlapping windows, run the model a few
   windows at a time (memory stays bounded on long recordings), keep each window's middle
   :data:`HOP_FRAMES` frames (the :data:`EDGE_FRAMES` at each edge see too little context) and
   join them into whole-recording posteriors, frame ``t`` at ``t / FRAME_RATE`` s.
2. :func:`decode_notes`: onset peaks + frame activations -> :class:`NoteEvent` list.
3. :func:`postprocess`: the violin's rules (range, string-playable chords, length, fragments,
   spurious short notes) with a count of what each rule changed.
4. :func:`transcribe`: all three -> :class:`Transcription` (``notes``: :class:`Note` list).

Thresholds and rule parameters live in the frozen :class:`TranscriptionConfig`.
"""

from __future__ import annotations

import importlib.util
from collections.abc import Sequence
from dataclasses import dataclass, fields, replace
from functools import lru_cache
from pathlib import Path

import numpy as np

from violinist.models.errors import AudioError, CheckpointError
from violinist.models.music import (OPEN_PITCHES, SAMPLE_RATE, SEMITONES_ON_STRING,
                                    VIOLIN_HIGHEST, VIOLIN_LOWEST)
from violinist.models.notes import Note, fold_into_violin_range

BASIC_PITCH_REQUIREMENT = "basic-pitch==0.4.0"
MODEL_RELATIVE_PATH = Path("saved_models") / "icassp_2022" / "nmp.onnx"
"""The model file inside the installed ``basic_pitch`` package."""
MODEL_SAMPLE_RATE = 22_050
"""Hz: the model's input rate."""
MODEL_HOP = 256
"""Samples between model frames."""
FRAME_RATE = MODEL_SAMPLE_RATE / MODEL_HOP
"""Model frames a second (86.13)."""
WINDOW_SAMPLES = 43_844
"""Samples of one model window (2 s less one hop)."""
WINDOW_FRAMES = 172
"""Frames the model gives for one window."""
EDGE_FRAMES = 15
"""Frames trimmed at each edge of a window; the windows overlap by twice this."""
HOP_FRAMES = WINDOW_FRAMES - 2 * EDGE_FRAMES
"""142 frames kept from each window: consecutive windows start this many frames apart."""
HOP_SAMPLES = HOP_FRAMES * MODEL_HOP
"""Samples between window starts (a whole number of frames, so the kept frames tile exactly)."""
LOWEST_MODEL_PITCH = 21
"""MIDI pitch of the model's first note bin (A0)."""
MODEL_PITCHES = 88
CONTOUR_BINS_PER_SEMITONE = 3
BATCH_WINDOWS = 16
"""Windows per model call: about 2.8 MB of input, 26 s of audio."""
DIP_FRAMES = 4
"""Model frames before an onset over which :attr:`NoteEvent.dip` is measured (46 ms)."""
MAX_STOP_INTERVAL = 16
"""Semitones: the widest interval two notes on adjacent strings can sound (a tenth: the hand
stays in one position)."""
ROLL_SNAP_S = 0.12
"""Default of :attr:`TranscriptionConfig.roll_snap_s` in seconds: the best of the plan-rule grid
on all three shared recordings (a longer reach joins a fast run's crossing notes)."""
ROLL_OVERLAP_S = 0.05
"""Seconds the notes of a rolled chord must still sound after a higher note enters for it to
join them (:func:`roll_chords`): a broken chord's strings ring on under the bow, a run's notes
end as the next starts (the note posteriors' offsets are good to about 2 frames, 23 ms)."""

# The model's output names (checked by shape and content: the 264-bin one is the contour, the
# peaky one the onsets).
_NOTE_OUTPUT = "StatefulPartitionedCall:1"
_ONSET_OUTPUT = "StatefulPartitionedCall:2"
_CONTOUR_OUTPUT = "StatefulPartitionedCall:0"


@dataclass(frozen=True)
class TranscriptionConfig:
    """Decoding thresholds and violin rules. Times in seconds, posteriors in [0, 1].

    The shipped defaults of the tuned fields (onset and frame thresholds, ``frame_notes``,
    ``min_note_s``, ``merge_gap_s``, ``reattack_threshold``) are the best of
    :data:`violinist.models.transcription_tuning.GRID` on all three shared recordings of the
    Bach Violin Dataset (``python -m violinist.models.transcription_tuning``, with the plan
    rules below off); those of the plan rules (``chord_snap_s``, ``roll_snap_s``,
    ``legato_gap_s``, ``reattack_dip``, ``restrike_hold_s``) the best of
    :data:`violinist.notes_sources.PLAN_GRID` on top of them, on
    all three, by what the bowing plan makes of the notes; ``min_amplitude`` is set from noise.
    """

    onset_threshold: float = 0.5
    """An onset posterior peak at least this high starts a note ..."""
    low_onset_threshold: float | None = None
    """... or, when set, this high for pitches below D4 (only the G string plays them: the
    model's onsets are weaker there)."""
    frame_threshold: float = 0.4
    """A note lasts while its note posterior stays at least this high ..."""
    gap_frames: int = 3
    """... allowing this many frames below it in a row."""
    frame_notes: bool = True
    """Also make notes from frame activations that no onset peak started (soft, slurred
    attacks): a run of frames over ``frame_note_threshold`` at least ``min_note_s`` long."""
    frame_note_threshold: float = 0.6
    out_of_range: str = "fold"
    """``"fold"``: a pitch outside G3-G7 moves by octaves into the range; ``"drop"``: removed."""
    min_note_s: float = 0.09
    """Notes shorter than this are dropped."""
    min_amplitude: float = 0.4
    """Notes whose mean note posterior stays below this are dropped (the noise gate: white
    noise of any level decodes to notes of 0.1-0.36)."""
    merge_gap_s: float = 0.08
    """Two notes of one pitch at most this far apart are one note ..."""
    reattack_threshold: float = 1.0
    """... unless the second starts with an onset posterior peak at least this high (a bow
    change or a re-articulation; 1 never holds: fragments are merged whatever their attack)."""
    reattack_dip: float = 0.5
    """... or its pitch's note posterior dips to at most this just before it (the sound broke
    off: a repeated note, not a fragment; 0 never holds)."""
    spurious_max_s: float = 0.12
    """A note shorter than this, lying between two notes of one other pitch, is removed."""
    chord_tolerance_s: float = 0.05
    """Notes starting this close together form a chord (double stop); a later note that cannot
    be played beside the notes still sounding ends them instead."""
    onset_shift_s: float = 0.0
    """Added to every onset and offset (the model's latency)."""
    chord_snap_s: float = 0.08
    """Notes starting within this of the first onset of a group start together, at that onset
    (a double stop's lower note is often heard a little late; the bowing plan sounds notes
    together only when their onsets nearly coincide). 0: off."""
    roll_snap_s: float = ROLL_SNAP_S
    """A rolled chord (a note entering within this of a group's first onset, above all of the
    group's notes while they all still sound, playable with them) starts with its group, so
    the bowing plan plays the chord on its strings together (:func:`roll_chords`). 0: off."""
    legato_gap_s: float = 1.0
    """A note ending at most this long before the next onset is held up to it (a violin legato
    rarely stops; the posterior often fades early). 0: off."""
    restrike_hold_s: float = 0.3
    """A note still sounding at least this long after a higher note starts is struck again with
    it (:func:`restrike_held`): a lower voice heard through a moving upper one is bowed with it
    as a double stop from the upper note's onset, as the score's re-struck lower notes are (the
    model seldom hears a repeated lower note's new onset under the upper one). 0: off."""

    def __post_init__(self) -> None:
        for name in ("onset_threshold", "frame_threshold", "frame_note_threshold",
                     "reattack_threshold", "min_amplitude", "low_onset_threshold",
                     "reattack_dip"):
            value = getattr(self, name)
            if value is None and name == "low_onset_threshold":
                continue
            if not 0.0 <= value <= 1.0:
                raise AudioError(f"transcription {name} must lie in [0, 1], got {value}")
        for name in ("min_note_s", "merge_gap_s", "spurious_max_s", "chord_tolerance_s",
                     "chord_snap_s", "roll_snap_s", "legato_gap_s", "restrike_hold_s"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value >= 0):
                raise AudioError(f"transcription {name} must be a number >= 0, got {value}")
        if int(self.gap_frames) != self.gap_frames or self.gap_frames < 0:
            raise AudioError(f"transcription gap_frames must be an integer >= 0, "
                             f"got {self.gap_frames}")
        if self.out_of_range not in ("fold", "drop"):
            raise AudioError(f"transcription out_of_range must be 'fold' or 'drop', "
                             f"got {self.out_of_range!r}")
        if not np.isfinite(self.onset_shift_s):
            raise AudioError("transcription onset_shift_s must be finite")

    def to_dict(self) -> dict[str, object]:
        return {f.name: getattr(self, f.name) for f in fields(self)}


@dataclass(frozen=True)
class Posteriors:
    """The model's output for a whole recording, frame ``t`` at ``t / FRAME_RATE`` s.

    ``note`` and ``onset``: (T, 88) float32, pitch bin ``k`` = MIDI ``21 + k``; ``contour``:
    (T, 264) float32 (bin ``j`` = MIDI ``21 + j / 3``) or None when not kept.
    """

    note: np.ndarray
    onset: np.ndarray
    contour: np.ndarray | None = None

    @property
    def frames(self) -> int:
        return int(self.note.shape[0])

    @property
    def seconds(self) -> float:
        return self.frames / FRAME_RATE

    def transposed(self, semitones: int) -> "Posteriors":
        """The posteriors heard ``semitones`` higher (every pitch bin moved up, the bins left
        empty at the edge 0; the contour dropped): a recording on a violin tuned
        :func:`~violinist.models.music.tuning_semitones` low read at the pitches fingered."""
        k = int(semitones)
        if k == 0:
            return self

        def shift(a: np.ndarray) -> np.ndarray:
            out = np.zeros_like(a)
            if k > 0:
                out[:, k:] = a[:, :-k]
            else:
                out[:, :k] = a[:, -k:]
            return out

        return Posteriors(note=shift(self.note), onset=shift(self.onset))


@dataclass(frozen=True)
class NoteEvent:
    """A decoded note before it becomes a :class:`Note`: ``onset``/``offset`` in s, MIDI
    ``pitch``, ``amplitude`` (mean note posterior over the note, 0-1), ``attack`` (the onset
    posterior's peak that started it; 0 for a note found from its frames alone) and ``dip``
    (the lowest note posterior of its pitch over the :data:`DIP_FRAMES` frames before its
    onset and the first after it: low where the sound of the pitch broke off for a
    re-attack; 1 when not measured)."""

    onset: float
    offset: float
    pitch: int
    amplitude: float
    attack: float
    dip: float = 1.0

    @property
    def duration(self) -> float:
        return self.offset - self.onset


@dataclass(frozen=True)
class PostprocessCounts:
    """How many notes each violin rule changed."""

    folded: int = 0
    """Moved by octaves into the violin's range."""
    dropped: int = 0
    """Removed: outside the range (``out_of_range="drop"``) or not playable with the notes
    sounding beside it (more than four, or not on adjacent strings)."""
    merged: int = 0
    """Fragments (and overlapping duplicates) joined to the note of the same pitch before them."""
    removed: int = 0
    """Spurious short notes between two notes of one other pitch."""
    too_short: int = 0
    """Shorter than ``min_note_s``."""
    weak: int = 0
    """Mean note posterior below ``min_amplitude``."""
    truncated: int = 0
    """Ended early where a later note could not be played beside them."""
    snapped: int = 0
    """Onsets moved to the first onset of their chord (``chord_snap_s``)."""
    rolled: int = 0
    """Onsets of a rolled chord's upper notes moved to its first onset (``roll_snap_s``)."""
    extended: int = 0
    """Offsets held up to the next onset (``legato_gap_s``)."""
    restruck: int = 0
    """Held lower notes struck again with a higher note's onset (``restrike_hold_s``)."""

    def summary(self) -> str:
        """One line: ``"3 folded, 0 dropped, 12 merged, 4 removed, 9 too short, 1 weak, ..."``."""
        return ", ".join(f"{getattr(self, f.name)} {f.name.replace('_', ' ')}"
                         for f in fields(self))


@dataclass(frozen=True)
class Transcription:
    """``notes`` sorted by (onset, pitch), in seconds of the input's clock; ``counts`` of what
    post-processing changed; ``decoded``: how many notes the decoder found before it."""

    notes: list[Note]
    counts: PostprocessCounts
    decoded: int
    seconds: float


# ------------------------------------------------------------------------------ the model


def model_path() -> Path:
    """The installed ``nmp.onnx``; raises CheckpointError saying how to install it."""
    spec = importlib.util.find_spec("basic_pitch")
    locations = list(spec.submodule_search_locations or []) if spec is not None else []
    for location in locations:
        path = Path(location) / MODEL_RELATIVE_PATH
        if path.is_file():
            return path
    raise CheckpointError("the transcription model (basic-pitch's nmp.onnx) is not installed: "
                          f"run `pip install --no-deps {BASIC_PITCH_REQUIREMENT}` (or `make venv`)")


@lru_cache(maxsize=4)
def model_session(threads: int = 0):
    """An onnxruntime session of the model on the CPU (``threads`` 0: onnxruntime's default)."""
    import onnxruntime as ort

    path = model_path()
    options = ort.SessionOptions()
    options.intra_op_num_threads = int(threads)
    options.inter_op_num_threads = 1
    options.log_severity_level = 3
    try:
        return ort.InferenceSession(str(path), options, providers=["CPUExecutionProvider"])
    except Exception as exc:  # onnxruntime raises its own exception types
        raise CheckpointError(f"cannot load the transcription model {path}: "
                              f"{str(exc).splitlines()[0] if str(exc) else type(exc).__name__}"
                              ) from None


def run_model(session, batch: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(k, 43844, 1) float32 windows -> note (k, 172, 88), onset (k, 172, 88), contour
    (k, 172, 264)."""
    name = session.get_inputs()[0].name
    note, onset, contour = session.run([_NOTE_OUTPUT, _ONSET_OUTPUT, _CONTOUR_OUTPUT],
                                       {name: batch})
    return note, onset, contour


def model_input(audio: np.ndarray, sample_rate: int = SAMPLE_RATE) -> np.ndarray:
    """Mono audio (n,) at ``sample_rate`` -> (m,) float32 at 22,050 Hz (soxr's high quality,
    what ``librosa.resample(res_type="soxr_hq")`` calls, without librosa's first-call imports
    of about 2 s). Raises AudioError for audio that is not a finite 1-D signal."""
    audio = np.asarray(audio)
    if audio.ndim != 1:
        raise AudioError(f"transcription needs mono audio (n,), got shape {audio.shape}")
    if not np.issubdtype(audio.dtype, np.floating):
        raise AudioError(f"transcription needs float samples, got {audio.dtype}")
    if int(sample_rate) != sample_rate or sample_rate <= 0:
        raise AudioError(f"sample rate must be a positive integer, got {sample_rate}")
    if audio.size and not np.all(np.isfinite(audio)):
        raise AudioError("audio holds NaN or inf samples")
    audio = audio.astype(np.float32, copy=False)
    if int(sample_rate) == MODEL_SAMPLE_RATE or audio.size == 0:
        return np.ascontiguousarray(audio)
    import soxr

    return soxr.resample(audio, int(sample_rate), MODEL_SAMPLE_RATE,
                         quality="HQ").astype(np.float32, copy=False)


def num_model_frames(n_samples: int) -> int:
    """Frames for ``n_samples`` of 22,050 Hz audio: one every hop, the first at 0."""
    return int(n_samples) // MODEL_HOP + 1 if n_samples > 0 else 0


def num_windows(n_samples: int) -> int:
    """Windows that cover ``n_samples`` of 22,050 Hz audio."""
    return -(-num_model_frames(n_samples) // HOP_FRAMES)


def model_windows(signal: np.ndarray, first: int, count: int) -> np.ndarray:
    """Windows ``first`` .. ``first + count - 1`` of a 22,050 Hz ``signal`` -> (count, 43844, 1).

    Window ``k`` starts ``EDGE_FRAMES`` frames before frame ``k * HOP_FRAMES``; samples before
    the signal's start or after its end are zeros.
    """
    batch = np.zeros((count, WINDOW_SAMPLES, 1), dtype=np.float32)
    for i in range(count):
        start = (first + i) * HOP_SAMPLES - EDGE_FRAMES * MODEL_HOP
        lo, hi = max(start, 0), min(start + WINDOW_SAMPLES, signal.size)
        if hi > lo:
            batch[i, lo - start:hi - start, 0] = signal[lo:hi]
    return batch


def posteriors(audio: np.ndarray, sample_rate: int = SAMPLE_RATE, *,
               batch_windows: int = BATCH_WINDOWS, keep_contour: bool = True,
               progress: bool = False, threads: int = 0) -> Posteriors:
    """Mono audio (n,) at ``sample_rate`` Hz -> the model's :class:`Posteriors` for all of it.

    The model runs ``batch_windows`` windows at a time; the result does not depend on it.
    Raises AudioError for bad audio, CheckpointError when the model is not installed.
    """
    if int(batch_windows) != batch_windows or batch_windows < 1:
        raise AudioError(f"batch_windows must be an integer >= 1, got {batch_windows}")
    signal = model_input(audio, sample_rate)
    session = model_session(threads)
    frames = num_model_frames(signal.size)
    windows = num_windows(signal.size)
    note = np.zeros((windows * HOP_FRAMES, MODEL_PITCHES), dtype=np.float32)
    onset = np.zeros_like(note)
    contour = (np.zeros((windows * HOP_FRAMES, MODEL_PITCHES * CONTOUR_BINS_PER_SEMITONE),
                        dtype=np.float32) if keep_contour else None)
    from tqdm import tqdm

    with tqdm(total=windows, desc="transcribe", unit="window", disable=not progress,
              leave=False) as bar:
        for first in range(0, windows, int(batch_windows)):
            count = min(int(batch_windows), windows - first)
            outputs = run_model(session, model_windows(signal, first, count))
            rows = slice(first * HOP_FRAMES, (first + count) * HOP_FRAMES)
            kept = slice(EDGE_FRAMES, EDGE_FRAMES + HOP_FRAMES)
            note[rows] = outputs[0][:, kept].reshape(-1, MODEL_PITCHES)
            onset[rows] = outputs[1][:, kept].reshape(-1, MODEL_PITCHES)
            if contour is not None:
                contour[rows] = outputs[2][:, kept].reshape(-1, contour.shape[1])
            bar.update(count)
    return Posteriors(note=note[:frames], onset=onset[:frames],
                      contour=None if contour is None else contour[:frames])


# ---------------------------------------------------------------------------- decoding


def onset_peaks(onset: np.ndarray, threshold: float) -> np.ndarray:
    """(T, P) onset posteriors -> bool (T, P): local maxima in time at least ``threshold``
    (a plateau counts once, at its first frame)."""
    padded = np.pad(onset, ((1, 1), (0, 0)))
    centre = padded[1:-1]
    return (centre >= threshold) & (centre > padded[:-2]) & (centre >= padded[2:])


def decode_notes(post: Posteriors, config: TranscriptionConfig = TranscriptionConfig()
                 ) -> list[NoteEvent]:
    """Posteriors -> note events sorted by (onset, pitch), times in s.

    Each onset peak (:func:`onset_peaks`) starts a note of its pitch that lasts while the note
    posterior stays at or above ``frame_threshold`` (up to ``gap_frames`` frames below it in a
    row), and at most until the next onset peak of that pitch. With ``frame_notes``, runs of
    frames over ``frame_note_threshold`` that no note covers become notes too.
    """
    note, onset = post.note, post.onset
    frames = note.shape[0]
    peaks = onset_peaks(onset, config.onset_threshold)
    if config.low_onset_threshold is not None:
        low = OPEN_PITCHES[1] - LOWEST_MODEL_PITCH
        peaks[:, :low] = onset_peaks(onset[:, :low], config.low_onset_threshold)
    active = note >= config.frame_threshold
    covered = np.zeros_like(active)
    shift = config.onset_shift_s
    events: list[NoteEvent] = []
    gap = int(config.gap_frames)
    for bin_ in range(note.shape[1]):
        starts = np.flatnonzero(peaks[:, bin_])
        if starts.size == 0:
            continue
        column = active[:, bin_]
        bounds = np.append(starts[1:], frames)
        for start, limit in zip(starts, bounds):
            last, below = start, 0
            for t in range(start + 1, limit):
                if column[t]:
                    last, below = t, 0
                else:
                    below += 1
                    if below > gap:
                        break
            stop = last + 1
            covered[start:stop, bin_] = True
            events.append(NoteEvent(onset=start / FRAME_RATE + shift,
                                    offset=stop / FRAME_RATE + shift,
                                    pitch=LOWEST_MODEL_PITCH + bin_,
                                    amplitude=float(note[start:stop, bin_].mean()),
                                    attack=float(onset[start, bin_]),
                                    dip=float(note[max(start - DIP_FRAMES, 0):start + 2,
                                                   bin_].min())))
    if config.frame_notes:
        min_frames = max(1, int(round(config.min_note_s * FRAME_RATE)))
        strong = (note >= config.frame_note_threshold) & ~covered
        for bin_ in np.flatnonzero(strong.any(axis=0)):
            for start, stop in _runs(strong[:, bin_]):
                if stop - start >= min_frames:
                    events.append(NoteEvent(onset=start / FRAME_RATE + shift,
                                            offset=stop / FRAME_RATE + shift,
                                            pitch=LOWEST_MODEL_PITCH + int(bin_),
                                            amplitude=float(note[start:stop, bin_].mean()),
                                            attack=0.0))
    return sorted(events, key=lambda e: (e.onset, e.pitch))


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """(start, stop) of each run of True in a 1-D bool array."""
    edges = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    return list(zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)))


# ------------------------------------------------------------------------ violin rules


def fold_into_range(events: Sequence[NoteEvent], mode: str = "fold"
                    ) -> tuple[list[NoteEvent], int, int]:
    """Pitches outside G3-G7 moved by octaves into it (``mode="fold"``,
    :func:`~violinist.models.notes.fold_into_violin_range`) or dropped (``"drop"``) ->
    (events, folded, dropped)."""
    kept, folded, dropped = [], 0, 0
    for e in events:
        if VIOLIN_LOWEST <= e.pitch <= VIOLIN_HIGHEST:
            kept.append(e)
        elif mode == "drop":
            dropped += 1
        else:
            kept.append(replace(e, pitch=fold_into_violin_range(e.pitch)))
            folded += 1
    return _sorted(kept), folded, dropped


def merge_fragments(events: Sequence[NoteEvent], max_gap_s: float, reattack_threshold: float,
                    reattack_dip: float = 0.0) -> tuple[list[NoteEvent], int]:
    """Join each note to the note of the same pitch before it when they overlap, or when the gap
    between them is at most ``max_gap_s`` and it starts with an attack below
    ``reattack_threshold`` and a dip above ``reattack_dip`` (a note found from its frames alone,
    attack 0, is always a fragment) -> (events, merged)."""
    by_pitch: dict[int, list[NoteEvent]] = {}
    for e in _sorted(events):
        by_pitch.setdefault(e.pitch, []).append(e)
    out, merged = [], 0
    for line in by_pitch.values():
        current = line[0]
        for e in line[1:]:
            overlaps = e.onset < current.offset
            reattacked = e.attack >= reattack_threshold or (e.attack > 0 and e.dip <= reattack_dip)
            fragment = e.onset - current.offset <= max_gap_s and not reattacked
            if overlaps or fragment:
                current = _join(current, e)
                merged += 1
            else:
                out.append(current)
                current = e
        out.append(current)
    return _sorted(out), merged


def _join(first: NoteEvent, second: NoteEvent) -> NoteEvent:
    """One note from ``first`` and a later ``second`` of the same pitch (amplitudes weighted by
    duration, the first's attack)."""
    w1, w2 = max(first.duration, 1e-9), max(second.duration, 1e-9)
    return replace(first, offset=max(first.offset, second.offset),
                   amplitude=(first.amplitude * w1 + second.amplitude * w2) / (w1 + w2))


def remove_spurious(events: Sequence[NoteEvent], max_s: float) -> tuple[list[NoteEvent], int]:
    """Remove notes shorter than ``max_s`` whose neighbours in onset order (the note starting
    just before and the one just after) share one pitch other than theirs, and which lie in the
    gap between those two (the next starts within ``max_s`` of the previous one's end)
    -> (events, removed)."""
    events = _sorted(events)
    keep = np.ones(len(events), dtype=bool)
    for i in range(1, len(events) - 1):
        prev, e, nxt = events[i - 1], events[i], events[i + 1]
        if (e.duration < max_s and prev.pitch == nxt.pitch != e.pitch
                and nxt.onset - prev.offset <= max_s):
            keep[i] = False
    return [e for e, k in zip(events, keep) if k], int((~keep).sum())


def drop_short(events: Sequence[NoteEvent], min_s: float) -> tuple[list[NoteEvent], int]:
    """Drop notes shorter than ``min_s`` -> (events, dropped)."""
    kept = [e for e in events if e.duration >= min_s]
    return kept, len(events) - len(kept)


def drop_weak(events: Sequence[NoteEvent], min_amplitude: float
              ) -> tuple[list[NoteEvent], int]:
    """Drop notes whose amplitude is below ``min_amplitude`` -> (events, dropped)."""
    kept = [e for e in events if e.amplitude >= min_amplitude]
    return kept, len(events) - len(kept)


def playable(pitches: Sequence[int], open_pitches: Sequence[int] = OPEN_PITCHES,
             reach: int = SEMITONES_ON_STRING) -> bool:
    """Whether ``pitches`` can sound together: at most one a string, on adjacent strings, each
    at or above its string's open pitch and at most ``reach`` semitones above it, neighbours
    at most :data:`MAX_STOP_INTERVAL` apart."""
    k = len(pitches)
    if k == 0:
        return True
    if k > len(open_pitches):
        return False
    ordered = sorted(pitches)
    if any(b - a > MAX_STOP_INTERVAL for a, b in zip(ordered, ordered[1:])):
        return False
    for first in range(len(open_pitches) - k + 1):
        strings = open_pitches[first:first + k]
        if all(o <= p <= o + reach for o, p in zip(strings, ordered)):
            return True
    return False


def limit_polyphony(events: Sequence[NoteEvent], chord_tolerance_s: float,
                    open_pitches: Sequence[int] = OPEN_PITCHES
                    ) -> tuple[list[NoteEvent], int, int]:
    """Make every set of notes sounding together playable (:func:`playable`) -> (events,
    dropped, truncated).

    Notes are taken in onset order. When a note cannot sound beside the kept notes still
    sounding, those that started more than ``chord_tolerance_s`` before it are ended at its
    onset; if it still cannot (a chord), the weakest (lowest amplitude) of the chord's notes are
    dropped until the rest can.
    """
    kept: list[NoteEvent | None] = []
    active: list[int] = []  # indices into kept of notes that may still sound (onsets ascend)
    dropped = truncated = 0
    for e in _sorted(events):
        active = [i for i in active if kept[i] is not None and kept[i].offset > e.onset]
        sounding = active
        if playable([kept[i].pitch for i in sounding] + [e.pitch], open_pitches):
            active.append(len(kept))
            kept.append(e)
            continue
        earlier = [i for i in sounding if e.onset - kept[i].onset > chord_tolerance_s]
        for i in earlier:
            kept[i] = replace(kept[i], offset=e.onset)
            truncated += 1
        chord = [i for i in sounding if i not in earlier]
        members: list[tuple[int | None, NoteEvent]] = [(i, kept[i]) for i in chord] + [(None, e)]
        while not playable([m.pitch for _, m in members], open_pitches):
            weakest = min(range(len(members)), key=lambda j: members[j][1].amplitude)
            index, _ = members.pop(weakest)
            if index is not None:
                kept[index] = None
            dropped += 1
        if any(index is None for index, _ in members):
            active.append(len(kept))
            kept.append(e)
    return _sorted([k for k in kept if k is not None and k.offset > k.onset]), dropped, truncated


def snap_chords(events: Sequence[NoteEvent], tolerance_s: float
                ) -> tuple[list[NoteEvent], int]:
    """Group notes in onset order, each group the notes starting within ``tolerance_s`` of its
    first onset, and start every note of a group at that onset (offsets kept) -> (events,
    moved). A note whose offset the snap would not leave after its onset keeps its onset."""
    events = _sorted(events)
    out: list[NoteEvent] = []
    moved = 0
    first = None
    for e in events:
        if first is None or e.onset - first > tolerance_s:
            first = e.onset
        if e.onset != first and e.offset > first:
            e = replace(e, onset=first)
            moved += 1
        out.append(e)
    return _sorted(out), moved


def roll_chords(events: Sequence[NoteEvent], max_s: float,
                overlap_s: float = ROLL_OVERLAP_S) -> tuple[list[NoteEvent], int]:
    """Start each rolled chord's notes together -> (events, moved).

    A violinist plays a chord of three or four notes broken, from the lowest strings up, and the
    model hears each pair of strings as it enters; a score (and a player's intent) has one
    chord. Taken in onset order, a note joins the current group when it starts at most
    ``max_s`` after the group's first onset, lies above every note of the group, every one of
    them still sounds ``overlap_s`` after its onset, and the group with it stays
    :func:`playable`; a group's notes all start at its first onset (offsets kept). A run of
    separate notes does not join: its notes end as the next begins.
    """
    out: list[NoteEvent] = []
    group: list[NoteEvent] = []
    moved = 0

    def close() -> None:
        nonlocal moved
        first = group[0].onset
        moved += sum(e.onset != first for e in group)
        out.extend(replace(e, onset=first) for e in group)

    for e in _sorted(events):
        if (group and e.onset - group[0].onset <= max_s
                and all(g.pitch < e.pitch and g.offset >= e.onset + overlap_s for g in group)
                and playable([g.pitch for g in group] + [e.pitch])):
            group.append(e)
            continue
        if group:
            close()
        group = [e]
    if group:
        close()
    return _sorted(out), moved


def extend_legato(events: Sequence[NoteEvent], max_gap_s: float
                  ) -> tuple[list[NoteEvent], int]:
    """Hold each note up to the next later onset (of any pitch) when it ends at most
    ``max_gap_s`` before it -> (events, extended). Notes ending after the next onset, and the
    last notes, are left as they are."""
    events = _sorted(events)
    onsets = np.array([e.onset for e in events])
    out, extended = [], 0
    for e in events:
        later = onsets[np.searchsorted(onsets, e.onset, side="right"):]
        if later.size and e.offset < later[0] and later[0] - e.offset <= max_gap_s:
            e = replace(e, offset=float(later[0]))
            extended += 1
        out.append(e)
    return out, extended


def restrike_held(events: Sequence[NoteEvent], hold_s: float, chord_tolerance_s: float
                  ) -> tuple[list[NoteEvent], int]:
    """Split each note at every onset of a higher note that starts more than
    ``chord_tolerance_s`` after it while it still sounds more than ``hold_s`` after that onset
    -> (events, restruck). The pieces are contiguous (what sounds when is unchanged; a piece
    keeps the note's amplitude, with no attack of its own), so the bowing plan, which sounds
    notes together only from a shared onset, plays the held note beside the upper one."""
    events = _sorted(events)
    top: dict[float, int] = {}
    for e in events:
        top[e.onset] = max(top.get(e.onset, e.pitch), e.pitch)
    onsets = np.array(sorted(top))
    highest = np.array([top[t] for t in onsets])
    out, restruck = [], 0
    for e in events:
        lo = np.searchsorted(onsets, e.onset + chord_tolerance_s, side="right")
        hi = np.searchsorted(onsets, e.offset - hold_s, side="left")
        cuts = [float(t) for t, p in zip(onsets[lo:hi], highest[lo:hi]) if p > e.pitch]
        for t in cuts:
            out.append(replace(e, offset=t))
            e = replace(e, onset=t, attack=0.0)
        restruck += len(cuts)
        out.append(e)
    return _sorted(out), restruck


def postprocess(events: Sequence[NoteEvent], config: TranscriptionConfig = TranscriptionConfig()
                ) -> tuple[list[NoteEvent], PostprocessCounts]:
    """The violin rules in order: range, fragments, spurious short notes, minimum length,
    noise gate, (when set) chord onsets snapped together, (when set) rolled chords started
    together, playable chords, (when set) legato gaps closed, (when set) held notes struck again
    with the upper voice -> (events, counts)."""
    events, folded, dropped_range = fold_into_range(events, config.out_of_range)
    events, merged = merge_fragments(events, config.merge_gap_s, config.reattack_threshold,
                                     config.reattack_dip)
    events, removed = remove_spurious(events, config.spurious_max_s)
    events, too_short = drop_short(events, config.min_note_s)
    events, weak = drop_weak(events, config.min_amplitude)
    snapped = rolled = extended = 0
    if config.chord_snap_s > 0:
        events, snapped = snap_chords(events, config.chord_snap_s)
    if config.roll_snap_s > 0:
        events, rolled = roll_chords(events, config.roll_snap_s)
    events, dropped_chord, truncated = limit_polyphony(events, config.chord_tolerance_s)
    if config.legato_gap_s > 0:
        events, extended = extend_legato(events, config.legato_gap_s)
    restruck = 0
    if config.restrike_hold_s > 0:
        events, restruck = restrike_held(events, config.restrike_hold_s, config.chord_tolerance_s)
    return events, PostprocessCounts(folded=folded, dropped=dropped_range + dropped_chord,
                                     merged=merged, removed=removed, too_short=too_short,
                                     weak=weak, truncated=truncated, snapped=snapped,
                                     rolled=rolled, extended=extended, restruck=restruck)


def velocity_from_amplitude(amplitude: float) -> int:
    """A note's mean note posterior (0-1) -> MIDI velocity 1-127 (linear)."""
    return int(np.clip(round(127.0 * float(amplitude)), 1, 127))


def to_notes(events: Sequence[NoteEvent]) -> list[Note]:
    """Note events -> :class:`Note` list sorted by (onset, pitch); times before 0 clip to 0."""
    notes = []
    for e in events:
        onset = max(e.onset, 0.0)
        if e.offset > onset:
            notes.append(Note(onset=float(onset), offset=float(e.offset), pitch=int(e.pitch),
                              velocity=velocity_from_amplitude(e.amplitude)))
    return sorted(notes, key=lambda n: (n.onset, n.pitch))


def notes_from_posteriors(post: Posteriors,
                          config: TranscriptionConfig = TranscriptionConfig()) -> Transcription:
    """Decode and post-process ``post`` -> :class:`Transcription`."""
    decoded = decode_notes(post, config)
    events, counts = postprocess(decoded, config)
    return Transcription(notes=to_notes(events), counts=counts, decoded=len(decoded),
                         seconds=post.seconds)


def transcribe(audio: np.ndarray, sample_rate: int = SAMPLE_RATE, *,
               config: TranscriptionConfig = TranscriptionConfig(), progress: bool = False,
               threads: int = 0, semitones: int = 0) -> Transcription:
    """Mono float audio (n,) at ``sample_rate`` Hz -> :class:`Transcription` (notes in s), the
    pitches heard raised by ``semitones`` (a low-tuned violin's fingered notes:
    :meth:`Posteriors.transposed`).

    Silence or noise gives no notes. Raises AudioError for bad audio, CheckpointError when the
    model is not installed.
    """
    post = posteriors(audio, sample_rate, keep_contour=False, progress=progress,
                      threads=threads)
    return notes_from_posteriors(post.transposed(semitones), config)


def _sorted(events: Sequence[NoteEvent]) -> list[NoteEvent]:
    return sorted(events, key=lambda e: (e.onset, e.pitch))
