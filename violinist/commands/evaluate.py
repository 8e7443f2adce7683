"""``violinist evaluate``: two evaluations.

- ``--bach-violin [DIR]``: every motion source side by side (A2B, A2B + DDPG, notes ->
  performer with and without DDPG, score -> performer + DDPG, the oracle) on each aligned
  recording of the Bach Violin Dataset held out in turn, against the performer's motion for
  its real aligned notes (:mod:`violinist.motion_evaluation`); one table per recording, a
  summary and the fingers table (the planned stopping fingertip against its stopping point,
  ground truth included), the timing table, and the body on the dataset's scores that have no
  aligned recording (:mod:`violinist.unseen_scores`), Markdown + JSON, under ``OUT/notes/``,
  and a Figure-1 render per recording.
- ``--data DIR``: score A2B on a held-out piece (against the mean pose and against A2B fed
  another piece's audio), how sure its bowing-attack F1 is above each baseline, and the
  bowing-arm refiners on its A2B motion; writes Markdown + JSON tables, the right-wrist plot
  and the Figure-1 render.

Both print their tables."""

from __future__ import annotations

import argparse
from pathlib import Path

HELP = ("evaluate every motion source on the held-out recordings (--bach-violin), or A2B and "
        "the DDPG refiner on a held-out piece of a dataset folder (--data)")
DEFAULT_OUT = Path("out/evaluate")
SEED_STEM = "seed_refiner"
A2B_STEM = "a2b"
REFINER_STEM = "refiners"
BOW_CHANGE_STEM = "bow_changes"
ATTACK_F1_STEM = "attack_f1"
WRIST_PLOT = "right_wrist.png"
FIGURE = "figure1.png"
NOTES_SUBDIR = "notes"
SUMMARY_STEM = "summary"
FINGERS_STEM = "fingers"
TIMING_STEM = "timing"
UNSEEN_STEM = "unseen_scores"
TIMING_COLUMNS = ("stroke_f1", "string", "pitch")
"""The timing-sensitivity table's columns (:func:`violinist.notes_sources.plan_scores`)."""
NOTES_CACHE = Path(".cache/evaluate")
"""The motion-source evaluation's cache (relative to the working folder, as the other caches)."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from violinist.models.datasets import DEFAULT_BACH_VIOLIN

    which = parser.add_mutually_exclusive_group(required=True)
    which.add_argument("--bach-violin", type=Path, nargs="?", const=DEFAULT_BACH_VIOLIN,
                       default=None, metavar="DIR",
                       help="every motion source on each aligned recording of the Bach Violin "
                            "Dataset held out in turn (default folder ../shared/data/"
                            "bach-violin); tables under OUT/notes/")
    which.add_argument("--data", type=Path, metavar="DIR",
                       help="dataset folder holding the held-out piece (and another piece): "
                            "the A2B tables")
    parser.add_argument("--a2b-checkpoint", action="append", default=[], metavar="PIECE=PATH",
                        help="with --bach-violin: the A2B checkpoint that held PIECE out "
                             "(repeatable; e.g. bwv1002_mov6=runs/a2b-study/bwv1002_mov6-seed0"
                             ".pt); a piece without one is scored with --checkpoint and its "
                             "A2B rows marked 'not held out' when that one trained on it")
    parser.add_argument("--recording", action="append", default=[], metavar="NAME",
                        help="with --bach-violin: evaluate only this recording (repeatable; "
                             "the others are still what it is tuned on)")
    parser.add_argument("--max-seconds", type=float, default=None, metavar="S",
                        help="with --bach-violin: only the first S seconds of each recording")
    parser.add_argument("--truth-style", choices=("default", "synth"), default="default",
                        help="with --bach-violin: the ground truth's performer style: the "
                             "default PerformerStyle() (default), or the style synth "
                             "--bach-violin --same-body gives the recording's violinist (what "
                             "A2B was trained toward)")
    parser.add_argument("--no-figure", action="store_true",
                        help="with --bach-violin: no Figure-1 render")
    parser.add_argument("--no-unseen-scores", action="store_true",
                        help="with --bach-violin: leave out the table of the body on the "
                             "folder's scores that have no aligned recording (about 10 s a "
                             "minute of score)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument("--piece", default=None,
                        help="piece to evaluate (default: the checkpoint's held-out piece)")
    parser.add_argument("--checkpoint", type=Path, default=None,
                        help="A2B checkpoint (default: the shipped one)")
    parser.add_argument("--policy", type=Path, default=None,
                        help="DDPG policy for the refiner table (default: the shipped one; "
                             "the table is left out when the file is absent)")
    parser.add_argument("--seed-policy", type=Path, default=None,
                        help="the seed paper's DDPG refiner for the seed table (default: the "
                             "shipped one; the table is left out when the file is absent); it "
                             "must not have been trained on the piece")
    parser.add_argument("--seed-table-only", action="store_true",
                        help="of the refiner tables, only the seed table (no refiner table, "
                             "no Figure-1 render)")
    parser.add_argument("--no-refiners", action="store_true",
                        help="leave out the refiner table and the Figure-1 render")
    parser.add_argument("--other-data", type=Path, action="append", default=[], metavar="DIR",
                        help="a further dataset folder whose takes A2B is also fed as other "
                             "pieces' audio in the attack-F1 table (repeatable)")
    parser.add_argument("--cache", type=Path, default=None, metavar="DIR",
                        help="cache folder (default: the one train a2b uses for --data, "
                             f"{NOTES_CACHE} for --bach-violin: motions and "
                             "transcriptions kept by the content they are made from)")
    parser.add_argument("-o", "--out", type=Path, default=DEFAULT_OUT,
                        help=f"output folder (default {DEFAULT_OUT})")


def load_takes(folder: Path, cache_dir: Path | None = None):
    """Every recording of a dataset folder as :class:`violinist.evaluation.Take`, with the
    entries' annotations: (takes, {name: annotations})."""
    from violinist.models.a2b_data import sequences_from_folder
    from violinist.models.datasets import load_dataset
    from violinist.evaluation import Take

    sequences = sequences_from_folder(folder, cache_dir=cache_dir)
    annotations = {e.name: e.load_motion().annotations for e in load_dataset(folder)}
    takes = [Take(name=s.name, piece=s.piece, features=s.features, joints=s.joints,
                  bow_changes=s.bow_changes) for s in sequences]
    return takes, annotations


