"""Audio decoding and the 28-D A2B features at exactly 30 fps (Kao & Su recipe).

Mono, 44.1 kHz, ``n_fft=4096``, ``hop=1470`` (44100 / 1470 = 30 frames/s), 13 MFCCs + log RMS
energy = 14 values, plus their deltas = 28. Feature frame ``t`` describes the audio around
``t / 30`` s and is aligned with skeleton frame ``t``.

Frame count: ``num_frames(n_samples) = n_samples // HOP`` — one frame per whole 1/30 s of audio
(3 minutes -> 5,400 frames). Audio shorter than one hop is an error.

The values follow Kao & Su's extraction: columns 0-12 are ``librosa.feature.mfcc(y, sr=44100,
n_fft=4096, hop_length=1470, n_mfcc=13)``, column 13 is the log of
``librosa.feature.rms(y, frame_length=4096, hop_length=1470)`` (plain, unwindowed frames), and
columns 14-27 are ``librosa.feature.delta`` of those 14 (width 9), all on frames centred at
``t * HOP`` with zero padding at the ends. The spectrum is computed in float32 chunks of
``_CHUNK_FRAMES`` frames, so memory stays bounded on long recordings and chunking changes no
value (the 80 dB floor of the log-mel spectrum is taken against the whole signal's peak).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

from violinist.models.errors import AudioError
from violinist.models.music import HOP, SAMPLE_RATE

N_FFT = 4_096
N_MFCC = 13
N_MELS = 128
FEATURE_DIM = 2 * (N_MFCC + 1)
"""28: 13 MFCC + log RMS, and their deltas."""
SILENCE_PEAK = 1e-4
"""A signal whose absolute peak (about its mean) stays below this is 'all silence'."""
DC_OFFSET_LIMIT = 1e-3
"""A signal whose mean exceeds this (1/1000 of full scale) has a DC offset, a recorder's
fault rather than sound: it is taken off before the features (recordings in tune sit well
below; below this limit the samples are used exactly as decoded). A signal that is nothing
but an offset is silence."""
_CHUNK_FRAMES = 256
"""Frames per spectrum chunk (about 8.5 s; 4 MiB of frames): bounds memory on long recordings
and keeps the working set in cache."""
_DECODE_BLOCK = 1 << 18
"""Samples per decoded block when streaming from soundfile."""

_LOG_FLOOR = 1e-8
"""Added to the RMS before the log: a silent frame gives log(1e-8) = -18.4, never -inf."""


def num_frames(n_samples: int) -> int:
    """Feature (and skeleton) frames for ``n_samples`` of 44.1 kHz audio: ``n_samples // HOP``."""
    return int(n_samples) // HOP


def load_audio(path: str | os.PathLike, *, sample_rate: int = SAMPLE_RATE) -> np.ndarray:
    """Decode any file soundfile or librosa reads -> mono float32 at ``sample_rate`` Hz, (n,).

    Decoding streams block by block (mono mix and resampling per block), so memory stays
    proportional to the output. Raises AudioError (one line, saying what the file looks like)
    for a missing, unreadable or empty file, and for samples that are NaN or infinite. The
    decoders' own messages are kept off the terminal (violinist.models.quiet) unless the user asks.
    """
    from violinist.models.quiet import quiet_stderr

    path = _existing_file(path)
    with quiet_stderr():
        try:
            audio = _decode_soundfile(path, sample_rate)
        except AudioError:
            raise
        except Exception:  # noqa: BLE001  (not soundfile's: the other decoder says)
            audio = None
        if audio is None:
            audio = _decode_other(path, sample_rate)
    if audio.size == 0:
        raise AudioError(f"{path} holds no audio samples ({describe_file(path)})")
    if not np.all(np.isfinite(audio)):
        raise AudioError(f"{path} holds NaN or inf samples: not a playable recording")
    return audio


PROBE_SECONDS = 0.5
"""Seconds :func:`probe_audio` decodes of a file whose header soundfile cannot read."""


def probe_audio(path: str | os.PathLike) -> None:
    """Raise AudioError (one line, as :func:`load_audio` words it) unless ``path`` opens as
    audio holding samples: soundfile reads its header, or the first :data:`PROBE_SECONDS` decode.
    Cheap beside decoding the whole file (a folder of recordings is checked before any is
    decoded); a file that opens but is damaged further on still fails in :func:`load_audio`."""
    import soundfile as sf

    from violinist.models.quiet import quiet_stderr

    path = _existing_file(path)
    with quiet_stderr():
        try:
            if sf.info(str(path)).frames > 0:
                return
        except Exception:  # noqa: BLE001  (not soundfile's: the other decoder says)
            pass
        head = _decode_other(path, SAMPLE_RATE, duration=PROBE_SECONDS)
    if head.size == 0:
        raise AudioError(f"{path} holds no audio samples ({describe_file(path)})")


