"""Every motion source side by side on a held-out recording: A2B, A2B + DDPG, notes ->
performer (with and without DDPG), score -> performer + DDPG and the oracle (the recording's
true aligned notes through the same path), each scored against the ground truth.

The ground truth of a recording is the score-informed performer's motion for its real aligned
notes (:func:`ground_truth`); there is no motion capture. Each source's output is a
:class:`SourceMotion` on the shipped body; :func:`motion_stats` measures it against the truth
(the raw counts, so that recordings pool exactly); :func:`table_row` turns stats (one
recording's, or several pooled by :func:`pool_stats`) into a table row of :data:`COLUMNS`.

Columns, and the choices made where the definitions leave room:

- transcription onset F1 and note F1 (onset within 50 ms and the same pitch, offsets ignored;
  mir_eval, :func:`violinist.models.metrics.transcription_scores`) of the notes a source plays
  against the recording's aligned notes, beside the same notes shifted in time
  (:func:`violinist.models.metrics.shifted_transcription_scores`);
- stroke-start F1 of the source's bowing plan against the truth's, events paired one-to-one
  within +-1 and +-3 frames, beside its shifted control;
- Kao & Su's bowing-attack F1 of the right wrist at +-1 and +-3 frames, beside its own motion
  shifted in time, with the 95 % paired block-bootstrap interval of the difference
  (:func:`violinist.models.metrics.paired_bootstrap_f1`);
- string agreement: share of the truth's sounding frames where the source bows exactly the
  truth's set of strings (a double stop needs both); stopped-pitch agreement: share of them
  where the source's top sounding pitch is the truth's; each beside its shifted control;
- L1 (m) to the truth's skeleton; right-wrist range-of-motion ratio; the largest std of the
  right upper arm's and forearm's lengths (mm); joint-limit violations (joint-frames more
  than 1 degree past a range); bow on string (share of the frames the source sounds (its
  plan's; a source without a plan, the truth's) in which the hair touches every string it
  means to bow); penetration frames (a body part, the bow hand's fingers included, more than
  5 mm inside another; :func:`violinist.sim.checks.penetration_pairs`).
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from violinist.models.errors import ViolinistError
from violinist.models.metrics import (attack_counts, bone_length_std, event_counts,
                                      event_f1_from_counts, f1_from_counts, l1, paired_bootstrap_f1,
                                      pitch_agreement, range_of_motion_ratio, shifted_event_counts,
                                      shifted_transcription_scores, string_agreement,
                                      transcription_scores)
from violinist.models.notes import Note, notes_to_array
from violinist.models.skeleton import FPS

A2B_ROW = "A2B"
A2B_DDPG_ROW = "A2B + DDPG"
NOTES_ROW = "notes -> performer"
NOTES_DDPG_ROW = "notes -> performer + DDPG"
SCORE_DDPG_ROW = "score -> performer + DDPG"
ORACLE_ROW = "oracle: true notes -> performer + DDPG"
ROWS = (A2B_ROW, A2B_DDPG_ROW, NOTES_ROW, NOTES_DDPG_ROW, SCORE_DDPG_ROW, ORACLE_ROW)
"""Rows of a recording's table, in order (rows a run cannot make are left out)."""
FIGURE_ROWS = (A2B_DDPG_ROW, NOTES_DDPG_ROW, SCORE_DDPG_ROW, ORACLE_ROW)
"""Rows drawn in the Figure-1 render under the ground truth."""
NOT_HELD_OUT = " (not held out)"
"""Suffix of a row whose model was trained on the recording's piece; such rows never enter
the summary."""

STROKE_TOLERANCES = (1, 3)
"""Frames within which stroke starts and bowing attacks pair (+-1 and +-3 frames at 30 fps)."""
PENETRATION_COUNT_DEPTH_M = 0.005
"""A frame counts in the penetration column when a body part is more than this inside another."""
CACHE_VERSION = 23
"""Bump when what a cached motion holds, or how it is made, changes (2: the right arm keeps
clear of the violin; 3: the left hand's fingers, and the fingering the motion carries; 4: the
bow placement keeps the bow and the hand clear of it, and the bow stays within the arm's
reach at the frog; 5: only the frog end of the hair is taken up for that reach; 6: the bow
placement keeps the bow hand's fingers clear too; 7: the violin held further left and lower,
the left arm, fingers and thumb placed together clear of it, the bow placement told the
plan's double stops; 8: a stop short of its note gets more iterations, the fingerboard a
cambered mesh; 9: a chord's lower stopped notes fingered; 10: a chord's fingers chosen
together; 11 and 12: the a2b source's left fingers kept out of the violin; 13: the IK's and
the bow placement's steps solved by LAPACK directly, which rounds differently, 1e-8 rad at
most; 14: the bow placement reaches with the arm where the hand's joints fall short, and bows
at the style's distance from the bridge; 15: the policy's actuator targets smoothed over 5
frames and the arm driven through them again; 16: the bow hand's fingers flex with the
stroke and turn the bow, its thumb following; 17: the a2b source's left hand turns about the
wrist where its fingers alone leave a phalanx inside the violin; 18: the bow hand's fingers
set before the frame's string is chosen; 19: the a2b source's left fingertips weigh less
against their clearance; 20: the left hand placed over the middle of a double stop's or a
chord's stopped strings; 21: the left thumb moved by each frame's IK, held weakly at the
table's thumb tip; 22: a left-hand frame still inside the violin solved again from the posture
table's pose; 23: the left table's thumb drawn to the neck's heel in the middle positions)."""


