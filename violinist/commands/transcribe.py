"""``violinist transcribe AUDIO -o NOTES``: a violin recording -> its notes as a file.

The recording is read like ``animate`` reads it (:func:`violinist.models.features.load_audio`: wav,
flac, mp3, ogg, opus, ...), transcribed by :func:`violinist.models.transcription.transcribe`, passed
through the notes cleaner and written by :func:`violinist.models.notes_io.write_notes`: ``.csv``
(columns ``onset,offset,pitch,velocity``, seconds), ``.mid``/``.midi`` or ``.json``. It prints how
many notes it wrote, what the transcription's violin rules changed and the cleaner's summary line.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from violinist.commands.animate import add_tuning_argument

HELP = "violin recording -> its notes (onset, offset, pitch, velocity) as CSV, MIDI or JSON"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("audio", type=Path, help="recording (wav, flac, mp3, ogg, opus, ...)")
    parser.add_argument("-o", "--output", type=Path, required=True, metavar="NOTES",
                        help="notes file to write: .csv (onset,offset,pitch,velocity in "
                             "seconds), .mid / .midi or .json")
    add_tuning_argument(parser)
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def run(args: argparse.Namespace) -> int:
    from violinist.models.features import load_audio
    from violinist.models.io import check_output_path
    from violinist.models.music import SAMPLE_RATE, tuning_semitones
    from violinist.models.notes import clean_notes
    from violinist.models.notes_io import notes_format, write_notes
    from violinist.models.transcription import transcribe

    notes_format(args.output)  # a wrong suffix fails now, not after the transcription
    check_output_path(args.output, None)  # and so does a folder that is missing or read-only
    audio = load_audio(args.audio)
    transcription = transcribe(audio, SAMPLE_RATE, progress=not args.no_progress,
                               semitones=tuning_semitones(args.a4))
    notes, report = clean_notes(transcription.notes)
    write_notes(args.output, notes)
    print(f"wrote {len(notes)} notes ({len(audio) / SAMPLE_RATE:.1f} s of audio) to "
          f"{args.output}")
    print(f"transcription: {transcription.decoded} decoded; violin rules: "
          f"{transcription.counts.summary()}")
    print(report.summary())
    return 0