def _existing_file(path: str | os.PathLike) -> Path:
    """``path`` as a Path; AudioError when it is missing, a folder or empty."""
    path = Path(path)
    if not path.exists():
        raise AudioError(f"no such audio file: {path}")
    if path.is_dir():
        raise AudioError(f"{path} is a folder, not an audio file")
    if path.stat().st_size == 0:
        raise AudioError(f"{path} is empty")
    return path


_MAGIC: tuple[tuple[int, bytes, str, bool], ...] = (
    (0, b"RIFF", "a RIFF (WAV) file", True), (0, b"fLaC", "a FLAC file", True),
    (0, b"OggS", "an Ogg file", True), (0, b"ID3", "an MP3 file", True),
    (0, b"\xff\xfb", "an MP3 file", True), (0, b"\xff\xf3", "an MP3 file", True),
    (0, b"\xff\xf2", "an MP3 file", True), (0, b"FORM", "an AIFF file", True),
    (4, b"ftyp", "an MP4/M4A file", True), (0, b"\x1aE\xdf\xa3", "a Matroska/WebM file", True),
    (0, b"MThd", "a MIDI file", False), (0, b"PK\x03\x04", "a zip archive", False),
    (0, b"\x89PNG", "a PNG image", False), (0, b"%PDF", "a PDF document", False),
    (0, b"\xff\xd8\xff", "a JPEG image", False), (0, b"\x1f\x8b", "a gzip archive", False),
)
"""(offset, magic bytes, what a file starting so is, whether it can hold audio), for one-line
error messages."""
TEXT_FILE = "a text file"


def describe_file(path: str | os.PathLike) -> str:
    """What a file looks like from its size and first bytes, for an error message: e.g.
    ``"a text file of 42 bytes"``, ``"empty"``, ``"a FLAC file of 12 kB"``, ``"300 bytes of
    unrecognised data"``."""
    return _identify(Path(path))[0]


def _identify(path: Path) -> tuple[str, bool]:
    """(description, whether a decoder could still read it)."""
    try:
        size = path.stat().st_size
        with path.open("rb") as fh:
            head = fh.read(4096)
    except OSError as exc:
        return f"unreadable: {exc.strerror or exc}", False
    if size == 0:
        return "empty", False
    amount = _amount(size)
    for offset, magic, kind, audio in _MAGIC:
        if head[offset:offset + len(magic)] == magic:
            return f"{kind} of {amount}", audio
    try:
        text = head.decode("utf-8")
    except UnicodeDecodeError as exc:  # a multi-byte character cut at 4096 bytes is still text
        text = head[:exc.start].decode("utf-8") if exc.start > len(head) - 4 else None
    if text is not None and all(c.isprintable() or c in "\t\r\n\f" for c in text):
        return f"{TEXT_FILE} of {amount}", False
    return f"{amount} of unrecognised data", True


def _amount(size: int) -> str:
    if size < 10_000:
        return f"{size} byte{'s' if size != 1 else ''}"
    if size < 10_000_000:
        return f"{size / 1e3:.0f} kB"
    return f"{size / 1e6:.0f} MB"


def _decode_soundfile(path: Path, sample_rate: int) -> np.ndarray:
    import soundfile as sf
    import soxr

    with sf.SoundFile(path) as fh:
        native = fh.samplerate
        stream = None if native == sample_rate else soxr.ResampleStream(
            native, sample_rate, 1, dtype="float32", quality="HQ")
        pieces: list[np.ndarray] = []
        while True:
            block = fh.read(_DECODE_BLOCK, dtype="float32", always_2d=True)
            last = len(block) < _DECODE_BLOCK
            mono = block.mean(axis=1, dtype=np.float32) if len(block) else np.zeros(0, np.float32)
            if stream is not None:
                mono = stream.resample_chunk(mono, last=last)
            pieces.append(np.ascontiguousarray(mono, dtype=np.float32))
            if last:
                break
    return np.concatenate(pieces) if pieces else np.zeros(0, np.float32)


