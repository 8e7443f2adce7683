"""Score-informed alignment: a score's notes (score seconds) -> the same notes at the times a
recording plays them.

Features, both sides at :data:`FRAME_RATE` frames/s (frame ``t`` is time ``t / FRAME_RATE``):

- **audio**: a 12-bin chroma of the magnitude spectrum (Hann window of :data:`N_FFT` samples,
  librosa's chroma filter bank, no tuning estimate), L2-normalised, with a 13th "silence" bin
  that takes over below :data:`SILENCE_DB` under the loudest frame; and a spectral flux (the
  half-wave rectified rise of the log magnitude) scaled to [0, 1]. The spectrum is taken in
  chunks, so memory grows with the number of frames only.
- **score**: a chroma template (each note adds its first :data:`TEMPLATE_HARMONICS` harmonics'
  pitch classes, weights :data:`HARMONIC_DECAY` ** (h - 1), over the frames it sounds), the
  silence bin in rests, and onset impulses (1 at each note's first frame, smoothed). A
  ``score_renderer`` (e.g. the project's synthesizer) may replace the template: the rendering
  then goes through the audio features.

Cost of pairing score frame ``i`` with audio frame ``j``: ``1 - <chroma_i, chroma_j>`` plus
``onset_weight * |onset_i - onset_j|``. DTW (``librosa.sequence.dtw``) finds the cheapest
monotone path from start to end of both; the score is padded with :data:`PAD_S` of silence
either side, where the recording's silent ends go (music the score lacks costs, so a version
with fewer repeats cannot hide in part of the recording). When the
full cost matrix would exceed ``max_cells`` cells, the path is found at a coarse resolution
(frames averaged ``factor`` at a time, ``factor`` the smallest that fits) and refined at full
resolution in overlapping windows along it, each at most ``(window + 2 overlap) ** 2`` cells:
memory stays bounded whatever the length. Each note's onset and offset go through the path
(interpolated, the first audio frame reaching the score frame); each onset is then moved to
the strongest spectral-flux peak within ``refine_window_s`` (never past the neighbouring
notes), and offsets follow the refined onsets piecewise linearly.

Repeats: given several versions of the score (e.g.
:func:`violinist.models.scores.load_score_versions`, each repeated section taken or not), each is
aligned at the coarse resolution and the cheapest aligned in full. The cost reported
is the mean cell cost along the path; above ``mismatch_cost`` the score probably is not what the
recording plays (``mismatch``, with a one-line ``warning``).
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, replace
from functools import lru_cache
from pathlib import Path

import numpy as np

from violinist.models.errors import ScoreError
from violinist.models.features import SAMPLE_RATE, check_signal
from violinist.models.notes import Note, validate_notes

HOP = 882
"""Samples between alignment frames at 44.1 kHz."""
FRAME_RATE = SAMPLE_RATE / HOP
"""50 alignment frames per second (20 ms)."""
N_FFT = 4096
"""Samples per spectrum frame (93 ms: resolves the G string's semitones)."""
FLUX_MIN_HZ = 150.0
FLUX_MAX_HZ = 8000.0
"""The onset feature's mel bands span FLUX_MIN_HZ (below the open G) to this."""
FLUX_BANDS = 138
"""Mel bands of the onset feature."""
FLUX_LAG = 2
"""Frames back the onset feature compares each frame with (40 ms)."""
FLUX_COMPRESSION = 100.0
"""Log compression of the mel magnitude: log(1 + FLUX_COMPRESSION * magnitude)."""
SILENCE_DB = 45.0
"""Frames this far below the loudest one are silence."""
SILENCE_RAMP_DB = 10.0
"""The silence bin grows from 0 to 1 over this many dB below SILENCE_DB's level."""
TEMPLATE_HARMONICS = 6
"""Harmonics of a score note put in its chroma template."""
HARMONIC_DECAY = 0.6
"""Template weight of harmonic h is HARMONIC_DECAY ** (h - 1)."""
ONSET_SMOOTH_FRAMES = 1.0
"""Standard deviation (frames) of the Gaussian smoothing the score's onset impulses."""
PAD_S = 1.0
"""Silence added before and after the score for the recording's silent ends (s)."""
SELECT_FACTOR = 10
"""Coarse frames pool at least this many frames (5 per second): score versions (repeats) are
compared at this resolution, and only the cheapest aligned in full; long inputs take their
coarse path from it."""
MAX_TEMPO_SCALE = 4.0
"""The score's tempo is scaled to the recording's length by at most this factor either way."""
MIN_NOTE_S = 0.01
"""Aligned notes last at least this long, and events start at least this far apart (s)."""
FLUX_PEAK_PERCENTILE = 99.0
"""The spectral flux is divided by this percentile of itself, then clipped to [0, 1]."""
_CHUNK_FRAMES = 512
"""Spectrum frames computed at once (about 10 s)."""


@dataclass(frozen=True)
class AlignmentConfig:
    """How :func:`align_score` aligns. Times in seconds, costs per path cell."""

    onset_weight: float = 0.25
    """Weight of the onset mismatch beside the chroma distance (in [0, 1])."""
    refine_window_s: float = 0.0
    """Each onset moves to the strongest flux peak at most this far away (0: no refinement)."""
    refine_min_flux: float = 0.1
    """A flux peak below this (of [0, 1]) is not an onset."""
    onset_lag_s: float = 0.0
    """Subtracted from a refined onset: the flux peak's lag behind the true onset."""
    max_cells: int = 4_000_000
    """Largest DTW cost matrix (cells) ever built."""
    window: int = 400
    """Fine path points each refinement window keeps."""
    overlap: int = 100
    """Fine path points of context either side of a window (at least 3 coarse frames)."""
    mismatch_cost: float = 0.37
    """Mean path cost above which the score is flagged as not matching the recording (for the
    chroma template; a ``score_renderer`` gives lower costs)."""

    def __post_init__(self) -> None:
        checks = (
            (0.0 <= self.onset_weight <= 1.0, "onset_weight must be in [0, 1]"),
            (0.0 <= self.refine_window_s <= 0.5, "refine_window_s must be in [0, 0.5]"),
            (0.0 <= self.refine_min_flux <= 1.0, "refine_min_flux must be in [0, 1]"),
            (abs(self.onset_lag_s) <= 0.1, "onset_lag_s must be within +-0.1 s"),
            (self.max_cells >= 10_000, "max_cells must be >= 10000"),
            (self.window >= 10, "window must be >= 10"),
            (self.overlap >= 10, "overlap must be >= 10"),
            ((self.window + 2 * self.overlap) ** 2 <= self.max_cells,
             "(window + 2 overlap) ** 2 must not exceed max_cells"),
            (self.mismatch_cost > 0.0, "mismatch_cost must be > 0"),
        )
        for ok, message in checks:
            if not ok:
                raise ScoreError(f"AlignmentConfig: {message}")


@dataclass(frozen=True)
class AlignmentFeatures:
    """Per-frame features at :data:`FRAME_RATE`: ``chroma`` (T, 13) float32 unit vectors (12
    pitch classes from C, then silence), ``onset`` (T,) float32 in [0, 1]."""

    chroma: np.ndarray
    onset: np.ndarray

    @property
    def num_frames(self) -> int:
        return int(self.chroma.shape[0])

    def transposed(self, semitones: int) -> "AlignmentFeatures":
        """The features heard ``semitones`` higher (the 12 pitch classes rotated, silence and
        onsets kept): a low-tuned violin's recording read at the pitches its score writes."""
        if int(semitones) == 0:
            return self
        chroma = self.chroma.copy()
        chroma[:, :12] = np.roll(self.chroma[:, :12], int(semitones), axis=1)
        return AlignmentFeatures(chroma=chroma, onset=self.onset)


@dataclass(frozen=True)
class DTWPlan:
    """The resolution DTW runs at: ``factor`` frames averaged per coarse frame (1: full
    resolution only), and the largest cost matrix built (cells)."""

    factor: int
    largest_cells: int


@dataclass(frozen=True)
class ScoreAlignment:
    """The result of :func:`align_score`.

    ``notes``: the chosen score version's notes at their aligned times, in score order
    (velocity and slur kept). ``cost``: mean cell cost along the path; ``mismatch``: cost above
    the config's ``mismatch_cost``, with ``warning`` saying so (None otherwise). ``repeats``:
    the key of the chosen version (None when one note list was given); ``version_costs``: the
    coarse cost (:func:`coarse_alignment`) of every version tried (with one version: its
    cost). ``path``: (K, 2) int (score frame, audio frame) at
    :data:`FRAME_RATE`; ``plan``: the resolution used.
    """

    notes: tuple[Note, ...]
    cost: float
    mismatch: bool
    warning: str | None
    repeats: tuple[bool, ...] | None
    version_costs: Mapping[tuple[bool, ...] | None, float]
    path: np.ndarray
    plan: DTWPlan


# --------------------------------------------------------------------------------- features


@lru_cache(maxsize=1)
def _chroma_filters() -> np.ndarray:
    import librosa

    return librosa.filters.chroma(sr=SAMPLE_RATE, n_fft=N_FFT, tuning=0.0, base_c=True,
                                  dtype=np.float32)


@lru_cache(maxsize=1)
def _flux_filters() -> "scipy.sparse.csr_array":  # noqa: F821 - imported lazily
    """Mel bands (FLUX_BANDS, N_FFT // 2 + 1), sparse, between FLUX_MIN_HZ and FLUX_MAX_HZ."""
    import librosa
    import scipy.sparse

    return scipy.sparse.csr_array(librosa.filters.mel(
        sr=SAMPLE_RATE, n_fft=N_FFT, n_mels=FLUX_BANDS, fmin=FLUX_MIN_HZ, fmax=FLUX_MAX_HZ,
        dtype=np.float32))


def audio_features(audio: np.ndarray) -> AlignmentFeatures:
    """Mono 44.1 kHz audio (n,) -> :class:`AlignmentFeatures` with ``n // HOP + 1`` frames.

    Frame ``t`` is centred on sample ``t * HOP`` (zeros past the ends). The onset feature is a
    SuperFlux: the rise of the log mel spectrum over the frame :data:`FLUX_LAG` before, that
    one max-filtered over three bands (a vibrato's sideways glide is not an onset). Raises
    AudioError for audio that is not mono, shorter than one feature frame, silent or not
    finite.
    """
    import scipy.fft
    from scipy.ndimage import maximum_filter1d

    audio = check_signal(audio)
    n_out = audio.size // HOP + 1
    half = N_FFT // 2
    window = np.hanning(N_FFT + 1)[:-1].astype(np.float32)
    filters = _chroma_filters()
    bands = _flux_filters()
    chroma = np.empty((n_out, 13), dtype=np.float32)
    energy = np.empty(n_out, dtype=np.float32)
    flux = np.zeros(n_out, dtype=np.float32)
    previous = np.zeros((FLUX_LAG, FLUX_BANDS), dtype=np.float32)  # silence before the start
    for start in range(0, n_out, _CHUNK_FRAMES):
        stop = min(start + _CHUNK_FRAMES, n_out)
        lo, hi = start * HOP - half, (stop - 1) * HOP + half
        seg = np.pad(audio[max(lo, 0):min(hi, audio.size)],
                     (max(0, -lo), max(0, hi - audio.size)))
        frames = np.lib.stride_tricks.sliding_window_view(seg, N_FFT)[::HOP][: stop - start]
        magnitude = np.abs(scipy.fft.rfft(frames * window, axis=1))
        chroma[start:stop, :12] = magnitude @ filters.T
        energy[start:stop] = np.einsum("ij,ij->i", magnitude, magnitude)
        log_mel = np.log1p(FLUX_COMPRESSION * (bands @ magnitude.T).T).astype(np.float32)
        # widened[k] is frame start - FLUX_LAG + k, max-filtered over three bands
        widened = np.concatenate([previous, maximum_filter1d(log_mel, 3, axis=1)])
        flux[start:stop] = np.maximum(0.0, log_mel - widened[: stop - start]).sum(axis=1)
        previous = widened[-FLUX_LAG:]
    level_db = 10.0 * np.log10(energy + 1e-12)
    below = (level_db.max() - SILENCE_DB) - level_db
    silence = np.clip(below / SILENCE_RAMP_DB + 0.5, 0.0, 1.0)
    chroma[:, :12] /= np.linalg.norm(chroma[:, :12], axis=1, keepdims=True) + 1e-9
    chroma[:, :12] *= (1.0 - silence)[:, None]
    chroma[:, 12] = silence
    chroma /= np.linalg.norm(chroma, axis=1, keepdims=True) + 1e-9
    scale = float(np.percentile(flux, FLUX_PEAK_PERCENTILE)) or 1.0
    onset = np.clip(flux / scale, 0.0, 1.0).astype(np.float32)
    return AlignmentFeatures(chroma=chroma, onset=onset)


@lru_cache(maxsize=128)
def _template(pitch: int) -> np.ndarray:
    """(12,) chroma of one note with its harmonics."""
    vector = np.zeros(12, dtype=np.float32)
    for h in range(1, TEMPLATE_HARMONICS + 1):
        pc = int(round(pitch + 12.0 * math.log2(h))) % 12
        vector[pc] += HARMONIC_DECAY ** (h - 1)
    return vector


def score_features(notes: Sequence[Note]) -> AlignmentFeatures:
    """Notes in score seconds -> template :class:`AlignmentFeatures`, one frame past the last
    offset. A note sounds on frames ``t`` with ``onset <= t / FRAME_RATE < offset`` (at least
    its first frame)."""
    from scipy.ndimage import gaussian_filter1d

    n_out = int(math.ceil(max(n.offset for n in notes) * FRAME_RATE)) + 1
    chroma = np.zeros((n_out, 13), dtype=np.float32)
    impulses = np.zeros(n_out, dtype=np.float32)
    for note in notes:
        a = min(int(math.ceil(note.onset * FRAME_RATE - 1e-9)), n_out - 1)
        b = max(a + 1, int(math.ceil(note.offset * FRAME_RATE - 1e-9)))
        chroma[a:b, :12] += _template(note.pitch)
        impulses[a] = 1.0
    chroma[np.all(chroma[:, :12] == 0, axis=1), 12] = 1.0
    chroma /= np.linalg.norm(chroma, axis=1, keepdims=True)
    onset = gaussian_filter1d(impulses, ONSET_SMOOTH_FRAMES, mode="constant")
    onset = np.clip(onset / max(float(onset.max()), 1e-9), 0.0, 1.0).astype(np.float32)
    return AlignmentFeatures(chroma=chroma, onset=onset)


# -------------------------------------------------------------------------------------- DTW


def dtw_plan(score_frames: int, audio_frames: int, config: AlignmentConfig = AlignmentConfig()
             ) -> DTWPlan:
    """The resolution DTW runs at for these lengths (frames at FRAME_RATE, the score's with
    its silence padding): full when the matrix fits ``max_cells``, else coarse frames of at
    least :data:`SELECT_FACTOR` frames refined in windows."""
    cells = int(score_frames) * int(audio_frames)
    if cells <= config.max_cells:
        return DTWPlan(factor=1, largest_cells=cells)
    factor = max(SELECT_FACTOR, int(math.ceil(math.sqrt(cells / config.max_cells))))
    while math.ceil(score_frames / factor) * math.ceil(audio_frames / factor) > config.max_cells:
        factor += 1
    overlap = max(config.overlap, 3 * factor)
    coarse = math.ceil(score_frames / factor) * math.ceil(audio_frames / factor)
    return DTWPlan(factor=factor, largest_cells=max(coarse, (config.window + 2 * overlap) ** 2))


def _cost(score: AlignmentFeatures, audio: AlignmentFeatures, rows: slice, cols: slice,
          onset_weight: float) -> np.ndarray:
    """(rows, cols) float64 cost block."""
    cost = 1.0 - score.chroma[rows] @ audio.chroma[cols].T
    if onset_weight > 0:
        cost += onset_weight * np.abs(score.onset[rows, None] - audio.onset[None, cols])
    return cost.astype(np.float64)


def _pool(features: AlignmentFeatures, factor: int) -> AlignmentFeatures:
    """Average ``factor`` frames at a time (chroma renormalised, onset its maximum)."""
    n = int(math.ceil(features.num_frames / factor))
    pad = n * factor - features.num_frames
    chroma = np.pad(features.chroma, ((0, pad), (0, 0)), mode="edge")
    chroma = chroma.reshape(n, factor, 13).mean(axis=1)
    chroma /= np.linalg.norm(chroma, axis=1, keepdims=True) + 1e-9
    onset = np.pad(features.onset, (0, pad), mode="edge").reshape(n, factor).max(axis=1)
    return AlignmentFeatures(chroma=chroma.astype(np.float32), onset=onset.astype(np.float32))


def _dtw(cost: np.ndarray) -> np.ndarray:
    """(K, 2) path (row, column), ascending, from the first to the last cell of ``cost``."""
    import librosa

    _, path = librosa.sequence.dtw(C=cost)
    return np.ascontiguousarray(path[::-1])


def _pad_silence(score: AlignmentFeatures, frames: int) -> AlignmentFeatures:
    """``frames`` silent frames before and after the score."""
    silent = np.zeros((frames, 13), dtype=np.float32)
    silent[:, 12] = 1.0
    quiet = np.zeros(frames, dtype=np.float32)
    return AlignmentFeatures(chroma=np.concatenate([silent, score.chroma, silent]),
                             onset=np.concatenate([quiet, score.onset, quiet]))


def align_features(score: AlignmentFeatures, audio: AlignmentFeatures,
                   config: AlignmentConfig = AlignmentConfig(), *,
                   coarse: np.ndarray | None = None) -> tuple[np.ndarray, float, DTWPlan]:
    """DTW path (K, 2) int (score frame, audio frame), its mean cell cost, and the plan used.

    The score gets :data:`PAD_S` of silence before and after, so the recording's silence at
    either end has somewhere to go, while music the score lacks costs; the whole of both is on
    the path. The returned path is the part on the unpadded score, in its frames. ``coarse``
    reuses a :func:`coarse_alignment` path at the plan's factor.
    """
    pad = int(round(PAD_S * FRAME_RATE))
    padded = _pad_silence(score, pad)
    plan = dtw_plan(padded.num_frames, audio.num_frames, config)
    if plan.factor == 1:
        cost = _cost(padded, audio, slice(None), slice(None), config.onset_weight)
        path = _dtw(cost)
    else:
        if coarse is None:
            coarse, _ = coarse_alignment(score, audio, plan.factor, config)
        path = _refine_path(padded, audio, coarse * plan.factor, plan.factor, config)
    cost = _path_cost(padded, audio, path, config.onset_weight)
    inside = (path[:, 0] >= pad) & (path[:, 0] < pad + score.num_frames)
    return path[inside] - np.array([pad, 0]), cost, plan


def coarse_alignment(score: AlignmentFeatures, audio: AlignmentFeatures, factor: int,
                     config: AlignmentConfig = AlignmentConfig()) -> tuple[np.ndarray, float]:
    """DTW of the silence-padded score and the audio with frames pooled ``factor`` at a time:
    the coarse path (K, 2) in coarse frames of the padded score, and its mean cell cost (how
    well a score version fits, cheaply)."""
    padded = _pad_silence(score, int(round(PAD_S * FRAME_RATE)))
    coarse_score, coarse_audio = _pool(padded, factor), _pool(audio, factor)
    path = _dtw(_cost(coarse_score, coarse_audio, slice(None), slice(None),
                      config.onset_weight))
    return path, _path_cost(coarse_score, coarse_audio, path, config.onset_weight)


def _path_cost(score: AlignmentFeatures, audio: AlignmentFeatures, path: np.ndarray,
               onset_weight: float) -> float:
    """Mean cell cost along ``path`` (K, 2)."""
    rows, cols = path[:, 0], path[:, 1]
    cost = 1.0 - np.einsum("ij,ij->i", score.chroma[rows], audio.chroma[cols])
    cost += onset_weight * np.abs(score.onset[rows] - audio.onset[cols])
    return float(cost.mean())


def _refine_path(score: AlignmentFeatures, audio: AlignmentFeatures, anchors: np.ndarray,
                 factor: int, config: AlignmentConfig) -> np.ndarray:
    """Full-resolution path from a coarse one (``anchors``: coarse points scaled to fine
    frames), by DTW in overlapping windows along it; each window keeps the stretch between its
    anchors (by row + column), the stitched path is made monotone."""
    last = np.array([score.num_frames - 1, audio.num_frames - 1])
    anchors = np.minimum(anchors, last)
    step = max(1, config.window // factor)
    context = max(1, max(config.overlap, 3 * factor) // factor)
    keys = list(range(0, len(anchors), step))
    if keys[-1] != len(anchors) - 1:
        keys.append(len(anchors) - 1)
    end_point = np.minimum(anchors[-1] + factor - 1, last)
    pieces = []
    for w in range(len(keys) - 1):
        k0, k1 = keys[w], keys[w + 1]
        lo = anchors[max(0, k0 - context)]
        hi = end_point if k1 + context >= len(anchors) - 1 else anchors[k1 + context]
        rows, cols = slice(lo[0], hi[0] + 1), slice(lo[1], hi[1] + 1)
        local = _dtw(_cost(score, audio, rows, cols, config.onset_weight))
        local += lo
        progress = local.sum(axis=1)
        first = anchors[k0].sum() if w else -1
        stop = anchors[k1].sum() if w < len(keys) - 2 else np.inf
        pieces.append(local[(progress > first) & (progress <= stop)] if w else
                      local[progress <= stop])
    path = np.concatenate(pieces)
    path = np.maximum.accumulate(path, axis=0)
    keep = np.ones(len(path), dtype=bool)
    keep[1:] = np.any(np.diff(path, axis=0) != 0, axis=1)
    return path[keep]


# ------------------------------------------------------------------------------ note times


def _path_map(path: np.ndarray) -> Callable[[np.ndarray], np.ndarray]:
    """Score seconds (n,) -> audio seconds (n,): the first audio frame the path reaches each
    score frame, interpolated between frames."""
    rows, first = np.unique(path[:, 0], return_index=True)
    cols = path[first, 1].astype(np.float64)

    def to_audio(seconds: np.ndarray) -> np.ndarray:
        return np.interp(np.asarray(seconds) * FRAME_RATE, rows, cols) / FRAME_RATE

    return to_audio


def _refine_onsets(times: np.ndarray, flux: np.ndarray, config: AlignmentConfig) -> np.ndarray:
    """Event onsets (E,) ascending, audio s -> each moved to the strongest flux peak within the
    window (and within half the distance to its neighbours), sub-frame by a parabola."""
    if config.refine_window_s <= 0 or times.size == 0:
        return times
    gaps = np.diff(times)
    left = np.minimum(config.refine_window_s, np.concatenate([[np.inf], gaps / 2]))
    right = np.minimum(config.refine_window_s, np.concatenate([gaps / 2, [np.inf]]))
    is_peak = np.zeros(flux.size, dtype=bool)
    is_peak[1:-1] = (flux[1:-1] >= flux[:-2]) & (flux[1:-1] > flux[2:]) \
        & (flux[1:-1] >= config.refine_min_flux)
    refined = times.copy()
    for e, t in enumerate(times):
        a = max(1, int(math.ceil((t - left[e]) * FRAME_RATE)))
        b = min(flux.size - 1, int(math.floor((t + right[e]) * FRAME_RATE)) + 1)
        candidates = np.flatnonzero(is_peak[a:b]) + a
        if candidates.size == 0:
            continue
        k = int(candidates[np.argmax(flux[candidates])])
        y0, y1, y2 = flux[k - 1], flux[k], flux[k + 1]
        denominator = y0 - 2 * y1 + y2
        shift = 0.5 * (y0 - y2) / denominator if denominator < 0 else 0.0
        refined[e] = (k + float(np.clip(shift, -0.5, 0.5))) / FRAME_RATE - config.onset_lag_s
    return refined


def _place_notes(notes: Sequence[Note], path: np.ndarray, audio: AlignmentFeatures,
                 config: AlignmentConfig) -> tuple[Note, ...]:
    """The notes at their aligned times, in the given order."""
    to_audio = _path_map(path)
    event_score = np.unique(np.array([n.onset for n in notes]))
    event_audio = _refine_onsets(to_audio(event_score), audio.onset, config)
    for e in range(1, event_audio.size):  # keep the events' order and a minimal spacing
        event_audio[e] = max(event_audio[e], event_audio[e - 1] + MIN_NOTE_S)
    end_score = max(n.offset for n in notes)
    end_audio = max(float(to_audio(np.array([end_score]))[0]), event_audio[-1] + MIN_NOTE_S)
    knots_score = np.append(event_score, end_score) if end_score > event_score[-1] \
        else event_score
    knots_audio = np.append(event_audio, end_audio) if end_score > event_score[-1] \
        else event_audio
    onsets = np.interp([n.onset for n in notes], knots_score, knots_audio)
    offsets = np.interp([n.offset for n in notes], knots_score, knots_audio)
    offsets = np.maximum(offsets, onsets + MIN_NOTE_S)
    return tuple(replace(n, onset=max(0.0, float(a)), offset=float(b))
                 for n, a, b in zip(notes, onsets, offsets))


# ---------------------------------------------------------------------------------- public


def _to_sounding_length(notes: list[Note], audio: AlignmentFeatures) -> list[Note]:
    """The notes' times scaled so the score lasts as long as the recording sounds (within
    :data:`MAX_TEMPO_SCALE` either way): the path DTW looks for is then near the diagonal."""
    sounding = np.flatnonzero(audio.chroma[:, 12] < 0.5)
    if sounding.size < 2:
        return notes
    span = (sounding[-1] - sounding[0]) / FRAME_RATE
    scale = float(np.clip(span / max(n.offset for n in notes), 1.0 / MAX_TEMPO_SCALE,
                          MAX_TEMPO_SCALE))
    return [replace(n, onset=n.onset * scale, offset=n.offset * scale) for n in notes]


ScoreVersions = Mapping[tuple[bool, ...], Sequence[Note]]
"""Versions of one score (e.g. :func:`violinist.models.scores.load_score_versions`): repeat flags ->
notes."""


def align_score(audio: np.ndarray, score: Sequence[Note] | ScoreVersions,
                config: AlignmentConfig = AlignmentConfig(), *,
                score_renderer: Callable[[list[Note]], np.ndarray] | None = None,
                features: AlignmentFeatures | None = None, semitones: int = 0
                ) -> ScoreAlignment:
    """Align a score to a recording.

    ``audio``: mono float32 at 44.1 kHz (n,); ``score``: notes in score seconds, or several
    versions of them (repeats taken or not; the cheapest alignment wins). ``score_renderer``
    turns notes into 44.1 kHz audio whose features replace the chroma template;
    ``features`` reuses this recording's :func:`audio_features`; ``semitones`` is how far
    below the score the recording sounds (a low-tuned violin,
    :func:`~violinist.models.music.tuning_semitones`). Raises ScoreError for an empty score,
    AudioError for unusable audio.
    """
    versions: dict[tuple[bool, ...] | None, list[Note]]
    if isinstance(score, Mapping):
        if not score:
            raise ScoreError("no score version to align")
        versions = {tuple(k): validate_notes(list(v)) for k, v in score.items()}
    else:
        versions = {None: validate_notes(list(score))}
    audio_feats = (features if features is not None else audio_features(audio)
                   ).transposed(semitones)
    versions = {key: _to_sounding_length(notes, audio_feats) for key, notes in versions.items()}
    references = {}
    for key, notes in versions.items():
        if score_renderer is None:
            references[key] = score_features(notes)
        else:
            references[key] = audio_features(score_renderer(notes))
    coarse: np.ndarray | None = None
    if len(versions) > 1:
        pad = 2 * int(round(PAD_S * FRAME_RATE))
        factor = max(dtw_plan(max(r.num_frames for r in references.values()) + pad,
                              audio_feats.num_frames, config).factor, SELECT_FACTOR)
        trials = {key: coarse_alignment(reference, audio_feats, factor, config)
                  for key, reference in references.items()}
        costs = {key: trial[1] for key, trial in trials.items()}
        best = min(costs, key=costs.get)
        plan = dtw_plan(references[best].num_frames + pad, audio_feats.num_frames, config)
        coarse = trials[best][0] if plan.factor == factor else None
    else:
        best = next(iter(versions))
    notes = versions[best]
    path, cost, plan = align_features(references[best], audio_feats, config, coarse=coarse)
    if len(versions) == 1:
        costs = {best: cost}
    mismatch = cost > config.mismatch_cost
    warning = (f"the score does not seem to match the recording (alignment cost {cost:.3f} > "
               f"{config.mismatch_cost:.3f})") if mismatch else None
    return ScoreAlignment(notes=_place_notes(notes, path, audio_feats, config), cost=cost,
                          mismatch=mismatch, warning=warning, repeats=best,
                          version_costs=costs, path=path, plan=plan)


def align_score_file(audio: np.ndarray, path: str | os.PathLike,
                     config: AlignmentConfig = AlignmentConfig(), *, semitones: int = 0
                     ) -> ScoreAlignment:
    """Align the score in ``path`` to ``audio`` (mono 44.1 kHz, sounding ``semitones`` below
    it: :func:`align_score`): MusicXML with every repeat version tried
    (:func:`violinist.models.scores.load_score_versions`); any other notes file
    (:func:`violinist.models.notes_io.read_notes`: MIDI, CSV, JSON) with its notes as they are."""
    from violinist.models.notes_io import NOTES_SUFFIXES, read_notes
    from violinist.models.scores import SCORE_SUFFIXES, load_score_versions

    path = Path(path)
    if path.suffix.lower() in SCORE_SUFFIXES:
        return align_score(audio, load_score_versions(path), config, semitones=semitones)
    if path.suffix.lower() not in NOTES_SUFFIXES:
        raise ScoreError(f"{path} is not a score: expected one of "
                         f"{', '.join(SCORE_SUFFIXES + NOTES_SUFFIXES)}")
    notes, _ = read_notes(path)
    if not notes:
        raise ScoreError(f"{path} holds no notes to align")
    return align_score(audio, notes, config, semitones=semitones)