def _bow_change_table(model, held, predictions, out: Path, meta: dict) -> list[Path]:
    """The bow-change head's table (printed and written), when the takes carry the
    performer's stroke starts: the head's stroke starts, A2B's wrist reversals and a wrist
    reversing on the head's peaks, each against its time-shifted control; returns the files
    written."""
    from violinist.models.tables import format_table, write_table
    from violinist import evaluation as ev

    changes = {t.name: t.bow_changes for t in held if t.bow_changes is not None}
    if not changes:
        print("the takes have no bow_direction annotation: bow-change table left out")
        return []
    probabilities = {t.name: model.bow_change_probability(t.features)
                     for t in held if t.name in changes}
    rows = ev.bow_change_rows(probabilities, changes)
    rows.update(ev.wrist_timing_rows(predictions, {t.name: t.joints for t in held},
                                     probabilities))
    write_table(rows, out, BOW_CHANGE_STEM, {**meta, "threshold": ev.BOW_CHANGE_THRESHOLD})
    print(f"\nBow changes from A2B's hidden state (peaks >= {ev.BOW_CHANGE_THRESHOLD:g}, "
          f"+-3 frames)")
    print(format_table(rows))
    return [out / f"{BOW_CHANGE_STEM}.md", out / f"{BOW_CHANGE_STEM}.json"]


