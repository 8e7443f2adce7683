"""``violinist batch INPUT -o OUT_DIR``: many recordings through ``animate``, one Ray task each.

INPUT is a folder of recordings, a Bach Violin Dataset folder or a CSV (column ``path``, and
optionally name, refine, compare, camera, size, preset, shadows, seed, export, video,
keyframes). Resumable (``OUT_DIR/manifest.json``); ``OUT_DIR/summary.csv`` lists each file's
status, frames, seconds and headline metrics. Exit code 1 when a file failed.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from violinist.commands.animate import add_tuning_argument, positive_int

HELP = "animate a folder of recordings (or a CSV of them) as Ray tasks; resumable"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from violinist.batch import EXPORT_FORMATS
    from violinist.pipeline import DEFAULT_CAMERA, DEFAULT_MOTION, DEFAULT_PRESET

    parser.add_argument("input", type=Path,
                        help="folder of recordings, Bach Violin Dataset folder, or .csv")
    parser.add_argument("-o", "--out-dir", type=Path, required=True,
                        help="folder for every recording's outputs, manifest.json, summary.csv")
    parser.add_argument("--export", action="append", default=[], choices=EXPORT_FORMATS,
                        help="skeleton export per recording (repeatable)")
    parser.add_argument("--video", action="store_true", help="also render NAME.mp4")
    parser.add_argument("--no-keyframes", action="store_true",
                        help="do not write NAME_keyframes.png")
    parser.add_argument("--motion", default=DEFAULT_MOTION, choices=("notes", "a2b"),
                        help=f"motion source (default {DEFAULT_MOTION}): notes transcribed "
                             "from each recording, or the A2B network")
    parser.add_argument("--no-refine", action="store_true")
    parser.add_argument("--compare", action="store_true")
    parser.add_argument("--camera", default=DEFAULT_CAMERA,
                        help=f"camera name (default {DEFAULT_CAMERA}, as animate)")
    parser.add_argument("--size", default="640x480", help="WIDTHxHEIGHT in pixels")
    parser.add_argument("--preset", default=DEFAULT_PRESET, choices=("figure", "natural"),
                        help=f"colours (default {DEFAULT_PRESET}, as animate)")
    parser.add_argument("--no-shadows", action="store_true")
    parser.add_argument("--checkpoint", type=Path, default=None, help="A2B checkpoint")
    parser.add_argument("--policy", type=Path, default=None, help="DDPG policy checkpoint")
    parser.add_argument("--seed", type=int, default=0)
    add_tuning_argument(parser)
    parser.add_argument("--address", default=None,
                        help="join this Ray cluster ('auto', HOST:6379, ray://HOST:10001); "
                             "default: start a local one")
    add_task_arguments(parser, cpus_help="CPUs each recording's task declares and renders with",
                       retry_help="run again the files that failed before on the same input")
    parser.add_argument("--in-process", action="store_true",
                        help="no Ray: the files one after another in this process")
    parser.add_argument("--no-progress", action="store_true")


def add_task_arguments(parser: argparse.ArgumentParser, *,
                       cpus_help: str = "CPUs each task declares",
                       retry_help: str = "run again the tasks that failed before on the same "
                                         "input") -> None:
    """What each Ray task declares and how failures are retried (``batch`` and ``synth``)."""
    from violinist.batch import MAX_RETRIES, TASK_CPUS, TASK_MEMORY_GIB

    parser.add_argument("--cpus-per-task", type=positive_int, default=TASK_CPUS,
                        help=f"{cpus_help} (default {TASK_CPUS})")
    parser.add_argument("--memory-per-task", type=float, default=TASK_MEMORY_GIB,
                        metavar="GIB", help=f"memory each task declares (default "
                                            f"{TASK_MEMORY_GIB:g} GiB)")
    parser.add_argument("--max-retries", type=int, default=MAX_RETRIES,
                        help="reruns of a task whose worker died")
    parser.add_argument("--retry-failed", action="store_true", help=retry_help)


def run(args: argparse.Namespace) -> int:
    import sys

    from violinist.batch import (SUMMARY_NAME, BatchOutputs, InProcessExecutor, RayExecutor,
                                 counts_line, find_jobs, run_batch)
    from violinist.pipeline import parse_size
    from violinist.pipeline import AnimateOptions

    width, height = parse_size(args.size)
    options = AnimateOptions(
        motion=args.motion, refine=not args.no_refine, compare=args.compare,
        camera=args.camera, width=width, height=height, preset=args.preset,
        shadows=not args.no_shadows,
        a2b_checkpoint=args.checkpoint, ddpg_checkpoint=args.policy, seed=args.seed,
        a4_hz=args.a4, progress=False, jobs=args.cpus_per_task)
    outputs = BatchOutputs(exports=tuple(dict.fromkeys(args.export)), video=args.video,
                           keyframes=not args.no_keyframes)
    jobs = find_jobs(args.input, options=options, outputs=outputs, exclude=args.out_dir)

    # Ctrl-C, SIGTERM and SIGHUP (the CLI raises them as KeyboardInterrupt) cancel the tasks,
    # shut a local cluster down and remove the tasks' staging folders.
    executor = (InProcessExecutor() if args.in_process
                else RayExecutor(args.address, cpus=args.cpus_per_task,
                                 memory_gib=args.memory_per_task, max_retries=args.max_retries))
    try:
        summary = run_batch(jobs, args.out_dir, executor, progress=not args.no_progress,
                            retry_failed=args.retry_failed)
    finally:
        executor.close()
    print(f"batch: {counts_line(summary.results, summary.ran, 'recordings', 'run now')}")
    for result in summary.failed:
        print(f"failed: {result.name}: {result.error}", file=sys.stderr)
    print(f"summary: {args.out_dir / SUMMARY_NAME}")
    return 1 if summary.failed else 0
