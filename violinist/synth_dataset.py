"""Writing (audio, performer motion) pairs for ``violinist synth``, one pair at a time or as
resumable tasks.

A :class:`SynthJob` is one (piece, violinist) pair: its notes, its audio source (a recording
of the Bach Violin Dataset, or the project's synthesizer) and its performer style and seed;
``SynthJob.write`` makes the pair's audio and motion in a folder. :func:`run_synth_tasks` runs
the jobs as tasks on a :mod:`violinist.batch` executor (one Ray task per pair, or one after
another in this process), each into a staging folder whose files are moved into the dataset
folder when the pair is complete; a manifest keys each pair by a SHA-256 of its audio file's
bytes and everything else it is made from, so that running again recomputes only what
changed, and a pair that fails is recorded and the others go on. A task writes exactly the
files that ``SynthJob.write`` writes in the sequential command: the same seed gives the same
pairs either way.
"""

from __future__ import annotations

import hashlib
import json
import os
import time
from dataclasses import asdict, dataclass, field, is_dataclass
from pathlib import Path
from typing import Any

from violinist.models.errors import ViolinistError

ATTRIBUTION_FILE = "ATTRIBUTION.txt"
BACH_SOURCE = "bach-violin"
SYNTH_SOURCE = "synth"
SYNTH_KEY_VERSION = 1
"""Part of every pair's key: raise it when a change of the code changes the pairs written."""


class SynthJob:
    """One (piece, violinist) pair to write: its notes (seconds, after ``tempo`` and
    ``transpose``), audio source (``recording``, a Bach Violin Dataset recording, or None for
    the synthesizer), performer style and seed."""

    def __init__(self, name: str, piece: str, violinist: str, notes, style, seed: int,
                 recording=None, tempo: float = 1.0, transpose: int = 0) -> None:
        from violinist.models.augment import scale_notes, transpose_notes

        self.name, self.piece, self.violinist = name, piece, violinist
        self.notes = transpose_notes(scale_notes(notes, tempo), transpose, name)
        self.style, self.seed = style, seed
        self.recording, self.tempo, self.transpose = recording, tempo, transpose

    def file_names(self) -> list[str]:
        """The files ``write`` makes: the audio (``.flac`` of a recording, ``.wav``
        synthesized) and the motion (``.npz``)."""
        audio = f"{self.name}.flac" if self.recording is not None else f"{self.name}.wav"
        return [audio, f"{self.name}.npz"]

    def write(self, out: Path, max_seconds: float | None):
        """Make the audio and the motion, write both into ``out``; return the DatasetEntry."""
        from violinist.models.augment import cut_notes, pitch_shift, time_stretch
        from violinist.models.datasets import DatasetEntry
        from violinist.models.features import num_frames
        from violinist.models.music import SAMPLE_RATE
        from violinist.sim.performer import perform
        from violinist.sim.synth import synth_style_for, synthesize, write_wav

        notes = cut_notes(self.notes, max_seconds, self.name)
        audio_name, motion_name = self.file_names()
        if self.recording is not None:
            audio = self.recording.audio()
            end = self.recording.seconds / self.tempo
            end = end if max_seconds is None else min(end, max_seconds)
            if self.tempo != 1.0:
                audio = time_stretch(audio, self.tempo, end)
            if end < len(audio) / SAMPLE_RATE:
                audio = audio[:int(round(end * SAMPLE_RATE))]
            if self.transpose:
                audio = pitch_shift(audio, self.transpose)
            write_flac(out / audio_name, audio, SAMPLE_RATE)
            source = BACH_SOURCE
        else:
            audio = synthesize(notes, seed=self.seed, style=synth_style_for(self.style.playing))
            write_wav(out / audio_name, audio, SAMPLE_RATE)
            source = SYNTH_SOURCE
        frames = num_frames(len(audio))
        if frames < 1:
            raise ViolinistError(f"{self.name}: the audio is shorter than one frame")
        performance = perform(notes, self.style, seed=self.seed, num_frames=frames)
        performance.skeleton.save(out / motion_name)
        return DatasetEntry(name=self.name, piece=self.piece, violinist=self.violinist,
                            audio=audio_name, motion=motion_name,
                            seconds=len(audio) / SAMPLE_RATE, source=source)