def _attack_f1_table(model, held, takes, other_data: list[Path], cache: Path, predictions,
                     out: Path, meta: dict) -> list[Path]:
    """The attack-F1 significance table (printed and written): A2B against the mean pose,
    every other piece's audio of ``--data`` and ``--other-data``, and its own shifted motion;
    returns the files written."""
    from violinist.models.errors import DatasetError
    from violinist.models.metrics import ATTACK_BLOCK_FRAMES, BOOTSTRAP_RESAMPLES
    from violinist.models.tables import format_table, write_table
    from violinist import evaluation as ev

    piece = held[0].piece
    others = [t for t in takes if t.piece != piece]
    for folder in other_data:
        extra, _ = load_takes(folder, cache)
        same = sorted({t.name for t in extra if t.piece == piece})
        if same:
            raise DatasetError(f"--other-data {folder} holds takes of the evaluated piece "
                               f"{piece!r}: {', '.join(same)}")
        others += extra
    rows = ev.attack_f1_rows(model, held, others, predictions)
    write_table(rows, out, ATTACK_F1_STEM,
                   {**meta, "other_takes": [t.name for t in others],
                    "block_frames": ATTACK_BLOCK_FRAMES, "resamples": BOOTSTRAP_RESAMPLES,
                    "other_data": [str(f) for f in other_data]})
    print(f"\nAttack F1, A2B against each baseline (paired bootstrap over "
          f"{ATTACK_BLOCK_FRAMES}-frame blocks, {BOOTSTRAP_RESAMPLES} draws)")
    print(format_table(rows))
    return [out / f"{ATTACK_F1_STEM}.md", out / f"{ATTACK_F1_STEM}.json"]


def run(args: argparse.Namespace) -> int:
    if args.bach_violin is not None:
        return run_sources(args)
    return run_a2b(args)


def _checkpoint_options(options: list[str]) -> dict[str, Path]:
    """``PIECE=PATH`` options -> {piece: path}; one-line errors for a bad one."""
    from violinist.models.errors import ViolinistError

    out: dict[str, Path] = {}
    for option in options:
        piece, sep, path = option.partition("=")
        if not sep or not piece or not path:
            raise ViolinistError(f"--a2b-checkpoint wants PIECE=PATH, got {option!r}")
        if piece in out:
            raise ViolinistError(f"--a2b-checkpoint gives {piece!r} twice")
        if not Path(path).is_file():
            raise ViolinistError(f"--a2b-checkpoint {piece}: no file at {path}")
        out[piece] = Path(path)
    return out


def _truth_player(which: str, recording):
    """The ground truth's (PerformerStyle, seed) for ``recording``: None (the default style,
    seed 0) or those ``synth --bach-violin --same-body`` plays it with."""
    if which == "default":
        return None
    from violinist.synth_dataset import recording_seed, recording_style

    return recording_style(recording, seed=0, same_body=True), recording_seed(recording, 0)


