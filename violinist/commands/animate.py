"""``violinist animate AUDIO``: a violin recording -> a video of the violinist playing it."""

from __future__ import annotations

import argparse
from pathlib import Path

HELP = "violin recording -> video of a violinist playing it (and skeleton exports)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from violinist.pipeline import DEFAULT_MOTION, MOTION_SOURCES

    parser.add_argument("audio", type=Path, help="recording (wav, flac, mp3, ogg, opus, ...)")
    parser.add_argument("-o", "--output", type=Path, default=None,
                        help="video to write (.mp4); default out/<audio name>.mp4 unless "
                             "--export is given alone")
    parser.add_argument("--motion", default=None, choices=MOTION_SOURCES,
                        help="where the motion comes from: notes (transcribed, or --notes) "
                             "played by the performer, an aligned --score played the same "
                             f"way, or the A2B network (default {DEFAULT_MOTION})")
    parser.add_argument("--notes", type=Path, default=None,
                        help="notes to play instead of transcribing (.csv onset,offset,pitch,"
                             "velocity in seconds; .mid; .json); implies --motion notes")
    parser.add_argument("--score", type=Path, default=None,
                        help="score aligned to the recording and played (MusicXML: .mxl, "
                             ".musicxml, .xml; or a notes file, .mid, .csv, .json, its "
                             "times aligned); implies --motion score")
    parser.add_argument("--notes-out", type=Path, default=None,
                        help="also write the notes played (.csv, .mid or .json)")
    parser.add_argument("--export", type=Path, default=None,
                        help="skeleton export: .npz (joints, fps, joint_names and, for the "
                             "notes and score sources, the plan's per-frame fields), .json "
                             "(the same) or .bvh (the 15 joints, the bow and the hands' finger "
                             "joints)")
    parser.add_argument("--keyframes", type=Path, default=None,
                        help="also write a PNG strip of six key frames (with or without a "
                             "video)")
    parser.add_argument("--no-refine", action="store_true",
                        help="no DDPG refinement: the source's own right arm (A2B by IK, or "
                             "the performer's)")
    parser.add_argument("--compare", action="store_true",
                        help="two sources side by side: A2B-DDPG beside the notes or score "
                             "source; raw A2B beside A2B-DDPG with --motion a2b (the seed's "
                             "Figure 1)")
    from violinist.pipeline import REFINERS

    parser.add_argument("--refiner", choices=REFINERS, default=REFINERS[0],
                        help="bowing-arm refiner: tracking (the DDPG that follows its "
                             "targets, default) or seed (the seed paper's DDPG, frame by frame "
                             "from the source's pose)")
    from violinist.pipeline import DEFAULT_CAMERA, DEFAULT_PRESET

    parser.add_argument("--camera", default=DEFAULT_CAMERA,
                        help=f"camera name (default {DEFAULT_CAMERA}; front, side, closeup, "
                             "bow, left_hand)")
    parser.add_argument("--size", default="640x480", help="WIDTHxHEIGHT in pixels")
    parser.add_argument("--preset", default=DEFAULT_PRESET, choices=("figure", "natural"),
                        help=f"colours (default {DEFAULT_PRESET}): figure (torso green, left "
                             "arm blue, right arm red) or natural")
    parser.add_argument("--no-shadows", action="store_true", help="render without shadows")
    parser.add_argument("--checkpoint", type=Path, default=None,
                        help="A2B checkpoint (default: the shipped one)")
    parser.add_argument("--policy", type=Path, default=None,
                        help="DDPG policy checkpoint (default: the shipped one)")
    parser.add_argument("--seed", type=int, default=0,
                        help="seed of anything random (the default performer style draws "
                             "nothing)")
    add_tuning_argument(parser)
    add_jobs_argument(parser)
    parser.add_argument("--no-progress", action="store_true")
    parser.add_argument("--timings", type=Path, default=None,
                        help="write seconds per stage as JSON (used by the benchmark)")


def add_jobs_argument(parser: argparse.ArgumentParser) -> None:
    """``--jobs N``: render worker processes (default: one per CPU core)."""
    parser.add_argument("--jobs", type=positive_int, default=None, metavar="N",
                        help="render with N worker processes (default: one per CPU core; "
                             "1 renders in this process)")


