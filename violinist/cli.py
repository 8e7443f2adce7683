"""The ``violinist`` console script: argument parsing and dispatch, nothing else.

Each subcommand's work lives in its own module; they are imported only when run so that
``violinist --help`` stays fast. A ViolinistError becomes one line on stderr and exit code 1;
Ctrl-C exits 130.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence

from models.errors import ViolinistError


class NotBuiltError(ViolinistError):
    """A subcommand whose implementation has not landed yet."""


def _not_built(name: str) -> Callable[[argparse.Namespace], int]:
    def run(_: argparse.Namespace) -> int:
        raise NotBuiltError(f"'violinist {name}' is not built yet")
    return run


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="violinist",
        description="A physics-simulated virtual violinist: a violin recording in, a violinist "
                    "playing it out (video, skeleton, BVH).")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)

    demo = sub.add_parser("demo", help="run the whole pipeline on the built-in BWV 1004 excerpt")
    demo.set_defaults(run=_not_built("demo"))

    animate = sub.add_parser("animate", help="violin recording -> video of a violinist playing it")
    animate.set_defaults(run=_not_built("animate"))

    synth = sub.add_parser("synth", help="write a performer dataset (motion + audio)")
    synth.set_defaults(run=_not_built("synth"))

    train = sub.add_parser("train", help="train A2B or the DDPG bowing arm")
    train_sub = train.add_subparsers(dest="model", metavar="MODEL", required=True)
    train_sub.add_parser("a2b", help="train the audio-to-body LSTM").set_defaults(
        run=_not_built("train a2b"))
    train_sub.add_parser("ddpg", help="train the DDPG bowing-arm policy").set_defaults(
        run=_not_built("train ddpg"))

    evaluate = sub.add_parser("evaluate", help="metric tables on held-out pieces")
    evaluate.set_defaults(run=_not_built("evaluate"))

    bench = sub.add_parser("bench", help="speed and memory benchmark table")
    bench.set_defaults(run=_not_built("bench"))
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.run(args) or 0)
    except ViolinistError as exc:
        print(f"violinist: error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("violinist: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