def run_sources(args: argparse.Namespace) -> int:
    """``evaluate --bach-violin``: the motion-source tables (see the module's docstring)."""
    import torch

    from violinist import assets
    from violinist.models.datasets import bach_clean_summary, bach_left_out, load_bach_violin
    from violinist.models.errors import DatasetError, ViolinistError
    from violinist.models.tables import format_table, write_table
    from violinist import evaluation as ev
    from violinist import motion_evaluation as me
    from violinist import notes_sources
    from violinist import unseen_scores

    torch.set_num_threads(1)
    if args.max_seconds is not None and not args.max_seconds > 0:
        raise ViolinistError(f"--max-seconds must be positive, got {args.max_seconds}")
    checkpoints = _checkpoint_options(args.a2b_checkpoint)
    recordings = load_bach_violin(args.bach_violin)
    left_out = bach_left_out(args.bach_violin)
    print(f"{args.bach_violin}, {bach_clean_summary(recordings, left_out)}")
    names = [r.name for r in recordings]
    unknown = sorted(set(args.recording) - set(names))
    if unknown:
        raise DatasetError(f"{args.bach_violin} has no recording {', '.join(unknown)} "
                           f"(recordings: {', '.join(names)})")
    pieces = {r.piece for r in recordings}
    stray = sorted(set(checkpoints) - pieces)
    if stray:
        raise DatasetError(f"--a2b-checkpoint names pieces that are not in {args.bach_violin}: "
                           f"{', '.join(stray)}")
    aligned = recordings  # with the unreadable ones: their pieces are not unseen music
    recordings, unreadable = _readable(recordings)
    for name, reason in unreadable.items():
        if name in args.recording:
            raise DatasetError(reason)
        print(f"left out: {reason}")
    if len(recordings) < 2:
        kind = "aligned recording whose audio opens" if unreadable else "aligned recording"
        raise DatasetError(f"{args.bach_violin} holds {len(recordings)} {kind}: "
                           "holding one out needs another to tune on")
    cache = args.cache if args.cache is not None else NOTES_CACHE
    out = args.out / NOTES_SUBDIR
    policy_path = args.policy if args.policy is not None else assets.DDPG_CHECKPOINT
    policy = policy_path if policy_path.is_file() else None
    if policy is None:
        print(f"no DDPG policy at {policy_path}: the refined rows are left out")
    players = {r.name: player for r in recordings
               if (player := _truth_player(args.truth_style, r)) is not None}
    transcriber, aligner = notes_sources.transcriber(cache), notes_sources.aligner(cache)
    config = me.RunConfig(
        a2b_checkpoints=checkpoints, a2b_default=(args.checkpoint if args.checkpoint is not None
                                                   else assets.A2B_CHECKPOINT), policy=policy,
        transcriber=transcriber, aligner=aligner, truth_players=players, cache_dir=cache,
        max_seconds=args.max_seconds, progress=not args.no_progress)
    stats, meta, motions = me.evaluate_recordings(recordings, config,
                                                  held_out=args.recording or None)
    meta.update({"bach_violin": str(args.bach_violin), "truth_style": args.truth_style,
                 "max_seconds": args.max_seconds, "columns": list(me.COLUMNS),
                 "left_out_recordings": unreadable})
    written = []
    for name, rows in stats.items():
        table = {row: me.table_row(s) for row, s in rows.items()}
        info = meta["recordings"][name]
        written += write_table(table, out, name, {**meta, "recording": name, **info,
                                                     "recordings": None}, me.COLUMNS)
        print(f"\n{name} held out ({info['frames']} frames)")
        for source, row in (("transcription", "notes"), ("alignment", "score")):
            if isinstance(info.get(source), dict) and "left_out" in info[source]:
                print(f"no {row} row: {info[source]['left_out']}")
        print(format_table(table, me.COLUMNS))
    if len(stats) > 1:
        summary = me.summary_rows(stats)
        written += write_table(summary, out, SUMMARY_STEM, meta, me.COLUMNS)
        print(f"\nSummary over {len(stats)} held-out recordings (rows not held out left out)")
        print(format_table(summary, me.COLUMNS))
    from violinist.sim.body import load_model

    fingers = me.finger_rows(motions, load_model())
    written += write_table(fingers, out, FINGERS_STEM, meta, me.FINGER_COLUMNS)
    print("\nThe planned stopping fingertip against its stopping point, every stopped frame")
    print(format_table(fingers, me.FINGER_COLUMNS))
    frames = [meta["recordings"][r.name]["frames"] for r in recordings if r.name in stats]
    timing = notes_sources.timing_sensitivity_rows([r for r in recordings if r.name in stats],
                                                   frames)
    written += write_table(timing, out, TIMING_STEM, meta, TIMING_COLUMNS)
    print("\nThe bowing plan of the real notes with their onsets jittered, against the real notes "
          "(what timing alone costs the notes rows)")
    print(format_table(timing, TIMING_COLUMNS))
    scores = ([] if args.no_unseen_scores
              else unseen_scores.unseen_scores(args.bach_violin, aligned))
    if scores:
        skipped: list[str] = []
        unseen = unseen_scores.unseen_rows(scores, max_seconds=args.max_seconds, policy=policy,
                                           refine=policy is not None, skipped=skipped)
        for line in skipped:
            print(f"unseen score left out: {line}")
        written += write_table(unseen, out, UNSEEN_STEM, {**meta, "unseen_skipped": skipped},
                               unseen_scores.COLUMNS)
        print(f"\nThe body on the scores without an aligned recording "
              f"({', '.join(p.stem for p in scores)}): nothing was tuned on them")
        print(format_table(unseen, unseen_scores.COLUMNS))
    if not args.no_figure:
        for name, rows in motions.items():
            shown = {"ground truth": rows["ground truth"].joints}
            shown.update({row: rows[row].joints for row in me.FIGURE_ROWS if row in rows})
            written.append(ev.figure_one(shown, out / f"figure1_{name}.png"))
    print("wrote " + ", ".join(str(p) for p in written))
    return 0