def recording_style(recording, seed: int = 0, same_body: bool = False):
    """The PerformerStyle ``synth --bach-violin`` gives a recording's violinist (one per
    collection) for ``--seed seed``; with ``same_body`` on the shipped body (``--same-body``)."""
    import zlib
    from dataclasses import replace

    from violinist.sim.performer import random_style

    style = random_style(mix_seed(seed, zlib.crc32(recording.collection.encode("utf-8"))))
    return replace(style, body=None) if same_body else style


def recording_seed(recording, seed: int = 0) -> int:
    """The performer's seed ``synth --bach-violin --seed seed`` plays a recording with."""
    import zlib

    return mix_seed(seed, zlib.crc32(recording.name.encode("utf-8")))


def mix_seed(*values: int) -> int:
    """A non-negative 31-bit seed from several integers (stable across runs and machines)."""
    import numpy as np

    return int(np.random.SeedSequence([int(v) for v in values]).generate_state(1)[0] >> 1)


def write_flac(path: Path, audio, sample_rate: int) -> None:
    """Mono 16-bit FLAC, written to a temporary name and renamed when complete."""
    import numpy as np
    import soundfile as sf

    from violinist.models.io import atomic_path

    try:
        with atomic_path(path) as partial:
            sf.write(partial, np.clip(audio, -1.0, 1.0), sample_rate, subtype="PCM_16",
                     format="FLAC")
    except (OSError, RuntimeError) as exc:  # soundfile reports its errors as RuntimeError
        raise ViolinistError(f"cannot write {path}: {exc}") from None


def write_attribution(out: Path, recordings, max_seconds: float | None,
                      tempo: float = 1.0, transpose: int = 0) -> None:
    """``ATTRIBUTION.txt``: who played each recording and under which licence."""
    from violinist.models.augment import version_suffix
    from violinist.models.io import atomic_path

    lines = [
        "Audio derived from the Bach Violin Dataset (Dong, Zhou, Berg-Kirkpatrick, McAuley,",
        '"Deep Performer: Score-to-Audio Music Performance Synthesis", ICASSP 2022).',
        "Licence of the recordings: Creative Commons Attribution 3.0 (CC BY 3.0),",
        "https://creativecommons.org/licenses/by/3.0/",
        "",
        "Changes: decoded to mono 44.1 kHz and re-encoded as 16-bit FLAC"
        + (f", time-stretched to {tempo:g} times the tempo (pitch kept)" if tempo != 1.0 else "")
        + (f", pitch-shifted {transpose:+d} semitones (tempo kept)" if transpose else "")
        + (f", cut to the first {max_seconds:g} s" if max_seconds is not None else "")
        + "; the motion (.npz) is synthesized by the project's score-informed performer from "
        "the dataset's note alignments and is not a recording of the performer.",
        "",
    ]
    for rec in recordings:
        movement = f", {rec.movement}" if rec.movement else ""
        file_name = f"{rec.name}{version_suffix(tempo, transpose)}.flac"
        lines.append(f"{file_name}: J. S. Bach, {rec.work}{movement}; performed by "
                     f"{rec.violinist}; CC BY 3.0")
    path = out / ATTRIBUTION_FILE
    try:
        with atomic_path(path) as partial:
            partial.write_text("\n".join(lines) + "\n", encoding="utf-8")
    except OSError as exc:
        raise ViolinistError(f"cannot write {path}: {exc.strerror or exc}") from None


# ------------------------------------------------------------------------- as tasks


@dataclass(frozen=True)
class SynthResult:
    """What one pair's task did: ``status`` ``"ok"`` (``entry``: its DatasetEntry's fields,
    ``files``: the names written) or ``"failed"`` (``error``: the one-line reason);
    ``seconds`` is the task's wall time."""

    name: str
    key: str
    status: str
    error: str = ""
    seconds: float = 0.0
    files: tuple[str, ...] = ()
    entry: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class SynthSummary:
    """A finished run: each pair's result (in job order), whether it ran now, and the dataset
    entries of the pairs that are done (what ``index.json`` lists)."""

    results: list[SynthResult]
    ran: list[bool]
    entries: list

    @property
    def failed(self) -> list[SynthResult]:
        return [r for r in self.results if r.status != "ok"]