def _decode_other(path: Path, sample_rate: int, duration: float | None = None) -> np.ndarray:
    """A file soundfile cannot read, decoded by librosa (its first ``duration`` s; None: all),
    or AudioError saying what the file looks like (at once for text, an image, an archive: no
    decoder will read it)."""
    import warnings

    import librosa

    description, may_be_audio = _identify(path)
    if not may_be_audio:
        raise AudioError(f"{path} is not a readable audio file: it is {description}")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            audio, _ = librosa.load(path, sr=sample_rate, mono=True, duration=duration)
    except Exception:
        raise AudioError(f"{path} is not a readable audio file: it is {description}") from None
    return audio.astype(np.float32, copy=False)


def check_signal(audio: np.ndarray) -> np.ndarray:
    """Validate a mono 44.1 kHz signal for feature extraction; return it as float32.

    Refused (AudioError): not mono, shorter than one frame, NaN or infinite samples, silence
    (a constant level, a DC offset alone, is silence). A DC offset beyond DC_OFFSET_LIMIT is
    removed. Clipping is kept: a recording clipped at full scale, even throughout, still
    carries its pitches and bow strokes, so it is played.
    """
    audio = np.asarray(audio, dtype=np.float32)
    if audio.ndim != 1:
        raise AudioError(f"audio must be mono (n,), got shape {audio.shape}")
    if audio.size < HOP:
        raise AudioError(
            f"audio is {audio.size / SAMPLE_RATE * 1000:.1f} ms long, shorter than one frame "
            f"({HOP / SAMPLE_RATE * 1000:.1f} ms)")
    # max/min propagate NaN and inf: two passes, no temporary the size of the signal.
    highest, lowest = float(audio.max()), float(audio.min())
    if not (np.isfinite(highest) and np.isfinite(lowest)):
        raise AudioError("audio contains NaN or inf samples: not a playable recording")
    offset = float(audio.mean(dtype=np.float64))
    if max(highest - offset, offset - lowest) < SILENCE_PEAK:
        if abs(offset) > DC_OFFSET_LIMIT:
            raise AudioError(f"audio is a constant level (a DC offset of {offset:+.3g}) and "
                             "no sound: all silence, nothing to play")
        raise AudioError("audio is all silence: nothing to play")
    if abs(offset) > DC_OFFSET_LIMIT:
        audio = audio - np.float32(offset)
    return audio


@lru_cache(maxsize=1)
def _mel_filters() -> "scipy.sparse.csr_array":  # noqa: F821 - imported lazily
    """librosa's Slaney mel filter bank as a sparse (N_MELS, N_FFT // 2 + 1) float32 matrix.

    Each triangular filter spans a few bins (under 2 % of the matrix is non-zero), so the
    sparse product is several times cheaper than a dense BLAS matmul and, being
    single-threaded, does not stall when the CPU cores are shared.
    """
    import librosa
    import scipy.sparse

    mel = librosa.filters.mel(sr=SAMPLE_RATE, n_fft=N_FFT, n_mels=N_MELS, dtype=np.float32)
    return scipy.sparse.csr_array(mel)


@lru_cache(maxsize=1)
def _hann_window() -> np.ndarray:
    """Periodic Hann window of N_FFT samples (librosa's default): (N_FFT,) float32."""
    window = np.hanning(N_FFT + 1)[:-1].astype(np.float32)
    window.setflags(write=False)
    return window


def _mel_power_and_rms(audio: np.ndarray, n_out: int) -> tuple[np.ndarray, np.ndarray]:
    """Mel power (n_out, N_MELS) and RMS (n_out,) of ``audio``, float32, chunk by chunk.

    Frame ``t`` is centred on sample ``t * HOP``; each chunk is cut with N_FFT/2 samples of
    context either side (zeros past the signal's ends, as librosa's ``center=True`` pads), so
    chunking changes no value. Per chunk, memory is one (_CHUNK_FRAMES, N_FFT) frame buffer
    and its spectrum; the outputs grow with the number of frames only.
    """
    import scipy.fft

    half = N_FFT // 2
    window = _hann_window()
    mel_filters = _mel_filters()
    mel = np.empty((n_out, N_MELS), dtype=np.float32)
    rms = np.empty(n_out, dtype=np.float32)
    frames_buf = np.empty((min(_CHUNK_FRAMES, n_out), N_FFT), dtype=np.float32)
    for start in range(0, n_out, _CHUNK_FRAMES):
        stop = min(start + _CHUNK_FRAMES, n_out)
        lo, hi = start * HOP - half, (stop - 1) * HOP + half
        if lo >= 0 and hi <= audio.size:
            seg = audio[lo:hi]  # a view: no copy away from the ends
        else:
            seg = np.pad(audio[max(lo, 0):min(hi, audio.size)],
                         (max(0, -lo), max(0, hi - audio.size)))
        frames = np.lib.stride_tricks.sliding_window_view(seg, N_FFT)[::HOP][: stop - start]
        # RMS of the raw (unwindowed) frame, as librosa.feature.rms(y=...) computes it.
        rms[start:stop] = np.sqrt(np.einsum("ij,ij->i", frames, frames) / N_FFT)
        windowed = frames_buf[: stop - start]
        np.multiply(frames, window, out=windowed)
        spec = scipy.fft.rfft(windowed, axis=1, overwrite_x=True)  # complex64 (t, bins)
        power = np.square(spec.real)
        power += np.square(spec.imag)
        mel[start:stop] = (mel_filters @ power.T).T
    return mel, rms