@dataclass(frozen=True, eq=False)
class SourceMotion:
    """What one motion source made of a recording, T frames on the shipped body.

    ``qpos`` (T, nq) body poses; ``joints`` (T, 15, 3) m read from them; ``string`` (T,) the
    string the motion bows (index 0-3 into ``violinist.sim.bow.STRINGS``, the lower one of a double
    stop, -1 none) and ``double_stop`` (T,) bool; ``sounding`` (T,) bool, the frames its plan
    sounds (None: no plan, e.g. A2B); ``stroke_starts`` (S,) the first frame of each stroke of
    its plan (None: no plan); ``pitch`` (T,) the top MIDI pitch it stops, 0 in rests (None:
    the left hand follows no pitch); ``notes`` the notes it plays (None: it plays no notes);
    ``fingering`` (T, 12) its plan's stopping notes, per frame finger, string and place of the
    left-hand note, then of a double stop's or a chord's other notes
    (:func:`violinist.sim.checks.plan_stops`; None: no plan).
    """

    qpos: np.ndarray
    joints: np.ndarray
    string: np.ndarray
    double_stop: np.ndarray
    sounding: np.ndarray | None = None
    stroke_starts: np.ndarray | None = None
    pitch: np.ndarray | None = None
    notes: tuple[Note, ...] | None = None
    fingering: np.ndarray | None = None

    @property
    def frames(self) -> int:
        return int(len(self.qpos))

    def save(self, path: Path) -> None:
        """Write to ``path`` (.npz), atomically."""
        from violinist.models.io import atomic_path

        arrays: dict[str, np.ndarray] = {"qpos": self.qpos, "joints": self.joints,
                                         "string": self.string, "double_stop": self.double_stop}
        for key in ("sounding", "stroke_starts", "pitch", "fingering"):
            if getattr(self, key) is not None:
                arrays[key] = np.asarray(getattr(self, key))
        if self.notes is not None:
            arrays["notes"] = notes_to_array(list(self.notes)).reshape(-1, 4)
        path.parent.mkdir(parents=True, exist_ok=True)
        with atomic_path(path) as tmp:
            with open(tmp, "wb") as handle:
                np.savez(handle, **arrays)

    @classmethod
    def load(cls, path: Path) -> "SourceMotion":
        """Read a file written by :meth:`save`."""
        from violinist.models.notes import notes_from_array

        with np.load(path) as data:
            stored = {key: data[key] for key in data.files}
        notes = stored.pop("notes", None)
        return cls(**stored, notes=None if notes is None else tuple(notes_from_array(notes)))


def from_performance(performance: Any, notes: Sequence[Note] | None = None,
                     qpos: np.ndarray | None = None, joints: np.ndarray | None = None
                     ) -> SourceMotion:
    """A :class:`violinist.sim.performer.Performance` as a SourceMotion: its plan's strings,
    sounding frames, stroke starts and pitches; ``qpos`` and ``joints`` replace its own (e.g. after
    refinement)."""
    from violinist.sim.checks import plan_stops

    plan = performance.plan
    return SourceMotion(
        qpos=np.asarray(performance.qpos if qpos is None else qpos, np.float64),
        joints=np.asarray(performance.skeleton.joints if joints is None else joints, np.float32),
        string=np.asarray(plan.string_index, np.int64),
        double_stop=np.asarray(plan.double_stop, bool),
        sounding=np.asarray(plan.sounding, bool),
        stroke_starts=np.asarray(plan.stroke_start_frames, np.int64),
        pitch=np.asarray(plan.pitch, np.int64),
        notes=None if notes is None else tuple(notes),
        fingering=np.stack([np.asarray(a, np.float64) for stop in plan_stops(plan)
                            for a in stop], axis=1))