def _readable(recordings: list) -> tuple[list, dict[str, str]]:
    """The recordings whose audio opens (:func:`violinist.models.features.probe_audio`), and for
    each of the others its one-line reason: a folder's unreadable recording is left out, not
    fatal."""
    from violinist.models.errors import AudioError
    from violinist.models.features import probe_audio

    kept, unreadable = [], {}
    for recording in recordings:
        try:
            probe_audio(recording.audio_path)
        except AudioError as error:
            unreadable[recording.name] = f"{recording.name}: {error}"
            continue
        kept.append(recording)
    return kept, unreadable


def run_a2b(args: argparse.Namespace) -> int:
    """``evaluate --data``: the A2B tables (see the module's docstring)."""
    import torch

    from violinist import assets
    from violinist.models.a2b import load_checkpoint
    from violinist.models.errors import DatasetError
    from violinist.models.io import staging_folder
    from violinist.models.tables import format_table, write_table
    from violinist import evaluation as ev
    from violinist.commands.train_a2b import FEATURE_CACHE

    torch.set_num_threads(1)
    checkpoint = args.checkpoint if args.checkpoint is not None else assets.A2B_CHECKPOINT
    policy_path = args.policy if args.policy is not None else assets.DDPG_CHECKPOINT
    model, manifest = load_checkpoint(checkpoint)
    piece = args.piece or manifest.get("held_out_piece")
    if not piece or not isinstance(piece, str):
        raise DatasetError(f"{checkpoint} names no held-out piece: give --piece P")
    cache = args.cache if args.cache is not None else FEATURE_CACHE
    takes, annotations = load_takes(args.data, cache)
    held = [t for t in takes if t.piece == piece]
    if not held:
        pieces = sorted({t.piece for t in takes})
        raise DatasetError(f"{args.data} holds no take of {piece!r} (pieces: {', '.join(pieces)})")
    data = manifest.get("data")
    trained = data.get("train_pieces") if isinstance(data, dict) else None
    trained_on = {str(p) for p in trained} if isinstance(trained, list) else set()
    if piece in trained_on:
        raise DatasetError(f"{checkpoint} was trained on {piece!r}: not a held-out piece")
    other = ev.pick_other(takes, piece)

    # Every table and picture is written into a hidden folder inside --out and moved in at
    # the end: an interrupted or failed run leaves --out as it was.
    with staging_folder(args.out) as out:
        rows, predictions = ev.a2b_rows(model, held, other)
        meta = {"piece": piece, "takes": [t.name for t in held],
                "frames": [len(t.joints) for t in held],
                "other_piece": other.piece, "other_take": other.name,
                "checkpoint": str(checkpoint), "data": str(args.data)}
        table = ev.labelled(rows)
        write_table(table, out, A2B_STEM, meta)
        first = held[0]
        ev.plot_right_wrist(predictions[first.name], first.joints, out / WRIST_PLOT,
                            title=f"right wrist, {first.name}")

        frames = sum(len(t.joints) for t in held)
        print(f"A2B on {piece} ({len(held)} take(s), {frames} frames; "
              f"other audio: {other.name})")
        print(format_table(table))

        written = [out / f"{A2B_STEM}.md", out / f"{A2B_STEM}.json", out / WRIST_PLOT]
        written += _attack_f1_table(model, held, takes, args.other_data, cache, predictions,
                                    out, meta)
        if model.bow_change_head is not None:
            written += _bow_change_table(model, held, predictions, out, meta)
        if not args.no_refiners:
            if args.seed_table_only:
                pass
            elif not policy_path.is_file():
                print(f"no DDPG policy at {policy_path}: refiner table left out")
            else:
                from violinist.policies.rollout import load_refiner, refine_right_arm

                policy = load_refiner(policy_path)
                gt_rows = {}
                for take in held:
                    qpos = annotations.get(take.name, {}).get("qpos")
                    gt_rows[take.name] = ev.ground_truth_row(
                        take.joints, qpos=None if qpos is None else qpos[:len(take.joints)])
                refined = ev.refiner_rows(held, predictions, policy, gt_rows)
                write_table(refined, out, REFINER_STEM, {**meta, "policy": str(policy_path)})
                print(f"\nRefiners on {piece}")
                print(format_table(refined))
                ddpg = refine_right_arm(predictions[first.name], policy).skeleton
                ev.figure_one({"ground truth": first.joints, "A2B": predictions[first.name],
                               "A2B + DDPG": ddpg}, out / FIGURE)
                written += [out / f"{REFINER_STEM}.md", out / f"{REFINER_STEM}.json",
                            out / FIGURE]
            written += _seed_table(args, policy_path, held, predictions, meta, out)
    written = [args.out / p.name for p in written]
    print("wrote " + ", ".join(str(p) for p in written))
    return 0


