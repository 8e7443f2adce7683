"""``violinist synth``: paired (audio, motion) data from the score-informed performer.

For the Bach Violin Dataset each aligned recording keeps its real audio (re-encoded as FLAC)
and gets the performer's motion for its aligned notes; MusicXML scores, notes files (``.csv``,
``.mid``, ``.json``: :mod:`violinist.models.notes_io`) and built-in excerpts are played by
``--violinists`` different performers, each with its own style and synthesized audio. Every
pair is ``OUT/<name>.npz`` (joints, fps, joint_names and the per-frame
annotations) beside ``OUT/<name>.flac`` or ``.wav``, listed in ``OUT/index.json``.

Two options make more training data from the same music (:mod:`violinist.models.augment`): ``--tempo
R`` plays everything R times as fast (a recording's audio is time-stretched by a phase vocoder,
``librosa.effects.time_stretch``, pitch kept, and its aligned note times are divided by R, so
the performer bows the stretched notes exactly; scores are played at R times their tempo), and
``--transpose N`` plays everything N semitones higher (a recording's audio through
``librosa.effects.pitch_shift``, tempo kept; every note's pitch + N, so strings and left hand
follow). Names get a ``_tempo<R>`` / ``_transpose<N>`` suffix; the piece stays the same, so a
held-out piece stays held out in all its versions.

Every note list read goes through the notes cleaner (:func:`violinist.models.notes.clean_notes`:
zero-length or duplicate notes of an estimated alignment are repaired or dropped, never fatal) and
its summary line is printed.

``--ray`` (a local Ray cluster) or ``--address ADDR`` (an existing one) writes the pairs as one
task each (:func:`violinist.synth_dataset.run_synth_tasks`): resumable through
``OUT/manifest.json``, a pair that fails is recorded and the others go on, and each pair is the
one the sequential run writes for the same seed.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from violinist.synth_dataset import (SynthJob, mix_seed, recording_seed, recording_style,
                                     write_attribution)

HELP = "make a dataset folder of (audio, performer motion) pairs from recordings and scores"

STYLE_SEED_SALT = 1_000_003
"""Mixed into the seeds of violinist styles so ``--seed`` k and k + 1 share no violinist."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--bach-violin", type=Path, default=None, metavar="DIR",
                        help="the Bach Violin Dataset folder: every aligned recording with its "
                             "real audio (e.g. ../shared/data/bach-violin)")
    parser.add_argument("--score", type=Path, action="append", default=[], metavar="FILE",
                        help="a MusicXML score (.mxl, .musicxml) to synthesize; repeatable")
    parser.add_argument("--notes", type=Path, action="append", default=[], metavar="FILE",
                        help="a notes file (.csv onset,offset,pitch,velocity in seconds, .mid, "
                             ".json) to synthesize; repeatable")
    parser.add_argument("--builtin", action="append", default=[], metavar="NAME",
                        help="a built-in excerpt (bwv1004, scale, three_notes); repeatable")
    parser.add_argument("-o", "--output", type=Path, required=True, metavar="OUT",
                        help="dataset folder to write (created if missing)")
    parser.add_argument("--violinists", type=int, default=1, metavar="N",
                        help="performers per score or excerpt, each with its own style "
                             "(default 1)")
    parser.add_argument("--seed", type=int, default=0,
                        help="seed of the performers' styles, motion and synthesis")
    parser.add_argument("--max-seconds", type=float, default=None, metavar="S",
                        help="cut every piece to its first S seconds")
    parser.add_argument("--tempo", type=float, default=1.0, metavar="R",
                        help="play everything R times as fast (recordings are time-stretched, "
                             "pitch kept; 0.5-2, default 1)")
    parser.add_argument("--transpose", type=int, default=0, metavar="N",
                        help="play everything N semitones higher (recordings are "
                             "pitch-shifted, tempo kept; every note must stay on the violin)")
    parser.add_argument("--same-body", action="store_true",
                        help="every violinist plays on the shipped body (styles still differ); "
                             "the A2B training data uses this, since the pipeline puts A2B's "
                             "motion on that body")
    parser.add_argument("--ray", action="store_true",
                        help="one Ray task per pair on a local cluster (started and stopped "
                             "here); resumable through OUT/manifest.json, a failing pair is "
                             "recorded and the others go on")
    parser.add_argument("--address", default=None,
                        help="as --ray, on this Ray cluster ('auto', HOST:6379, "
                             "ray://HOST:10001)")
    from violinist.commands.batch import add_task_arguments

    add_task_arguments(parser)
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def run(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from violinist.models.datasets import write_index
    from violinist.models.io import staging_folder

    jobs = _jobs(args)
    out = args.output
    if args.ray or args.address is not None:
        return _run_as_tasks(args, jobs)
    entries, recordings = [], []
    # The pairs, index and attribution are written into a hidden folder inside OUT and moved
    # in together at the end: an interrupted or failed run leaves OUT as it was.
    with staging_folder(out) as stage:
        bar = tqdm(jobs, desc="synth", unit="piece", disable=args.no_progress)
        try:
            for job in bar:
                bar.set_postfix_str(job.name)
                entries.append(job.write(stage, args.max_seconds))
                if job.recording is not None:
                    recordings.append(job.recording)
        finally:
            bar.close()
        write_index(stage, entries)
        if recordings:
            write_attribution(stage, recordings, args.max_seconds, args.tempo, args.transpose)
    seconds = sum(e.seconds for e in entries)
    print(f"wrote {len(entries)} pairs ({seconds:.1f} s of audio) to {out}")
    return 0


def _run_as_tasks(args: argparse.Namespace, jobs: list[SynthJob]) -> int:
    """The pairs as Ray tasks, resumable; exit code 1 when a pair failed."""
    import sys

    from violinist.batch import RayExecutor, counts_line
    from violinist.synth_dataset import run_synth_tasks

    # Ctrl-C, SIGTERM and SIGHUP (the CLI raises them as KeyboardInterrupt) cancel the tasks,
    # shut a local cluster down and remove the tasks' staging folders.
    executor = RayExecutor(args.address, cpus=args.cpus_per_task,
                           memory_gib=args.memory_per_task, max_retries=args.max_retries)
    try:
        summary = run_synth_tasks(jobs, args.output, executor, max_seconds=args.max_seconds,
                                  tempo=args.tempo, transpose=args.transpose,
                                  progress=not args.no_progress,
                                  retry_failed=args.retry_failed)
    finally:
        executor.close()
    seconds = sum(e.seconds for e in summary.entries)
    print(f"synth: {counts_line(summary.results, summary.ran, 'pairs', 'written now')}; "
          f"{len(summary.entries)} pairs ({seconds:.1f} s of audio) in {args.output}")
    for result in summary.failed:
        print(f"failed: {result.name}: {result.error}", file=sys.stderr)
    return 1 if summary.failed else 0


def _jobs(args: argparse.Namespace) -> list[SynthJob]:
    """Every (piece, violinist) pair the arguments ask for; one-line errors for bad input."""
    import zlib
    from dataclasses import replace

    from violinist.models.augment import MAX_TEMPO, MIN_TEMPO, version_suffix
    from violinist.models.datasets import bach_clean_summary, bach_left_out, load_bach_violin
    from violinist.models.excerpts import builtin_excerpt
    from violinist.models.notes_io import read_notes
    from violinist.models.scores import read_score
    from violinist.sim.performer import random_style

    if args.violinists < 1:
        raise _error(f"--violinists must be at least 1, got {args.violinists}")
    if args.seed < 0:
        raise _error(f"--seed must be >= 0, got {args.seed}")
    if args.max_seconds is not None and not args.max_seconds > 0:
        raise _error(f"--max-seconds must be positive, got {args.max_seconds}")
    if not (MIN_TEMPO <= args.tempo <= MAX_TEMPO):
        raise _error(f"--tempo must be in [{MIN_TEMPO:g}, {MAX_TEMPO:g}], got {args.tempo:g}")
    if args.bach_violin is None and not args.score and not args.notes and not args.builtin:
        raise _error("nothing to synthesize: give --bach-violin DIR, --score FILE, "
                     "--notes FILE or --builtin NAME")

    def styled(seed: int):
        style = random_style(seed)
        return replace(style, body=None) if args.same_body else style

    suffix = version_suffix(args.tempo, args.transpose)
    jobs: list[SynthJob] = []
    if args.bach_violin is not None:
        recordings = load_bach_violin(args.bach_violin)
        for rec in recordings:
            if rec.clean_report.repaired or rec.clean_report.dropped:
                print(f"{rec.name}: {rec.clean_report.summary()}")
        left_out = bach_left_out(args.bach_violin)
        print(f"{args.bach_violin}, {bach_clean_summary(recordings, left_out)}")
        for rec in recordings:
            jobs.append(SynthJob(rec.name + suffix, rec.piece, rec.collection, rec.notes,
                                 recording_style(rec, args.seed, args.same_body),
                                 seed=recording_seed(rec, args.seed),
                                 recording=rec, tempo=args.tempo, transpose=args.transpose))
    pieces: list[tuple[str, list]] = []
    sources = [(path, "score", read_score) for path in args.score]
    sources += [(path, "notes", read_notes) for path in args.notes]
    for path, kind, read in sources:
        if not path.is_file():
            raise _error(f"no {kind} file at {path}")
        notes, report = read(path)
        print(f"{path}: {report.summary()}")
        if not notes:
            raise _error(f"{path}: no notes to play")
        pieces.append((path.stem.split(".")[0], notes))
    for name in args.builtin:
        pieces.append((name, builtin_excerpt(name)))
    seen = {job.piece for job in jobs}
    for piece, _ in pieces:
        if piece in seen:
            raise _error(f"piece {piece!r} is given twice")
        seen.add(piece)
    # One violinist's pieces in a row: the performer's per-body setup is built once each.
    for k in range(args.violinists):
        style = styled(mix_seed(args.seed, STYLE_SEED_SALT + k))
        for piece, notes in pieces:
            seed = mix_seed(args.seed, zlib.crc32(f"{piece}/{k}".encode("utf-8")))
            jobs.append(SynthJob(f"{piece}_performer-{k}{suffix}", piece, f"performer-{k}",
                                 notes, style, seed=seed, tempo=args.tempo,
                                 transpose=args.transpose))
    return jobs


def _error(message: str):
    from violinist.models.errors import ViolinistError

    return ViolinistError(message)