# --------------------------------------------------------------------------- making motion


def ground_truth(notes: Sequence[Note], frames: int, style: Any = None, *, seed: int = 0
                 ) -> SourceMotion:
    """The performer's motion (``style``, default ``PerformerStyle()``) for a recording's
    aligned ``notes``, ``frames`` long: the ground truth of every row."""
    from violinist.sim.performer import PerformerStyle, perform

    performance = perform(list(notes), style or PerformerStyle(), seed=seed, num_frames=frames)
    return from_performance(performance, notes)


def notes_motion(pipeline: Any, notes: Sequence[Note], audio: np.ndarray) -> SourceMotion:
    """A notes-source :class:`violinist.pipeline.Pipeline` (refined or not) playing ``notes``
    over mono samples ``audio`` -> SourceMotion: the body's poses and the plan's strings,
    sounding frames, stroke starts and pitches (a violinist resting when there are no
    notes)."""
    analysis = pipeline.analyse_samples(audio, notes=list(notes))
    joints = np.asarray(analysis.skeleton.joints, np.float32)
    if analysis.performance is not None:
        return from_performance(analysis.performance, analysis.notes, qpos=analysis.qpos,
                                joints=joints)
    T = analysis.frames
    return SourceMotion(qpos=np.asarray(analysis.qpos, np.float64), joints=joints,
                        string=np.full(T, -1, np.int64), double_stop=np.zeros(T, bool),
                        sounding=np.zeros(T, bool), stroke_starts=np.zeros(0, np.int64),
                        pitch=np.zeros(T, np.int64), notes=())


def a2b_motions(pipeline: Any, audio: np.ndarray) -> dict[bool, SourceMotion]:
    """An a2b-source :class:`violinist.pipeline.Pipeline` on mono samples -> {refined:
    SourceMotion}: A2B + DDPG under True when the pipeline refines, A2B on the body (IK, bow
    placed) under False when it does not or when it compares; the body's poses and the string
    the bow placement chose, no plan."""
    analysis = pipeline.analyse_samples(audio)
    body = pipeline.body

    def motion(qpos: np.ndarray, string: np.ndarray) -> SourceMotion:
        return SourceMotion(qpos=np.asarray(qpos, np.float64),
                            joints=np.asarray(body.skeleton_sequence(qpos), np.float32),
                            string=np.asarray(string, np.int64),
                            double_stop=np.zeros(len(qpos), dtype=bool))

    out = {analysis.refined: motion(analysis.qpos, analysis.bow_string)}
    if analysis.compare is not None:
        out[analysis.compare.refined] = motion(analysis.compare.qpos, analysis.compare.bow_string)
    return out


def content_key(*parts: Any) -> str:
    """A hex digest of ``parts`` (arrays, notes, paths' contents, JSON-able values): the cache
    key of a motion made from them."""
    digest = hashlib.sha256(f"v{CACHE_VERSION}".encode())
    for part in parts:
        if isinstance(part, Path):
            digest.update(hashlib.sha256(part.read_bytes()).digest())
        elif isinstance(part, np.ndarray):
            digest.update(str(part.dtype).encode() + str(part.shape).encode())
            digest.update(np.ascontiguousarray(part).tobytes())
        elif isinstance(part, (list, tuple)) and part and isinstance(part[0], Note):
            digest.update(notes_to_array(list(part)).tobytes())
            digest.update(np.array([n.slur for n in part], np.int64).tobytes())
        else:
            digest.update(json.dumps(part, sort_keys=True, default=repr).encode())
        digest.update(b"|")
    return digest.hexdigest()[:32]


def cached(cache_dir: Path | None, key: str, make: Callable[[], SourceMotion]) -> SourceMotion:
    """The motion stored under ``key`` in ``cache_dir``, else ``make()`` (then stored)."""
    if cache_dir is None:
        return make()
    path = Path(cache_dir) / f"{key}.npz"
    if path.is_file():
        try:
            return SourceMotion.load(path)
        except (OSError, ValueError, KeyError, TypeError):
            pass  # a damaged entry is made again
    motion = make()
    motion.save(path)
    return motion


# --------------------------------------------------------------------------- measuring