def _seed_table(args: argparse.Namespace, policy_path: Path, held, predictions, meta: dict,
                out: Path) -> list[Path]:
    """The seed refiner's table (printed and written) when its policy is there: raw A2B, A2B
    one frame late, the tracking DDPG (``policy_path``, when there), the seed DDPG open and
    closed loop, IK, written into ``out``; returns the files written."""
    from violinist import assets
    from violinist.models.errors import DatasetError
    from violinist.models.tables import format_table, write_table
    from violinist.policies.rollout import load_refiner
    from violinist.policies.seed_refiner import load_seed_refiner
    from violinist.seed_table import seed_refiner_rows

    seed_path = args.seed_policy if args.seed_policy is not None else assets.SEED_CHECKPOINT
    if not seed_path.is_file():
        print(f"no seed policy at {seed_path}: seed table left out")
        return []
    seed = load_seed_refiner(seed_path)
    piece = held[0].piece
    trained_on = set(((seed.manifest.get("data") or {}).get("performer") or {})
                     .get("train_pieces") or ())
    if piece in trained_on:
        raise DatasetError(f"{seed_path} was trained on {piece!r}: not a held-out piece")
    tracking = load_refiner(policy_path) if policy_path.is_file() else None
    pieces = [(t.name, t.joints, predictions[t.name]) for t in held]
    rows = seed_refiner_rows(pieces, tracking, seed)
    write_table(rows, out, SEED_STEM,
                {**meta, "seed_policy": str(seed_path),
                 "policy": str(policy_path) if tracking is not None else None})
    print(f"\nThe seed's DDPG on {piece} (errors to the ground truth)")
    print(format_table(rows))
    return [out / f"{SEED_STEM}.md", out / f"{SEED_STEM}.json"]
