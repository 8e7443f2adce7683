"""The body on music nothing was tuned on.

The left hand's constants (its elbow's aim, weights, clearances, extra iterations) and the bow
placement's were set looking at the performer's motion on the three aligned recordings of the
Bach Violin Dataset. The dataset's scores whose piece has no aligned recording (in the shared
folder BWV 1004's Allemanda, Corrente, Sarabanda and Giga) are the body's held-out set: each is
played through the notes path (notes -> performer + DDPG -> bow placement, what ``animate``
does with ``--notes``) and checked as the recordings' motions are. With no recording there is
no timing truth: the notes are the score's at its own tempo, and only the body is measured —
the planned stopping fingertips (:func:`violinist.motion_evaluation.finger_errors`), the hair on
the planned strings, joint limits, penetration and the right arm's bones
(:func:`violinist.motion_evaluation.body_stats`).

Each score is played in :data:`VARIANTS`: with its own slurs in the default style, and without
slurs (as a transcription gives notes) in the default style and in random styles
(:func:`violinist.sim.performer.random_style`, on the shipped body).
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from violinist.models.notes import NO_SLUR, Note

COLUMNS: tuple[str, ...] = ("frames", "sounding", "stops", "tip max (mm)", "within 3 mm",
                            "bow on string", "limit viol.", "penetr. frames (>5 mm)",
                            "R-arm bone std (mm)")
"""The table's columns: ``sounding`` the frames the plan sounds; ``stops`` each stopping
finger of each stopped frame; ``within 3 mm`` the share of the stops within 3 mm of the
planned string at the stopping point; ``bow on string`` the share of sounding frames whose
hair touches the planned strings."""


@dataclass(frozen=True)
class Variant:
    """How a score is played: ``slurs`` kept or dropped; ``style`` 0 the default
    ``PerformerStyle()``, k > 0 ``random_style(seed + k)`` on the shipped body."""

    name: str
    slurs: bool
    style: int


VARIANTS: tuple[Variant, ...] = (
    Variant("score slurs", slurs=True, style=0),
    Variant("no slurs", slurs=False, style=0),
    Variant("no slurs, style 1", slurs=False, style=1),
    Variant("no slurs, style 2", slurs=False, style=2),
)


WHOLE_WORK_SCORE = re.compile(r"bwv\d+", re.IGNORECASE)
"""The stem of a whole work's score (``bwv1001.mxl``): the dataset gives each of its movements
its own file too, so it is left out."""
MOVEMENT_SCORE = re.compile(r"(bwv\d+_mov\d+)", re.IGNORECASE)
"""The piece a movement's score is of, at the start of its stem (``bwv1002_mov7_10`` is
``bwv1002_mov7``, as info.csv's ``score_filename`` names it)."""


def score_piece(path: str | Path) -> str | None:
    """The piece a score file is of: ``bwvNNNN_movM`` from its stem (lower case), None for a
    whole work's score, else its stem."""
    stem = Path(path).stem
    if WHOLE_WORK_SCORE.fullmatch(stem):
        return None
    movement = MOVEMENT_SCORE.match(stem)
    return movement.group(1).lower() if movement else stem


def unseen_scores(folder: str | Path, recordings: Sequence[Any]) -> list[Path]:
    """The MusicXML scores (:data:`violinist.models.scores.SCORE_SUFFIXES`) under
    ``folder/scores`` whose piece (:func:`score_piece`, e.g. ``bwv1004_mov1``) is no
    recording's ``piece``, one a piece (the file named as the piece first, else the first by
    path), sorted by path. Whole works' scores are left out: they hold their movements."""
    from violinist.models.scores import SCORE_SUFFIXES

    pieces = {r.piece for r in recordings}
    root = Path(folder) / "scores"
    chosen: dict[str, Path] = {}
    for path in sorted(p for p in root.rglob("*")
                       if p.suffix.lower() in SCORE_SUFFIXES and p.is_file()):
        piece = score_piece(path)
        if piece is None or piece in pieces:
            continue
        if piece not in chosen or (path.stem.lower() == piece
                                   and chosen[piece].stem.lower() != piece):
            chosen[piece] = path
    return sorted(chosen.values())


def variant_style(variant: Variant, seed: int = 0):
    """The ``PerformerStyle`` a :class:`Variant` plays in."""
    from violinist.sim.performer import PerformerStyle, random_style

    if variant.style == 0:
        return PerformerStyle()
    return replace(random_style(seed + variant.style), body=None)


def played_notes(notes: Sequence[Note], variant: Variant, transpose: int = 0) -> list[Note]:
    """``notes`` as ``variant`` plays them (slurs dropped unless kept), ``transpose``
    semitones higher (notes then above the violin's top,
    :data:`violinist.models.music.VIOLIN_HIGHEST`, are left out)."""
    from violinist.models.music import VIOLIN_HIGHEST

    out = [replace(n, slur=n.slur if variant.slurs else NO_SLUR, pitch=n.pitch + transpose)
           for n in notes]
    return [n for n in out if n.pitch <= VIOLIN_HIGHEST]


def body_row(motion: Any, model: Any) -> dict[str, float]:
    """One table row (:data:`COLUMNS`) of a motion with a plan
    (:class:`violinist.motion_evaluation.SourceMotion`) on the body ``model``."""
    from violinist.motion_evaluation import body_stats, finger_errors
    from violinist.sim.checks import finger_error_summary

    errors = finger_errors(motion, model)
    fingers = finger_error_summary(errors)
    body = body_stats(motion, model)
    return {"frames": float(motion.frames), "sounding": float(body["bow_sounding"]),
            "stops": float(errors.size),
            "tip max (mm)": 1000.0 * fingers["max_m"], "within 3 mm": fingers["within_3mm"],
            "bow on string": body["bow_on_string"],
            "limit viol.": float(body["limit_violations"]),
            "penetr. frames (>5 mm)": float(body["penetration_frames"]),
            "R-arm bone std (mm)": body["bone_std_mm"]}