def motion_stats(motion: SourceMotion, truth: SourceMotion, model: Any, *,
                 offsets: Sequence[int] | None = None) -> dict[str, Any]:
    """The raw measurements of ``motion`` against ``truth`` (same T; ``truth`` must have a
    plan) on the body ``model``: counts and frame-weighted values that :func:`pool_stats`
    can pool; see the module's docstring for each column."""
    from violinist.evaluation import shift_offsets

    T = truth.frames
    if motion.frames != T:
        raise ViolinistError(f"the motion has {motion.frames} frames, the truth {T}")
    if truth.sounding is None or truth.stroke_starts is None or truth.pitch is None:
        raise ViolinistError("the ground truth must carry its plan")
    offsets = list(offsets if offsets is not None else shift_offsets(T))
    sounding = truth.sounding
    stats: dict[str, Any] = {"frames": T, "sounding": int(sounding.sum())}

    if motion.notes is not None and truth.notes is not None:
        stats["transcription"] = transcription_scores(list(motion.notes), list(truth.notes))
        stats["transcription_shifted"] = shifted_transcription_scores(list(motion.notes),
                                                                      list(truth.notes))
    for tol in STROKE_TOLERANCES:
        if motion.stroke_starts is not None:
            stats[f"strokes_{tol}"] = event_counts(motion.stroke_starts, truth.stroke_starts, tol)
            stats[f"strokes_{tol}_shifted"] = shifted_event_counts(
                motion.stroke_starts, truth.stroke_starts, T, offsets, tol)
        pred, gt = motion.joints, truth.joints
        stats[f"attacks_{tol}"] = attack_counts(pred, gt, tolerance=tol)
        stats[f"attacks_{tol}_shifted"] = np.mean(
            [attack_counts(np.roll(pred, k, axis=0), gt, tolerance=tol) for k in offsets], axis=0)

    def strings(shift: int) -> float:
        return string_agreement(np.roll(motion.string, shift), np.roll(motion.double_stop, shift),
                                truth.string, truth.double_stop, sounding)

    stats["string"] = strings(0)
    stats["string_shifted"] = float(np.mean([strings(k) for k in offsets]))
    if motion.pitch is not None:
        stats["pitch"] = pitch_agreement(motion.pitch, truth.pitch, sounding)
        stats["pitch_shifted"] = float(np.mean(
            [pitch_agreement(np.roll(motion.pitch, k), truth.pitch, sounding) for k in offsets]))

    stats["l1"] = l1(motion.joints, truth.joints)
    stats["rom_ratio"] = range_of_motion_ratio(motion.joints, truth.joints)
    stats.update(body_stats(motion, model, sounding=sounding))
    return stats


def body_stats(motion: SourceMotion, model: Any, *, sounding: np.ndarray | None = None
               ) -> dict[str, Any]:
    """What ``motion``'s body does, with no truth: ``bone_std_mm`` (the right arm's largest
    bone-length s.d., mm), ``limit_violations``, ``bow_sounding`` and ``bow_on_string`` (the
    share of the motion's own sounding frames, else ``sounding``'s, whose hair touches the
    strings it plans), ``penetration_frames`` (deeper than
    :data:`PENETRATION_COUNT_DEPTH_M`)."""
    from violinist.models.skeleton import RIGHT_LIMB_BONES as RIGHT_ARM_BONES
    from violinist.sim.checks import kinematic_report
    from violinist.sim.performer import string_names

    own = motion.sounding if motion.sounding is not None else sounding
    if own is None:
        raise ViolinistError("a motion without a plan needs the frames it sounds")
    names = string_names(np.where(own, motion.string, -1), motion.double_stop & own)
    report = kinematic_report(model, motion.qpos, string=names, sounding=own,
                              penetration_depth=PENETRATION_COUNT_DEPTH_M)
    return {"bone_std_mm": 1000.0 * float(
                np.max(bone_length_std(motion.joints)[list(RIGHT_ARM_BONES)])),
            "limit_violations": int(report["limit_violations"]),
            "bow_sounding": int(report["sounding_frames"]),
            "bow_on_string": float(report["contact_ratio"]),
            "penetration_frames": int(report["penetration_frames"])}


_FRAME_WEIGHTED = ("l1", "rom_ratio")
_SOUNDING_WEIGHTED = ("string", "string_shifted", "pitch", "pitch_shifted")
_SUMMED = ("limit_violations", "penetration_frames")


