"""The demo's real music: one short excerpt of a CC BY 3.0 recording, shipped with its notes.

:data:`DEMO_EXCERPT` names what is cut: John Garner's recording of J. S. Bach's Partita No. 1
in B minor, BWV 1002, VII. Tempo di Borea, from the Bach Violin Dataset (Dong et al., ICASSP
2022), licence CC BY 3.0: the upbeat and bars 1-15 (1.50-26.35 s of the file, 24.85 s),
the opening phrase with its chords and string crossings. The piece is held out of the shipped
A2B and DDPG checkpoints' training.

:func:`cut_excerpt` makes the shipped files from the dataset (``make demo-excerpt``) into
:data:`violinist.assets.EXCERPT_DIR`:

- ``<name>.opus``: the stretch, mono, Opus at ``bitrate_kbps`` (ffmpeg from imageio-ffmpeg,
  bit-exact flags so the same input gives the same bytes), faded out over ``fade_s``;
- ``<name>.csv``: the recording's true aligned notes that start inside the stretch, times
  relative to the excerpt's start, offsets cut at its end (``violinist.models.notes_io`` CSV);
- ``<name>.json``: what it is (player, piece, source, licence, the cut, the encoding);
- ``<name>.md``: the attribution, in words.

:func:`load_excerpt` reads them back (:class:`ShippedExcerpt`).
"""

from __future__ import annotations

import json
import os
import subprocess
from dataclasses import asdict, dataclass
from pathlib import Path

import violinist.assets
from violinist.models.errors import DatasetError
from violinist.models.io import atomic_path
from violinist.models.notes import Note

DATASET_TITLE = "Bach Violin Dataset"
DATASET_CITATION = ("Dong, Zhou, Berg-Kirkpatrick, McAuley, \"Deep Performer: Score-to-Audio "
                    "Music Performance Synthesis\", ICASSP 2022")
LICENCE = "CC BY 3.0"
LICENCE_URL = "https://creativecommons.org/licenses/by/3.0/"


@dataclass(frozen=True)
class RecordingExcerpt:
    """What to cut: ``recording`` (a Bach Violin Dataset name) from ``start_s`` to ``end_s``
    (seconds of the audio file), encoded as mono Opus at ``bitrate_kbps``, faded out over
    ``fade_s``; shipped as ``name`` + .opus/.csv/.json/.md."""

    name: str
    recording: str
    start_s: float
    end_s: float
    bars: str
    bitrate_kbps: int = 64
    fade_s: float = 0.3
    sample_rate: int = 48_000

    def __post_init__(self) -> None:
        if not 0 <= self.start_s < self.end_s or self.end_s - self.start_s > 30.0:
            raise DatasetError(f"excerpt {self.name}: need 0 <= start < end, at most 30 s")

    @property
    def seconds(self) -> float:
        return self.end_s - self.start_s


DEMO_EXCERPT = RecordingExcerpt(
    name="john-garner_bwv1002_mov7_excerpt", recording="john-garner_bwv1002_mov7",
    start_s=1.50, end_s=26.35, bars="the upbeat and bars 1-15")
"""The demo's excerpt (held out of the A2B and DDPG training: ``bwv1002_mov7``)."""


@dataclass(frozen=True)
class ShippedExcerpt:
    """A shipped excerpt: ``audio_path`` (Opus), ``notes`` (s, from the excerpt's start),
    ``info`` (player, piece, source, licence, cut, encoding; the .json file)."""

    audio_path: Path
    notes: list[Note]
    info: dict

    @property
    def piece(self) -> str:
        return str(self.info["piece"])


def _paths(excerpt: RecordingExcerpt, folder: Path) -> dict[str, Path]:
    return {ext: folder / f"{excerpt.name}.{ext}" for ext in ("opus", "csv", "json", "md")}


def excerpt_notes(notes: list[Note], start_s: float, end_s: float) -> list[Note]:
    """The notes starting in [start_s, end_s), shifted to start from 0, offsets cut at the end."""
    from dataclasses import replace

    length = end_s - start_s
    return [replace(n, onset=round(n.onset - start_s, 6),
                    offset=round(min(n.offset - start_s, length), 6))
            for n in notes if start_s <= n.onset < end_s]