def unseen_rows(paths: Sequence[str | Path], *, variants: Sequence[Variant] = VARIANTS,
                seed: int = 0, max_seconds: float | None = None,
                policy: str | Path | None = None, refine: bool = True, transpose: int = 0,
                skipped: list[str] | None = None) -> dict[str, dict[str, float]]:
    """The table: a row ``<piece>: <variant>`` for every score of ``paths`` in every variant
    (:func:`body_row`), and ``all: <variant>`` over the scores (:func:`pooled_row`).
    ``policy`` is the DDPG refiner (None: the shipped one, or none when it is absent);
    ``refine`` False plays the performer's own right arm. ``max_seconds`` cuts each score to
    the notes starting in its first seconds; ``transpose`` plays it that many semitones higher
    (a stress test of the higher positions, :func:`played_notes`). A score that cannot be read,
    or holds no note once cut or transposed, is left out, its ``"<file>: <reason>"`` appended
    to ``skipped`` when given."""
    from violinist.models.augment import cut_notes
    from violinist.models.errors import ScoreError
    from violinist.models.features import SAMPLE_RATE
    from violinist.models.scores import read_score
    from violinist.motion_evaluation import notes_motion
    from violinist.pipeline import AnimateOptions, Pipeline
    from violinist.sim.body import load_model

    model = load_model()
    scores = {}
    for path in map(Path, paths):
        try:
            notes = cut_notes(read_score(path)[0], max_seconds, path.name)
            if not played_notes(notes, variants[0], transpose):
                raise ScoreError(f"{path.name}: every note above the violin's top once "
                                 f"{transpose} semitones higher")
            scores[path.stem] = notes
        except ScoreError as error:
            if skipped is not None:  # each reason once named after its file
                reason = str(error)
                skipped.append(reason if path.name in reason else f"{path.name}: {reason}")
    rows: dict[str, dict[str, float]] = {}
    pipelines: dict[int, Pipeline] = {}  # one a style: its body and policy loaded once
    for variant in variants:
        if variant.style not in pipelines:
            pipelines[variant.style] = Pipeline(AnimateOptions(
                motion="notes", style=variant_style(variant, seed), seed=seed, progress=False,
                refine=refine, ddpg_checkpoint=None if policy is None else Path(policy)))
        pipeline = pipelines[variant.style]
        made = []
        for piece, notes in scores.items():
            played = played_notes(notes, variant, transpose)
            seconds = max(n.offset for n in played) + 1.0
            silence = np.zeros(int(round(seconds * SAMPLE_RATE)), dtype=np.float32)
            row = body_row(notes_motion(pipeline, played, silence), model)
            rows[f"{piece}: {variant.name}"] = row
            made.append(row)
        if len(made) > 1:
            rows[f"all: {variant.name}"] = pooled_row(made)
    return rows


def pooled_row(rows: Sequence[dict[str, float]]) -> dict[str, float]:
    """Rows of :func:`body_row` pooled: counts summed, the worst tip and bone s.d., the share
    within 3 mm weighted by stops and the bow's by sounding frames."""
    stops = np.array([r["stops"] for r in rows])
    sounding = np.array([r["sounding"] for r in rows])
    return {"frames": float(sum(r["frames"] for r in rows)), "sounding": float(sounding.sum()),
            "stops": float(stops.sum()),
            "tip max (mm)": max(r["tip max (mm)"] for r in rows),
            "within 3 mm": float(np.average([r["within 3 mm"] for r in rows],
                                            weights=np.maximum(stops, 1e-12))),
            "bow on string": float(np.average([r["bow on string"] for r in rows],
                                              weights=np.maximum(sounding, 1e-12))),
            "limit viol.": float(sum(r["limit viol."] for r in rows)),
            "penetr. frames (>5 mm)": float(sum(r["penetr. frames (>5 mm)"] for r in rows)),
            "R-arm bone std (mm)": max(r["R-arm bone std (mm)"] for r in rows)}


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m violinist.unseen_scores [--bach-violin DIR] [--transpose N]
    [--max-seconds S]``: print the table (:func:`unseen_rows`) for the folder's unseen scores."""
    import argparse
    import sys

    from violinist.models.datasets import DEFAULT_BACH_VIOLIN, load_bach_violin
    from violinist.models.errors import ViolinistError
    from violinist.models.tables import format_table

    parser = argparse.ArgumentParser(prog="python -m violinist.unseen_scores",
                                     description="the body on the scores without a recording")
    parser.add_argument("--bach-violin", type=Path, default=DEFAULT_BACH_VIOLIN, metavar="DIR")
    parser.add_argument("--transpose", type=int, default=0, metavar="N",
                        help="play every score N semitones higher (default 0)")
    parser.add_argument("--max-seconds", type=float, default=None, metavar="S")
    args = parser.parse_args(argv)
    try:
        if args.max_seconds is not None and not args.max_seconds > 0:
            raise ViolinistError(f"--max-seconds must be positive, got {args.max_seconds}")
        scores = unseen_scores(args.bach_violin, load_bach_violin(args.bach_violin))
        if not scores:
            raise ViolinistError(f"{args.bach_violin} holds no score without an aligned "
                                 "recording")
        skipped: list[str] = []
        rows = unseen_rows(scores, max_seconds=args.max_seconds, transpose=args.transpose,
                           skipped=skipped)
    except ViolinistError as error:
        print(f"{parser.prog}: error: {error}", file=sys.stderr)
        return 1
    for line in skipped:
        print(f"left out: {line}")
    print(format_table(rows, COLUMNS))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