def _base_features(audio: np.ndarray, n_out: int) -> np.ndarray:
    """13 MFCC + log RMS for ``n_out`` frames: -> (n_out, 14) float32.

    The MFCCs are librosa's (``power_to_db`` with ``top_db=80`` against the whole signal's
    peak, then an orthonormal DCT-II), so columns 0-12 equal ``librosa.feature.mfcc``'s frames.
    """
    import librosa
    import scipy.fft

    mel, rms = _mel_power_and_rms(audio, n_out)
    log_mel = librosa.power_to_db(mel)  # global top_db clip: independent of chunking
    out = np.empty((n_out, N_MFCC + 1), dtype=np.float32)
    out[:, :N_MFCC] = scipy.fft.dct(log_mel, type=2, norm="ortho", axis=1)[:, :N_MFCC]
    out[:, N_MFCC] = np.log(rms + _LOG_FLOOR)
    return out


def compute_features(audio: np.ndarray) -> np.ndarray:
    """Mono 44.1 kHz signal (n,) -> features (n // HOP, 28) float32, all finite.

    Columns 0-12 MFCC, 13 log RMS, 14-27 their deltas (librosa.feature.delta, width 9; a
    shorter odd width for fewer than 9 frames, zeros below 3). Raises AudioError for audio that
    is not mono, shorter than one frame, silent, or not finite.
    """
    import librosa

    audio = check_signal(audio)
    n_out = num_frames(audio.size)
    base = _base_features(audio, n_out)
    width = 9 if n_out >= 9 else (n_out if n_out % 2 == 1 else n_out - 1)
    if width >= 3:
        delta = librosa.feature.delta(base.T, width=width, mode="interp").T
    else:
        delta = np.zeros_like(base)
    feats = np.concatenate([base, delta.astype(np.float32)], axis=1)
    if not np.all(np.isfinite(feats)):  # pragma: no cover - guarded by check_signal
        raise AudioError("features are not finite")
    return feats


def features_from_file(path: str | os.PathLike) -> np.ndarray:
    """Decode ``path`` and return its (T, 28) features."""
    return compute_features(load_audio(path))


@dataclass(frozen=True)
class FeatureStats:
    """Z-score statistics of the 28 features, stored in checkpoints: ``mean``, ``std`` (28,)."""

    mean: np.ndarray
    std: np.ndarray

    @classmethod
    def fit(cls, features: np.ndarray | list[np.ndarray], eps: float = 1e-5) -> "FeatureStats":
        """Fit on one (T, 28) array or a list of them (concatenated)."""
        if isinstance(features, (list, tuple)):
            features = np.concatenate(features, axis=0)
        features = np.asarray(features, dtype=np.float64)
        if features.ndim != 2 or features.shape[1] != FEATURE_DIM or len(features) == 0:
            raise AudioError(f"features must be (T, {FEATURE_DIM}), got {features.shape}")
        return cls(mean=features.mean(0).astype(np.float32),
                   std=np.maximum(features.std(0), eps).astype(np.float32))

    def apply(self, features: np.ndarray) -> np.ndarray:
        """(T, 28) -> z-scored (T, 28) float32."""
        return ((np.asarray(features, dtype=np.float32) - self.mean) / self.std).astype(np.float32)

    def to_dict(self) -> dict[str, list[float]]:
        return {"mean": self.mean.tolist(), "std": self.std.tolist()}

    @classmethod
    def from_dict(cls, data: dict) -> "FeatureStats":
        return cls(mean=np.asarray(data["mean"], np.float32),
                   std=np.asarray(data["std"], np.float32))