def cut_excerpt(root: str | os.PathLike | None = None, excerpt: RecordingExcerpt = DEMO_EXCERPT,
                out_dir: str | os.PathLike | None = None) -> ShippedExcerpt:
    """Cut ``excerpt`` from the Bach Violin Dataset at ``root`` (default
    ``violinist.models.datasets.DEFAULT_BACH_VIOLIN``) into ``out_dir`` (default
    :data:`violinist.assets.EXCERPT_DIR`): audio, notes, info and attribution files (each written
    atomically). Raises DatasetError when the recording is not there or ffmpeg fails."""
    import imageio_ffmpeg

    from violinist.models.datasets import DEFAULT_BACH_VIOLIN, load_bach_violin
    from violinist.models.notes_io import write_notes

    root = Path(root) if root is not None else DEFAULT_BACH_VIOLIN
    out = Path(out_dir) if out_dir is not None else violinist.assets.EXCERPT_DIR
    out.mkdir(parents=True, exist_ok=True)
    found = [r for r in load_bach_violin(root) if r.name == excerpt.recording]
    if not found:
        raise DatasetError(f"{root} has no aligned recording {excerpt.recording}")
    recording = found[0]
    if excerpt.end_s > recording.end:
        raise DatasetError(f"excerpt {excerpt.name} ends after the movement ({recording.end} s)")
    paths = _paths(excerpt, out)
    fade_start = excerpt.seconds - excerpt.fade_s
    with atomic_path(paths["opus"]) as partial:
        command = [imageio_ffmpeg.get_ffmpeg_exe(), "-nostdin", "-loglevel", "error", "-y",
                   "-i", str(recording.audio_path), "-ss", f"{excerpt.start_s:.3f}",
                   "-t", f"{excerpt.seconds:.3f}", "-ac", "1", "-ar", str(excerpt.sample_rate),
                   "-af", f"afade=t=out:st={fade_start:.3f}:d={excerpt.fade_s:.3f}",
                   "-map_metadata", "-1", "-fflags", "+bitexact", "-flags:a", "+bitexact",
                   "-c:a", "libopus", "-b:a", f"{excerpt.bitrate_kbps}k", "-f", "ogg",
                   str(partial)]
        done = subprocess.run(command, capture_output=True, text=True)
        if done.returncode != 0:
            raise DatasetError(f"ffmpeg could not cut {recording.audio_path}: "
                               f"{done.stderr.strip().splitlines()[-1:]}")
    offset = recording.audio_offset  # the recording's notes count from there in the file
    notes = excerpt_notes(recording.notes, excerpt.start_s - offset, excerpt.end_s - offset)
    write_notes(paths["csv"], notes)
    info = {
        "name": excerpt.name,
        "piece": recording.piece,
        "title": f"J. S. Bach, {recording.work} ({_work_title(root, recording.name)}), "
                 f"{recording.movement}",
        "player": recording.violinist,
        "source": f"{DATASET_TITLE} ({DATASET_CITATION}), "
                  f"audio/{recording.collection}/{recording.audio_path.name}",
        "licence": LICENCE,
        "licence_url": LICENCE_URL,
        "cut": {"start_s": excerpt.start_s, "end_s": excerpt.end_s, "bars": excerpt.bars,
                "fade_out_s": excerpt.fade_s},
        "encoding": f"mono Opus, {excerpt.bitrate_kbps} kbit/s, {excerpt.sample_rate} Hz, "
                    "re-encoded from the dataset's MP3 by ffmpeg",
        "notes": f"{len(notes)} notes: the dataset's aligned notes starting in the cut, "
                 "times from the excerpt's start, offsets cut at its end",
        "excerpt": asdict(excerpt),
    }
    with atomic_path(paths["json"]) as partial:
        partial.write_text(json.dumps(info, indent=2) + "\n", encoding="utf-8")
    with atomic_path(paths["md"]) as partial:
        partial.write_text(attribution_text(info), encoding="utf-8")
    return ShippedExcerpt(audio_path=paths["opus"], notes=notes, info=info)


def _work_title(root: Path, name: str) -> str:
    from violinist.models.datasets import _read_csv

    for row in _read_csv(root / "info.csv", ("filename", "title")):
        if row["filename"] == name:
            return row["title"]
    return ""


def attribution_text(info: dict) -> str:
    """The attribution file's text (Markdown) for an excerpt's ``info``."""
    cut = info["cut"]
    return (f"# {info['name']}\n\n"
            f"- Music: {info['title']} ({cut['bars']}).\n"
            f"- Performed by {info['player']}.\n"
            f"- Source: {info['source']}.\n"
            f"- Licence: {info['licence']} ({info['licence_url']}).\n"
            f"- Changes: cut from {cut['start_s']:.2f} s to {cut['end_s']:.2f} s of the "
            f"recording, faded out over its last {cut['fade_out_s']:.1f} s, mixed to "
            f"{info['encoding']}. The notes file holds {info['notes']}.\n"
            f"- Reproduce: `make demo-excerpt` (reads ../shared/data/bach-violin).\n")


def load_excerpt(excerpt: RecordingExcerpt = DEMO_EXCERPT,
                 folder: str | os.PathLike | None = None) -> ShippedExcerpt:
    """The shipped files of ``excerpt`` (default folder :data:`violinist.assets.EXCERPT_DIR`); the
    notes through ``violinist.models.notes_io.read_notes``. Raises DatasetError when a file is
    missing."""
    from violinist.models.notes_io import read_notes

    paths = _paths(excerpt, Path(folder) if folder is not None else violinist.assets.EXCERPT_DIR)
    missing = [str(p) for p in paths.values() if not p.is_file()]
    if missing:
        raise DatasetError(f"the excerpt's files are missing: {', '.join(missing)} "
                           "(make demo-excerpt makes them)")
    notes, _ = read_notes(paths["csv"])
    info = json.loads(paths["json"].read_text(encoding="utf-8"))
    return ShippedExcerpt(audio_path=paths["opus"], notes=notes, info=info)