def add_tuning_argument(parser: argparse.ArgumentParser) -> None:
    """``--a4 HZ``: the A the recorded violin is tuned to."""
    from violinist.models.music import CONCERT_A4_HZ

    parser.add_argument("--a4", type=a4_hz, default=CONCERT_A4_HZ, metavar="HZ",
                        help="the A the violin in the recording is tuned to (default 440; "
                             "415 for baroque pitch: the notes are read a semitone higher, "
                             "as the player fingers them)")


def a4_hz(text: str) -> float:
    """'415' -> 415.0 for ``--a4``; a clear message outside 300-500 Hz or for a non-number."""
    from violinist.models.errors import AudioError
    from violinist.models.music import tuning_semitones

    try:
        value = float(text)
        tuning_semitones(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a frequency in Hz, got {text!r}") from None
    except AudioError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    return value


def positive_int(text: str) -> int:
    """'4' -> 4 for an argparse option; a clear message for 0, negatives and non-numbers."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {value}")
    return value


def peak_memory_mib() -> float:
    """This process's peak resident memory in MiB since it started (VmHWM on Linux: unlike
    ru_maxrss it does not count the memory of the process it was forked from)."""
    import resource

    try:
        with open("/proc/self/status", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def motion_source(args: argparse.Namespace) -> str:
    """The motion source the arguments ask for: ``--motion``, else the one ``--notes`` or
    ``--score`` implies, else the default."""
    from violinist.pipeline import DEFAULT_MOTION, MotionError

    if args.notes is not None and args.score is not None:
        raise MotionError("give --notes or --score, not both")
    implied = "notes" if args.notes is not None else "score" if args.score is not None else None
    if args.motion is not None and implied is not None and args.motion != implied:
        raise MotionError(f"--{implied} plays the {implied} source, not --motion {args.motion}")
    return args.motion or implied or DEFAULT_MOTION


def run(args: argparse.Namespace) -> int:
    from violinist.models.features import SAMPLE_RATE
    from violinist.pipeline import AnimateOptions, animate, parse_size

    width, height = parse_size(args.size)
    motion = motion_source(args)
    notes = None
    if args.notes is not None:
        from violinist.models.notes_io import read_notes

        notes, report = read_notes(args.notes)
        print(report.summary())
    output = args.output
    if output is None and args.export is None:
        output = Path("out") / (args.audio.stem + ".mp4")
        output.parent.mkdir(exist_ok=True)
    options = AnimateOptions(
        motion=motion, refine=not args.no_refine, compare=args.compare, camera=args.camera,
        width=width, height=height, preset=args.preset, shadows=not args.no_shadows,
        a2b_checkpoint=args.checkpoint, ddpg_checkpoint=args.policy, refiner=args.refiner,
        seed=args.seed, a4_hz=args.a4,
        progress=not args.no_progress, jobs=args.jobs)
    analysis = animate(args.audio, output=output, export=args.export,
                       keyframes=args.keyframes, notes=notes, score=args.score,
                       notes_out=args.notes_out, options=options)
    seconds = analysis.n_samples / SAMPLE_RATE
    if args.timings is not None:
        import json

        from violinist.export import write_text_atomic

        write_text_atomic(args.timings, json.dumps({"frames": analysis.frames,
                                                    "audio_s": seconds,
                                                    "peak_rss_mib": peak_memory_mib(),
                                                    **analysis.timings}))
    if analysis.alignment is not None:
        import sys

        cost = f"score aligned (cost {analysis.alignment.cost:.3f})"
        print(f"warning: {analysis.alignment.warning}" if analysis.alignment.warning else cost,
              file=sys.stderr if analysis.alignment.warning else sys.stdout)
    played = "" if analysis.notes is None else f", {len(analysis.notes)} notes"
    print(f"{analysis.frames} frames ({seconds:.1f} s of audio){played}, "
          f"{analysis.motion.label} motion")
    for label, path in (("video", output), ("export", args.export),
                        ("key frames", args.keyframes), ("notes", args.notes_out)):
        if path is not None:
            print(f"{label}: {path}")
    return 0