def pool_stats(items: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """Stats of several recordings as one: counts summed (F1s recomputed from them, the
    attack blocks of every recording resampled together), L1 and ROM ratio frame-weighted,
    agreements weighted by the truth's sounding frames, bow on string by the source's, the
    bone std the largest, violations and penetration frames summed; the transcription F1s
    frame-weighted. A key only some recordings have is left out."""
    if not items:
        raise ViolinistError("no stats to pool")
    keys = set(items[0])
    for item in items[1:]:
        keys &= set(item)
    frames = np.array([it["frames"] for it in items], np.float64)
    sounding = np.array([it["sounding"] for it in items], np.float64)
    out: dict[str, Any] = {"frames": int(frames.sum()), "sounding": int(sounding.sum())}
    for key in keys - {"frames", "sounding"}:
        values = [it[key] for it in items]
        if key.startswith("attacks_"):
            out[key] = np.concatenate(values, axis=0)
        elif key.startswith("strokes_"):
            out[key] = np.sum(values, axis=0)
        elif key.startswith("transcription"):
            out[key] = {k: float(np.average([v[k] for v in values], weights=frames))
                        for k in values[0]}
        elif key in _FRAME_WEIGHTED:
            out[key] = float(np.average(values, weights=frames))
        elif key in _SOUNDING_WEIGHTED:
            out[key] = float(np.average(values, weights=np.maximum(sounding, 1e-12)))
        elif key == "bow_on_string":
            weights = np.array([it["bow_sounding"] for it in items], np.float64)
            out[key] = float(np.average(values, weights=np.maximum(weights, 1e-12)))
        elif key == "bone_std_mm":
            out[key] = float(np.max(values))
        elif key in _SUMMED or key == "bow_sounding":
            out[key] = int(np.sum(values))
    return out


COLUMNS: tuple[str, ...] = (
    "onset F1", "onset F1 shifted", "note F1", "note F1 shifted",
    "stroke F1 +-1", "stroke F1 +-1 shifted", "stroke F1 +-3", "stroke F1 +-3 shifted",
    "attack F1 +-1", "attack F1 +-1 shifted", "+-1 minus shifted", "+-1 95% low",
    "+-1 95% high",
    "attack F1 +-3", "attack F1 +-3 shifted", "+-3 minus shifted", "+-3 95% low",
    "+-3 95% high",
    "string agr.", "string agr. shifted", "pitch agr.", "pitch agr. shifted",
    "L1 (m)", "ROM ratio", "R-arm bone std (mm)", "limit viol.", "bow on string",
    "penetration frames (>5 mm)",
)
"""Columns of a motion-source table, in order; a row lacks those its source cannot have
(A2B has no notes, no plan and no pitch)."""


def table_row(stats: Mapping[str, Any], *, seed: int = 0) -> dict[str, float]:
    """One table row (:data:`COLUMNS`) from :func:`motion_stats` or :func:`pool_stats`."""
    row: dict[str, float] = {}
    if "transcription" in stats:
        scores, shifted = stats["transcription"], stats["transcription_shifted"]
        row.update({"onset F1": scores["onset_f1"], "onset F1 shifted": shifted["onset_f1"],
                    "note F1": scores["note_f1"], "note F1 shifted": shifted["note_f1"]})
    for tol in STROKE_TOLERANCES:
        if f"strokes_{tol}" in stats:
            row[f"stroke F1 +-{tol}"] = event_f1_from_counts(stats[f"strokes_{tol}"])
            row[f"stroke F1 +-{tol} shifted"] = event_f1_from_counts(
                stats[f"strokes_{tol}_shifted"])
    for tol in STROKE_TOLERANCES:
        own, shifted = stats[f"attacks_{tol}"], stats[f"attacks_{tol}_shifted"]
        test = paired_bootstrap_f1(own, shifted, seed=seed)
        row.update({f"attack F1 +-{tol}": float(f1_from_counts(own.sum(0))),
                    f"attack F1 +-{tol} shifted": float(f1_from_counts(shifted.sum(0))),
                    f"+-{tol} minus shifted": test["difference"],
                    f"+-{tol} 95% low": test["low"], f"+-{tol} 95% high": test["high"]})
    row["string agr."] = stats["string"]
    row["string agr. shifted"] = stats["string_shifted"]
    if "pitch" in stats:
        row["pitch agr."] = stats["pitch"]
        row["pitch agr. shifted"] = stats["pitch_shifted"]
    row.update({"L1 (m)": stats["l1"], "ROM ratio": stats["rom_ratio"],
                "R-arm bone std (mm)": stats["bone_std_mm"],
                "limit viol.": float(stats["limit_violations"]),
                "bow on string": stats["bow_on_string"],
                "penetration frames (>5 mm)": float(stats["penetration_frames"])})
    return {column: float(row[column]) for column in COLUMNS if column in row}


LEFT_PENETRATION_COLUMN = "left-hand penetr. frames (>5 mm)"
FINGER_COLUMNS: tuple[str, ...] = ("stops", "tip max (mm)", "tip p99 (mm)", "within 3 mm",
                                   LEFT_PENETRATION_COLUMN)
"""Columns of the fingers table (:func:`finger_rows`): ``stops`` counts each stopping finger
of each stopped frame (two in a double stop); the last counts the frames in which a left
finger or thumb phalanx is more than :data:`PENETRATION_COUNT_DEPTH_M` inside the violin,
the body or the other arm (a pad on the fingerboard or the neck allowed its flesh,
:func:`violinist.sim.checks.digit_penetration`): the left hand's share of the main tables'
penetration column, which counts both hands (:data:`violinist.sim.checks.DIGIT_PARTS`)."""


def finger_errors(motion: SourceMotion, model: Any) -> np.ndarray | None:
    """(stops,) m: each planned stopping fingertip's distance to its stopping point on the
    motion's own body poses (:func:`violinist.sim.checks.finger_stop_report`); None for a
    motion without a plan."""
    from violinist.sim.checks import finger_stop_report

    if motion.fingering is None or motion.sounding is None:
        return None
    f = motion.fingering
    stops = [(f[:, 3 * k].astype(np.int64), f[:, 3 * k + 1].astype(np.int64), f[:, 3 * k + 2])
             for k in range(f.shape[1] // 3)]
    return finger_stop_report(model, motion.qpos, motion.sounding, stops)["errors_m"]


def finger_rows(motions: Mapping[str, Mapping[str, SourceMotion]], model: Any
                ) -> dict[str, dict[str, float]]:
    """The fingers table: for every recording and every motion with a plan (the ground truth
    included), the stopped notes' fingertip distances (:func:`finger_errors`) as
    :data:`FINGER_COLUMNS`, and each row's pooled over the recordings (``all: ROW``)."""
    from violinist.sim.checks import digit_penetration, finger_error_summary

    rows: dict[str, dict[str, float]] = {}
    pooled: dict[str, list[np.ndarray]] = {}
    pooled_frames: dict[str, int] = {}
    for recording, made in motions.items():
        for name, motion in made.items():
            errors = finger_errors(motion, model)
            if errors is None:
                continue
            frames = digit_penetration(model, motion.qpos, ("left_arm",),
                                       penetration_depth=PENETRATION_COUNT_DEPTH_M)["frames"]
            rows[f"{recording}: {name}"] = _finger_row(errors, frames, finger_error_summary)
            pooled.setdefault(name, []).append(errors)
            pooled_frames[name] = pooled_frames.get(name, 0) + frames
    if len(motions) > 1:
        for name, parts in pooled.items():
            rows[f"all: {name}"] = _finger_row(np.concatenate(parts), pooled_frames[name],
                                               finger_error_summary)
    return rows


def _finger_row(errors: np.ndarray, penetration_frames: int, summary: Callable
                ) -> dict[str, float]:
    s = summary(errors)
    return {"stops": float(errors.size), "tip max (mm)": 1000.0 * s["max_m"],
            "tip p99 (mm)": 1000.0 * s["p99_m"], "within 3 mm": s["within_3mm"],
            LEFT_PENETRATION_COLUMN: float(penetration_frames)}


def summary_rows(per_recording: Mapping[str, Mapping[str, Mapping[str, Any]]]
                 ) -> dict[str, dict[str, float]]:
    """The summary table: for each row name held out on every recording where it appears,
    the pooled stats (:func:`pool_stats`) of all those recordings. ``per_recording`` maps
    recording -> row -> stats; rows marked :data:`NOT_HELD_OUT` are left out."""
    names: list[str] = []
    for rows in per_recording.values():
        names.extend(r for r in rows if r not in names and not r.endswith(NOT_HELD_OUT))
    out = {}
    for name in names:
        items = [rows[name] for rows in per_recording.values() if name in rows]
        label = name if len(items) == len(per_recording) else (
            f"{name} ({len(items)} of {len(per_recording)} recordings)")
        out[label] = table_row(pool_stats(items))
    return out


# --------------------------------------------------------------------------- the whole run


NotesSource = Callable[[Any, Sequence[Any], np.ndarray],
                      tuple[list[Note] | None, dict[str, Any]]]
"""``(held-out recording, the other recordings, its samples) -> (notes, what was done)``: how a
row gets its notes (a transcriber tuned on the other recordings; a score aligned to the audio);
None for notes leaves the row out for that recording."""


@dataclass(frozen=True)
class RunConfig:
    """What :func:`evaluate_recordings` runs.

    ``a2b_checkpoints`` maps a piece to the A2B checkpoint that held it out; ``a2b_default``
    (the shipped one) serves the pieces it held out, and the others marked
    :data:`NOT_HELD_OUT`; ``policy`` the DDPG policy file (None: no refined rows);
    ``transcriber`` and ``aligner`` give the notes and score rows (None: left out);
    ``truth_players`` maps a
    recording's name to its ground truth's (PerformerStyle, seed) (absent: the default style
    and ``seed``);
    ``cache_dir`` where motions are
    kept by content (None: no cache); ``max_seconds`` cuts every recording.
    """

    a2b_checkpoints: Mapping[str, Path]
    a2b_default: Path | None
    policy: Path | None
    transcriber: NotesSource | None = None
    aligner: NotesSource | None = None
    truth_players: Mapping[str, tuple[Any, int]] = field(default_factory=dict)
    seed: int = 0
    cache_dir: Path | None = None
    max_seconds: float | None = None
    progress: bool = True


def a2b_checkpoint_for(piece: str, config: RunConfig) -> tuple[Path | None, bool]:
    """The A2B checkpoint to evaluate ``piece`` with, and whether it held the piece out.

    A checkpoint given for the piece must not have trained on it (CheckpointError otherwise);
    without one, the default checkpoint serves, held out only if its manifest says it did not
    train on the piece."""
    from violinist.models.a2b import load_checkpoint
    from violinist.models.errors import CheckpointError

    given = config.a2b_checkpoints.get(piece)
    path = given if given is not None else config.a2b_default
    if path is None:
        return None, False
    _, manifest = load_checkpoint(path)
    trained = set((manifest.get("data") or {}).get("train_pieces") or ())
    if given is not None and piece in trained:
        raise CheckpointError(f"{path} was trained on {piece!r}: it cannot stand for the "
                              "held-out piece")
    held_out = piece not in trained and bool(trained or manifest.get("held_out_piece") == piece)
    return path, held_out


def _missing() -> SourceMotion:
    raise ViolinistError("a cached motion vanished while the evaluation ran")


def _cut_notes(notes: Sequence[Note], seconds: float) -> list[Note]:
    """The notes that start before ``seconds``, ending there at the latest (slurs kept)."""
    from dataclasses import replace

    return [replace(n, offset=min(n.offset, seconds)) for n in notes
            if n.onset < seconds and min(n.offset, seconds) > n.onset]


def evaluate_recordings(recordings: Sequence[Any], config: RunConfig,
                        held_out: Sequence[str] | None = None
                        ) -> tuple[dict[str, dict[str, dict[str, Any]]], dict[str, Any],
                                   dict[str, dict[str, SourceMotion]]]:
    """Every row of :data:`ROWS` on each recording held out in turn (the names in
    ``held_out``, default all; the other recordings are what the notes sources may tune on)
    -> (recording name -> row -> :func:`motion_stats`, meta, recording name -> row ->
    SourceMotion, with ``"ground truth"``)."""
    from tqdm import tqdm

    from violinist.models.features import SAMPLE_RATE, num_frames
    from violinist.sim.body import load_model
    from violinist.pipeline import AnimateOptions, Pipeline

    if len(recordings) < 1:
        raise ViolinistError("no recordings to evaluate")
    model = load_model()
    policy = None
    if config.policy is not None:
        from violinist.policies.rollout import load_refiner

        policy = load_refiner(config.policy)
    players: dict[bool, Any] = {}

    def play(notes: Sequence[Note], audio: np.ndarray, refine: bool) -> SourceMotion:
        if refine not in players:
            players[refine] = Pipeline(AnimateOptions(
                motion="notes", refine=refine, ddpg_checkpoint=config.policy,
                seed=config.seed, progress=False))
        return notes_motion(players[refine], notes, audio)
    policy_key = config.policy if config.policy is not None else None
    stats: dict[str, dict[str, dict[str, Any]]] = {}
    motions: dict[str, dict[str, SourceMotion]] = {}
    meta: dict[str, Any] = {"recordings": {}, "seed": config.seed,
                            "truth": "the performer's motion for the recording's aligned notes"}
    if config.policy is not None:
        meta["policy"] = str(config.policy)
        meta["policy_train_pieces"] = list(
            ((policy.manifest.get("data") or {}).get("performer") or {}).get("train_pieces")
            or ())
    names = [r.name for r in recordings]
    chosen = [r for r in recordings if held_out is None or r.name in held_out]
    if held_out is not None and len(chosen) != len(set(held_out)):
        raise ViolinistError(f"no recording named {sorted(set(held_out) - set(names))}")
    steps = len(chosen) * (2 + len(ROWS))
    bar = tqdm(total=steps, desc="evaluate", unit="step", disable=not config.progress)
    try:
        for recording in chosen:
            style, truth_seed = config.truth_players.get(recording.name, (None, config.seed))
            style_key = repr(style)
            others = [r for r in recordings if r.name != recording.name]
            bar.set_postfix_str(f"{recording.name}: audio")
            audio = recording.audio()
            notes = list(recording.notes)
            if config.max_seconds is not None:
                audio = audio[:int(round(config.max_seconds * SAMPLE_RATE))]
                notes = _cut_notes(notes, config.max_seconds)
            T = num_frames(len(audio))
            audio_key = content_key(recording.audio_path, recording.audio_offset, len(audio))
            bar.update()
            bar.set_postfix_str(f"{recording.name}: ground truth")
            truth = cached(config.cache_dir, content_key("truth", notes, T, style_key,
                                                         truth_seed),
                           lambda: ground_truth(notes, T, style, seed=truth_seed))
            bar.update()
            made: dict[str, SourceMotion] = {}
            info: dict[str, Any] = {"frames": T, "piece": recording.piece,
                                    "truth_style": style_key, "truth_seed": truth_seed,
                                    "tuned_on": [r.name for r in others],
                                    "tuning_semitones": recording.tuning_semitones}

            checkpoint, held_out = a2b_checkpoint_for(recording.piece, config)
            suffix = "" if held_out else NOT_HELD_OUT
            if checkpoint is not None:
                info["a2b_checkpoint"] = str(checkpoint)
                info["a2b_held_out"] = held_out
                bar.set_postfix_str(f"{recording.name}: A2B")
                refines = (False,) if policy is None else (False, True)
                keys = {r: content_key("a2b", r, checkpoint, policy_key if r else None,
                                       audio_key) for r in refines}
                paths = {r: None if config.cache_dir is None
                         else Path(config.cache_dir) / f"{keys[r]}.npz" for r in refines}
                if all(p is not None and p.is_file() for p in paths.values()):
                    ready = {r: cached(config.cache_dir, keys[r], _missing) for r in refines}
                else:
                    options = AnimateOptions(motion="a2b", refine=policy is not None,
                                             compare=policy is not None,
                                             a2b_checkpoint=checkpoint,
                                             ddpg_checkpoint=config.policy, progress=False)
                    ready = a2b_motions(Pipeline(options), audio)
                    for r in refines:
                        if paths[r] is not None:
                            ready[r].save(paths[r])
                for r, row in ((False, A2B_ROW), (True, A2B_DDPG_ROW)):
                    if r in ready:
                        made[row + suffix] = ready[r]
            bar.update(2)

            for row, source, refine, what in (
                    (NOTES_ROW, config.transcriber, False, "transcription"),
                    (NOTES_DDPG_ROW, config.transcriber, True, "transcription"),
                    (SCORE_DDPG_ROW, config.aligner, True, "alignment"),
                    (ORACLE_ROW, None, True, None)):
                bar.set_postfix_str(f"{recording.name}: {row}")
                if (what is not None and source is None) or (refine and policy is None):
                    bar.update()
                    continue
                if what is None:
                    played = notes
                elif f"{what}_notes" in info:
                    played = info.pop(f"{what}_notes")
                else:
                    played, done = source(recording, others, audio)
                    info[what] = done
                    if played is None:  # the source has nothing for this recording
                        bar.update()
                        continue
                    played = _cut_notes(played, T / FPS)
                    if row == NOTES_ROW:
                        info[f"{what}_notes"] = played  # the refined row plays them too
                key = content_key("notes", played, audio_key, refine and policy_key,
                                  config.seed)
                made[row] = cached(config.cache_dir, key, lambda: play(played, audio, refine))
                bar.update()
            info.pop("transcription_notes", None)
            stats[recording.name] = {row: motion_stats(m, truth, model) for row, m in made.items()}
            motions[recording.name] = {"ground truth": truth, **made}
            meta["recordings"][recording.name] = info
    finally:
        bar.close()
    return stats, meta, motions


__all__ = [
    "A2B_DDPG_ROW", "A2B_ROW", "CACHE_VERSION", "COLUMNS", "FIGURE_ROWS", "FINGER_COLUMNS",
    "LEFT_PENETRATION_COLUMN",
    "finger_errors", "finger_rows",
    "NotesSource", "RunConfig", "a2b_checkpoint_for", "evaluate_recordings",
    "NOTES_DDPG_ROW", "NOTES_ROW", "NOT_HELD_OUT", "ORACLE_ROW",
    "PENETRATION_COUNT_DEPTH_M", "ROWS", "SCORE_DDPG_ROW", "STROKE_TOLERANCES", "SourceMotion",
    "a2b_motions", "cached", "content_key", "from_performance", "ground_truth", "motion_stats",
    "notes_motion", "pool_stats", "summary_rows",
    "table_row",
]