def synth_job_key(job: SynthJob, max_seconds: float | None) -> str:
    """SHA-256 (hex) of everything a pair is made from: the recording's audio bytes (none for
    synthesized audio), the notes played, the style and seed, tempo, transpose, the cut and
    ``SYNTH_KEY_VERSION``."""
    from violinist.batch import file_digest

    digest = hashlib.sha256()
    if job.recording is not None:
        audio = Path(job.recording.audio_path)
        digest.update(file_digest(audio).encode() if audio.is_file()
                      else f"missing:{audio}".encode())
        end, offset = job.recording.end, job.recording.audio_offset
    else:
        end = offset = None
    settings = {
        "name": job.name, "piece": job.piece, "violinist": job.violinist,
        "notes": [_plain(note) for note in job.notes], "style": _plain(job.style),
        "seed": job.seed, "tempo": job.tempo, "transpose": job.transpose, "end": end,
        "audio_offset": offset,
        "max_seconds": max_seconds, "version": SYNTH_KEY_VERSION}
    digest.update(json.dumps(settings, sort_keys=True).encode())
    return digest.hexdigest()


def _plain(value: Any) -> Any:
    """A JSON-ready copy of a note, style or value (dataclasses and NumPy scalars unpacked)."""
    if is_dataclass(value) and not isinstance(value, type):
        return {k: _plain(v) for k, v in asdict(value).items()}
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if hasattr(value, "tolist"):
        return value.tolist()
    return value


def run_synth_job(job: SynthJob, key: str, out_dir: Path,
                  max_seconds: float | None) -> SynthResult:
    """Write one pair into ``out_dir`` through a hidden staging folder (its files are moved in
    together when both are complete); never raises for a bad recording: a failure comes back
    as a ``"failed"`` SynthResult with a one-line error."""
    from violinist.batch import one_line_error
    from violinist.models.io import staging_folder

    start = time.perf_counter()
    try:
        with staging_folder(out_dir) as stage:
            entry = job.write(stage, max_seconds)
        fields = {k: v for k, v in asdict(entry).items() if k != "folder"}
        return SynthResult(job.name, key, "ok", seconds=time.perf_counter() - start,
                           files=tuple(job.file_names()), entry=fields)
    except Exception as exc:  # noqa: BLE001  (recorded, the others go on)
        return SynthResult(job.name, key, "failed", error=one_line_error(exc),
                           seconds=time.perf_counter() - start)


def run_synth_tasks(jobs: list[SynthJob], out_dir: str | os.PathLike, executor, *,
                    max_seconds: float | None = None, tempo: float = 1.0, transpose: int = 0,
                    progress: bool = True, retry_failed: bool = False) -> SynthSummary:
    """Write the pairs of ``jobs`` not up to date in ``out_dir`` as tasks on ``executor``
    (:class:`violinist.batch.RayExecutor` or ``InProcessExecutor``), then ``index.json`` and
    ``ATTRIBUTION.txt`` for the pairs that are done.

    Resumable as ``violinist batch`` is (:func:`violinist.batch.run_resumable`, the manifest
    in ``out_dir``): a pair whose key (:func:`synth_job_key`) and files are unchanged is not
    written again; a pair that failed is recorded and not tried again on the same input
    unless ``retry_failed``. The index is written when every task has ended, listing the
    pairs done in job order."""
    from violinist.batch import KeyedTask, one_line_error, run_resumable
    from violinist.models.datasets import DatasetEntry, write_index

    out_dir = Path(out_dir).expanduser()
    keys = [synth_job_key(job, max_seconds) for job in jobs]
    tasks = [KeyedTask(job.name, key, (job, key, out_dir, max_seconds))
             for job, key in zip(jobs, keys)]

    def failed(task: KeyedTask, exc: BaseException) -> dict[str, Any]:
        return asdict(SynthResult(task.name, task.key, "failed", error=one_line_error(exc)))

    manifest, ran = run_resumable(tasks, run_synth_job, out_dir, executor, failed=failed,
                                  progress=progress, retry_failed=retry_failed, desc="synth",
                                  unit="pair")
    results = [_result_from_entry(job.name, manifest[job.name]) for job in jobs]
    entries = [DatasetEntry(**result.entry) for result in results if result.status == "ok"]
    if entries:
        write_index(out_dir, entries)
        recordings = [job.recording for job, result in zip(jobs, results)
                      if job.recording is not None and result.status == "ok"]
        if recordings:
            write_attribution(out_dir, recordings, max_seconds, tempo, transpose)
    return SynthSummary(results, [job.name in ran for job in jobs], entries)


def _result_from_entry(name: str, entry: dict[str, Any]) -> SynthResult:
    fields = {k: entry[k] for k in SynthResult.__dataclass_fields__ if k in entry}
    fields["files"] = tuple(fields.get("files", ()))
    fields["name"] = name
    return SynthResult(**fields)
