"""The whole job: a violin recording -> motion of the simulated violinist -> DDPG-refined
bowing arm -> bow on the string -> rendered video with the audio and skeleton exports.

Three motion sources (``AnimateOptions.motion``, T frames at 30 fps, T = n // 1470):

``notes`` (the default, :data:`DEFAULT_MOTION`)
  notes (transcribed from the recording, or given) -> ``violinist.sim.performer.perform``: the
  bowing plan, the left hand stopping the string at the heard pitch with vibrato, the bow on the
  planned string at the planned point, the torso's sway -> (T, nq) body poses.
``score``
  a score aligned to the recording (``violinist.models.alignment``), its notes played the same way.
``a2b``
  the seed's path: features (T, 28) -> A2B LSTM skeleton (T, 15, 3) -> body fitted by IK
  (its left fingers then kept out of the violin, beside the policy's rollout on long pieces).

Then, for every source:
  refine  -> the right arm's 7 joints replaced by the DDPG policy's simulated arm, driven
             toward the source's right shoulder, elbow and wrist (``--no-refine`` keeps the
             source's own arm; for notes and score the performer runs it right after the
             right arm's IK, beside the left hand's on long pieces, and it is timed in
             ``perform``)
  bow     -> the forearm and wrist joints (which do not move the wrist point) put the bow on
             the planned string (notes, score) or the nearest one (a2b)
  (violinist.sim.bow_placement) render  -> mp4 (H.264 + AAC) and a key-frame PNG; export -> .npz /
  .json / .bvh
"""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

import violinist.assets
from violinist.models.errors import ViolinistError
from violinist.models.io import check_output_path
from violinist.models.music import CONCERT_A4_HZ, tuning_semitones
from violinist.models.skeleton import SkeletonSequence
from violinist.sim.bowing_plan import OTHER_STOPS
from violinist.sim.render import DEFAULT_CAMERA, DEFAULT_PRESET  # the renderer's defaults

if TYPE_CHECKING:
    import mujoco

    from violinist.models.notes import Note
    from violinist.sim.performer import Performance, PerformerStyle

REFINERS = ("tracking", "seed")
"""``tracking``: the DDPG policy that follows its targets; ``seed``: the seed paper's DDPG,
applied to the targets' arm frame by frame (open loop,
:func:`violinist.policies.seed_refiner.generate_seed_arm`; its policy defaults to
``violinist.assets.SEED_CHECKPOINT``)."""
MOTION_SOURCES = ("notes", "score", "a2b")
"""Where the motion comes from: notes -> performer, aligned score -> performer, or A2B."""
DEFAULT_MOTION = "notes"
"""The motion source ``animate`` and ``demo`` use unless told otherwise: the one that measures
best on the held-out recordings (``violinist evaluate``)."""
RETARGET_STEPS = 2
"""IK iterations per frame when fitting the body to A2B: warm-started from the previous frame,
2 give the same poses as 20 to within 0.005 degrees on A2B output, 10x faster."""
STAGES = ("decode", "transcribe", "align", "perform", "features", "a2b", "retarget", "refine",
          "bow", "render")
PLAN_FIELDS = ("string", "double_stop", "bow_direction", "bow_position", "bow_speed",
               "sounding", "pitch", "finger_position", "left_string", "finger", "position",
               *(f"{name}_{part}" for name in OTHER_STOPS
                 for part in ("string", "finger", "finger_position")))
"""Per-frame fields of the performer's plan (``violinist.sim.performer`` annotations) that a notes-
or score-driven analysis carries on its skeleton and in its ``.npz`` / ``.json`` export."""
SOURCE_LABELS = {"notes": "notes", "score": "score", "a2b": "A2B"}
"""Video labels of the sources (``--compare``); ``-DDPG`` is appended when refined."""



class MotionError(ViolinistError):
    """A motion source that cannot run: unknown name, missing notes or score."""


@dataclass(frozen=True)
class AnimateOptions:
    """How ``animate`` runs: motion source, refinement on/off, side-by-side comparison, view,
    checkpoints, the performer's style (None: ``PerformerStyle()``)."""

    motion: str = DEFAULT_MOTION
    refine: bool = True
    compare: bool = False
    camera: str = DEFAULT_CAMERA
    width: int = 640
    height: int = 480
    preset: str = DEFAULT_PRESET
    shadows: bool = True
    a2b_checkpoint: Path | None = None
    ddpg_checkpoint: Path | None = None
    refiner: str = "tracking"
    """One of :data:`REFINERS`; ``ddpg_checkpoint`` defaults to that refiner's shipped policy."""
    style: "PerformerStyle | None" = None
    seed: int = 0
    progress: bool = True
    jobs: int | None = None
    """Render worker processes (None: one per CPU core; 1: render in this process)."""
    a4_hz: float = CONCERT_A4_HZ
    """The A the recorded violin is tuned to (Hz): below 440 the transcription and the score
    alignment read the recording :func:`~violinist.models.music.tuning_semitones` higher, at
    the notes a player fingers (415: a semitone)."""

    def __post_init__(self) -> None:
        if self.motion not in MOTION_SOURCES:
            raise MotionError(f"unknown motion source {self.motion!r}: use one of "
                              f"{', '.join(MOTION_SOURCES)}")
        tuning_semitones(self.a4_hz)  # a tuning out of range fails here, in one line

    @property
    def tuning_semitones(self) -> int:
        return tuning_semitones(self.a4_hz)


@dataclass
class Motion:
    """One source's motion on the body.

    ``qpos`` (T, nq) refined (if asked) and bow placed; ``targets`` the skeleton (T, 15, 3)
    the refiner tracked (A2B's, or the performer's); ``unrefined_qpos`` (T, nq) the source's
    own arm (A2B by IK, the performer's IK arm), bow placed only where it is shown;
    ``bow_string`` (T,) the string the bow placement put the hair on (0-3).
    """

    source: str
    qpos: np.ndarray
    targets: SkeletonSequence
    unrefined_qpos: np.ndarray
    refined: bool
    bow_string: np.ndarray

    @property
    def label(self) -> str:
        return SOURCE_LABELS[self.source] + ("-DDPG" if self.refined else "")


@dataclass
class Analysis:
    """What the analysis stages produced for one recording.

    ``qpos`` (T, nq) the motion shown (refined, bow placed); ``skeleton`` its 15 joints
    (T, 15, 3) m, with the plan's per-frame fields (:data:`PLAN_FIELDS`) as annotations for
    the notes and score sources; ``motion`` the source's :class:`Motion`; ``notes`` the notes
    played (notes, score; None for a2b); ``performance`` the performer's
    ``violinist.sim.performer.Performance`` (its ``plan`` the bowing plan; None for a2b);
    ``features`` (T, 28), ``a2b_joints`` (T, 15, 3) and ``a2b_qpos`` (T, nq, the body fitted to A2B
    by IK, bow placed when it is shown) where A2B ran (a2b, or ``compare``); ``compare`` the motion
    shown beside it, if asked (raw A2B beside A2B-DDPG in the a2b source, as the seed's
    Figure 1; A2B-DDPG beside the notes or score source);
    ``bow_string`` (T,) the string bowed; ``timings`` seconds per stage.
    """

    n_samples: int
    source: str
    motion: Motion
    qpos: np.ndarray
    skeleton: SkeletonSequence
    refined: bool
    bow_string: np.ndarray
    notes: "list[Note] | None" = None
    performance: "Performance | None" = None
    features: np.ndarray | None = None
    a2b_joints: np.ndarray | None = None
    a2b_qpos: np.ndarray | None = None
    compare: Motion | None = None
    alignment: Any = None
    """The score source's ``violinist.models.alignment.ScoreAlignment`` (its ``cost``,
    ``warning``)."""
    timings: dict[str, float] = field(default_factory=dict)

    @property
    def frames(self) -> int:
        return len(self.skeleton)

    @property
    def plan(self):
        """The performer's bowing plan (``violinist.sim.bowing_plan.BowingPlan``), None for a2b."""
        return None if self.performance is None else self.performance.plan

    def panels(self) -> tuple[list[np.ndarray], list[str]]:
        """Poses and labels to render: the motion, or the comparison beside it."""
        if self.compare is None:
            return [self.qpos], [self.motion.label]
        return [self.compare.qpos, self.qpos], [self.compare.label, self.motion.label]


@contextmanager
def _timed(timings: dict[str, float], stage: str) -> Iterator[None]:
    start = time.perf_counter()
    try:
        yield
    finally:
        timings[stage] = timings.get(stage, 0.0) + time.perf_counter() - start


class Pipeline:
    """Loaded checkpoints and the body, reusable across recordings.

    A2B is loaded only where it runs (the a2b source, or ``compare``), the policy only when
    refining.
    """

    def __init__(self, options: AnimateOptions = AnimateOptions()) -> None:
        from violinist.sim.body import Violinist

        start = time.perf_counter()
        self.options = options
        self.a2b = self.a2b_manifest = None
        if options.motion == "a2b" or options.compare:
            from violinist.models.a2b import load_checkpoint
            from violinist.models.features import HOP, compute_features

            # librosa's lazy imports and compiled kernels cost ~1 s on first use: pay it at load.
            compute_features(np.sin(np.arange(16 * HOP, dtype=np.float32) * 0.05))
            self.a2b, self.a2b_manifest = load_checkpoint(
                options.a2b_checkpoint or violinist.assets.A2B_CHECKPOINT)
        self.body = Violinist()
        self.policy = None
        if options.refine or (options.compare and options.motion == "a2b"):
            self.policy = _load_refiner(options)
        self.load_seconds = time.perf_counter() - start
        """Seconds spent loading checkpoints, the body and the feature code's imports."""

    # ------------------------------------------------------------------ public entry points
    def analyse(self, audio_path: str | Path, *, notes: "Sequence[Note] | None" = None,
                score: str | Path | None = None) -> Analysis:
        """Decode ``audio_path`` and run every analysis stage of the options' source.

        ``notes`` (seconds, the recording's clock) are played instead of transcribing (notes
        source); ``score`` (.mxl, .musicxml, .mid) is the score source's score. Returns an
        :class:`Analysis` (see there: ``qpos`` (T, nq), ``skeleton`` with the plan's fields,
        ``notes``, ``performance``, ``timings``).
        """
        from violinist.models.features import load_audio

        timings: dict[str, float] = {}
        with _timed(timings, "decode"):
            audio = load_audio(audio_path)
        return self.analyse_samples(audio, timings, notes=notes, score=score)

    def analyse_samples(self, audio: np.ndarray, timings: dict[str, float] | None = None, *,
                        notes: "Sequence[Note] | None" = None,
                        score: str | Path | None = None) -> Analysis:
        """Mono 44.1 kHz samples (n,) -> :class:`Analysis` of the options' motion source
        (``notes``, ``score`` as in :meth:`analyse`)."""
        from violinist.models.features import num_frames

        timings = {} if timings is None else timings
        source = self.options.motion
        frames = num_frames(audio.size)
        if frames < 1:
            raise ViolinistError("the recording is shorter than one frame (1/30 s)")
        played: list | None = None
        performance = alignment = None
        a2b: dict[str, Any] = {}
        if source == "a2b":
            a2b = self._a2b(audio, timings, show_ik_arm=self.options.compare)
            motion = a2b["motion"]
        else:
            setup = self._prepare_performer()
            try:
                played, alignment = self._source_notes(audio, timings, notes, score)
            finally:  # never left running: a thread still inside MuJoCo at exit crashes it
                setup.join()
            if played:
                performance = self._perform(played, frames, timings)
                motion = self._performer_motion(performance, timings)
            else:
                motion = self._resting_motion(frames)
        compare = None
        if self.options.compare:
            if source == "a2b":
                compare = Motion(source="a2b", qpos=a2b["ik_qpos_placed"],
                                 targets=motion.targets, unrefined_qpos=a2b["ik_qpos"],
                                 refined=False, bow_string=a2b["ik_string"])
            else:
                a2b = self._a2b(audio, timings, show_ik_arm=False)
                compare = a2b["motion"]
        annotations = None
        if performance is not None:
            annotations = {k: performance.skeleton.annotations[k] for k in PLAN_FIELDS}
        elif source != "a2b":
            annotations = _rest_annotations(frames)
        skeleton = SkeletonSequence(self.body.skeleton_sequence(motion.qpos),
                                    annotations=annotations)
        return Analysis(n_samples=int(audio.size), source=source, motion=motion,
                        qpos=motion.qpos, skeleton=skeleton, refined=motion.refined,
                        bow_string=motion.bow_string, notes=played, performance=performance,
                        features=a2b.get("features"), a2b_joints=a2b.get("joints"),
                        a2b_qpos=a2b.get("ik_qpos_placed"), compare=compare,
                        alignment=alignment, timings=timings)

    def refine(self, targets: SkeletonSequence | np.ndarray, body_qpos: np.ndarray, *,
               smooth_frames: int = 0) -> np.ndarray:
        """Body poses (T, nq) with the right arm driven by the policy toward the targets'
        right shoulder, elbow and wrist (T, 15, 3), hung from the thorax of ``body_qpos``; with
        ``smooth_frames`` a tracking policy's actuator targets are smoothed over that many
        frames and the arm driven through them again
        (:func:`violinist.policies.rollout.refine_right_arm`)."""
        from violinist.policies.rollout import mount_from_body, refine_right_arm
        from violinist.sim.body import RIGHT_ARM_JOINTS

        mount = mount_from_body(self.body, body_qpos)
        if self.options.refiner == "seed":
            from violinist.policies.seed_refiner import generate_seed_arm

            result = generate_seed_arm(targets, self.policy, mount=mount)
        else:
            result = refine_right_arm(targets, self.policy, mount=mount,
                                      smooth_frames=smooth_frames)
        qpos = body_qpos.copy()
        qpos[:, self.body.qpos_addresses(RIGHT_ARM_JOINTS)] = result.arm_qpos
        return qpos

    # ------------------------------------------------------------------ sources
    def _a2b(self, audio: np.ndarray, timings: dict[str, float], *, show_ik_arm: bool
             ) -> dict[str, Any]:
        """The seed's path: features -> A2B -> IK (the left fingers then kept out of the violin,
        :func:`violinist.sim.finger_clearance.clear_left_fingers`) -> refine -> bow on the
        nearest string."""
        from violinist.models.features import compute_features
        from violinist.sim.body import RIGHT_ARM_JOINTS
        from violinist.sim.bow_placement import place_bow
        from violinist.sim.finger_clearance import clear_left_fingers
        from violinist.sim.ik import retarget_skeleton
        from violinist.sim.side_process import Beside, worth_forking

        with _timed(timings, "features"):
            features = compute_features(audio)
        with _timed(timings, "a2b"):
            # The one validated skeleton from here on: IK and the rollout take it as it is.
            joints = SkeletonSequence(self.a2b.predict(features))
        refine = self.policy is not None
        # The refined right arm replaces the IK one, so IK fits it only when it is shown.
        with _timed(timings, "retarget"):
            fitted = retarget_skeleton(self.body, joints, steps_per_frame=RETARGET_STEPS,
                                       right_arm=not refine or show_ik_arm)
            # The left fingers' clearance and the policy's right arm share nothing (the
            # policy's mount is the thorax): on long pieces the fingers go beside it.
            side = (Beside(lambda: clear_left_fingers(self.body.model, fitted),
                           name="violinist-left-fingers")
                    if refine and worth_forking(len(fitted)) else None)
            if side is None:
                ik_qpos = clear_left_fingers(self.body.model, fitted)
        try:
            if refine:
                with _timed(timings, "refine"):
                    refined = self.refine(joints, fitted)
            if side is not None:
                with _timed(timings, "retarget"):
                    ik_qpos = side.result()
        finally:
            if side is not None:
                side.stop()
        qpos = ik_qpos
        if refine:
            arm = self.body.qpos_addresses(RIGHT_ARM_JOINTS)
            qpos = ik_qpos.copy()
            qpos[:, arm] = refined[:, arm]
        out: dict[str, Any] = {"features": features, "joints": joints.joints, "ik_qpos": ik_qpos}
        with _timed(timings, "bow"):
            placed = place_bow(self.body.model, qpos)
            if show_ik_arm:
                ik_placed = place_bow(self.body.model, ik_qpos)
                out["ik_qpos_placed"], out["ik_string"] = ik_placed.qpos, ik_placed.string
        out["ik_qpos_placed"] = out.get("ik_qpos_placed", ik_qpos)
        out["motion"] = Motion(source="a2b", qpos=placed.qpos, targets=joints,
                               unrefined_qpos=ik_qpos, refined=refine, bow_string=placed.string)
        return out

    def _source_notes(self, audio: np.ndarray, timings: dict[str, float],
                      notes: "Sequence[Note] | None", score: str | Path | None
                      ) -> tuple[list, Any]:
        """The notes the performer plays (given, transcribed, or the aligned score's) and the
        score's alignment (None for the notes source)."""
        source = self.options.motion
        if source == "notes":
            if notes is not None:
                return list(notes), None
            from violinist.models.transcription import transcribe

            with _timed(timings, "transcribe"):
                return list(transcribe(audio, progress=self.options.progress,
                                       semitones=self.options.tuning_semitones).notes), None
        if score is None:
            raise MotionError("the score source needs a score (animate --score FILE)")
        from violinist.models.alignment import align_score_file

        with _timed(timings, "align"):
            alignment = align_score_file(audio, score, semitones=self.options.tuning_semitones)
        return list(alignment.notes), alignment

    def _style(self) -> "PerformerStyle":
        from violinist.sim.performer import PerformerStyle

        return self.options.style if self.options.style is not None else PerformerStyle()

    def _prepare_performer(self) -> threading.Thread:
        """Start building the performer's per-body set-up (its posture tables: about 1.5 s,
        kept by ``performer_setup``'s cache) in a thread while the notes are found (the
        transcriber's model runs outside the interpreter's lock); joined once the notes are
        found or their search fails.
        A set-up that fails here is built again, and its error raised, by the performer."""
        from violinist.sim.performer_setup import performer_setup

        style = self._style()

        def build() -> None:
            try:
                performer_setup(style.body, style.bridge_distance_m, style.bow_tilt_rad)
            except Exception:  # noqa: BLE001  (performing builds it again and says why)
                pass

        thread = threading.Thread(target=build, name="performer-setup", daemon=True)
        thread.start()
        return thread

    def _perform(self, notes: list, frames: int, timings: dict[str, float]) -> "Performance":
        from violinist.sim.performer import perform

        style = self._style()
        if style.body is not None:
            raise MotionError("the pipeline plays on the shipped body: give a style whose "
                              "body is None")
        refine_right = None
        if self.policy is not None:
            from violinist.policies.rollout import CONTROL_SMOOTHING_FRAMES

            def refine_right(poses: np.ndarray) -> np.ndarray:
                return self.refine(self.body.skeleton_sequence(poses), poses,
                                   smooth_frames=CONTROL_SMOOTHING_FRAMES)

        with _timed(timings, "perform"):
            return perform(notes, style, seed=self.options.seed, num_frames=frames,
                           progress=self.options.progress, refine_right=refine_right)

    def _resting_motion(self, frames: int) -> Motion:
        """No notes (silence, or nothing a violin plays): the violinist rests in the home
        pose, bow on the strings, for every frame."""
        from violinist.sim.bow_placement import place_bow

        home = np.tile(self.body.home_qpos(), (frames, 1))
        placed = place_bow(self.body.model, home)
        return Motion(source=self.options.motion, qpos=placed.qpos,
                      targets=SkeletonSequence(self.body.skeleton_sequence(home)),
                      unrefined_qpos=home, refined=False, bow_string=placed.string)

    def _performer_motion(self, performance: "Performance", timings: dict[str, float]
                          ) -> Motion:
        """The performer's body, its right arm refined toward its own shoulder, elbow and
        wrist, the bow placed on the plan's string in the sounding frames."""
        from violinist.sim.bow_placement import place_bow

        refine = self.policy is not None
        # refined by the performer right after its IK (_perform hands it the policy)
        qpos = performance.refined_qpos if refine else performance.qpos
        with _timed(timings, "bow"):
            annotations = performance.skeleton.annotations
            planned = np.asarray(annotations["string"], dtype=np.int64)
            placed = place_bow(self.body.model, qpos, strings=planned,
                               double_stops=np.asarray(annotations["double_stop"], dtype=bool),
                               bridge_distance=self._style().bridge_distance_m)
        return Motion(source=self.options.motion, qpos=placed.qpos,
                      targets=performance.skeleton, unrefined_qpos=performance.qpos,
                      refined=refine, bow_string=placed.string)


def _rest_annotations(frames: int) -> dict[str, np.ndarray]:
    """The plan's per-frame fields (:data:`PLAN_FIELDS`) of a piece with no notes: nothing
    sounds, no string, no stroke (dtypes as ``violinist.sim.performer``'s annotations)."""
    return {"string": np.full(frames, -1, np.int8), "double_stop": np.zeros(frames, bool),
            "bow_direction": np.zeros(frames, np.int8),
            "bow_position": np.full(frames, 0.5, np.float32),
            "bow_speed": np.zeros(frames, np.float32), "sounding": np.zeros(frames, bool),
            "pitch": np.zeros(frames, np.int16), "finger_position": np.zeros(frames, np.float32),
            "left_string": np.full(frames, -1, np.int8), "finger": np.zeros(frames, np.int8),
            "position": np.ones(frames, np.int8),
            **{key: value for name in OTHER_STOPS
               for key, value in ((f"{name}_string", np.full(frames, -1, np.int8)),
                                  (f"{name}_finger", np.zeros(frames, np.int8)),
                                  (f"{name}_finger_position", np.zeros(frames, np.float32)))}}


def _load_refiner(options: AnimateOptions):
    """The refiner ``options.refiner`` names, from its checkpoint."""
    if options.refiner not in REFINERS:
        raise ViolinistError(f"refiner must be one of {REFINERS}, got {options.refiner!r}")
    if options.refiner == "seed":
        from violinist.policies.seed_refiner import load_seed_refiner

        return load_seed_refiner(options.ddpg_checkpoint or violinist.assets.SEED_CHECKPOINT)
    from violinist.policies.rollout import load_refiner

    return load_refiner(options.ddpg_checkpoint or violinist.assets.DDPG_CHECKPOINT)


def animate(audio_path: str | Path, *, output: str | Path | None = None,
            export: str | Path | None = None, keyframes: str | Path | None = None,
            notes: "Sequence[Note] | None" = None, score: str | Path | None = None,
            notes_out: str | Path | None = None,
            options: AnimateOptions = AnimateOptions(),
            pipeline: Pipeline | None = None) -> Analysis:
    """Run the pipeline on one recording; write the video, key frames and exports asked for.

    ``notes`` / ``score``: see :meth:`Pipeline.analyse`; ``notes_out`` (.csv, .mid, .json)
    receives the notes played (notes and score sources); ``keyframes`` (.png) a strip of key
    frames, with or without a video. With ``export`` and no ``output`` no video is rendered.
    ``pipeline`` reuses loaded checkpoints (made with the same ``options``). Returns the
    Analysis (its ``timings`` hold seconds per stage; ``load`` is 0 for a reused pipeline).
    """
    from violinist.models.features import load_audio
    from violinist.models.notes_io import notes_format
    from violinist.sim.render import camera_id, keyframe_strip, render_video

    audio_path = Path(audio_path)
    if output is not None:
        check_output_path(Path(output), ".mp4")
    if export is not None:
        check_output_path(Path(export), None)
    if notes_out is not None:
        if options.motion == "a2b":
            raise MotionError("--notes-out needs the notes or score source (A2B plays no notes)")
        check_output_path(Path(notes_out), None)
        notes_format(notes_out)
    if keyframes is not None:
        check_output_path(Path(keyframes), ".png")
    # Decode before loading the models: a file that is not audio fails in a second.
    timings: dict[str, float] = {}
    with _timed(timings, "decode"):
        audio = load_audio(audio_path)
    reused = pipeline is not None
    pipeline = Pipeline(options) if pipeline is None else pipeline
    if output is not None or keyframes is not None:  # a camera that is not there: before work
        camera_id(pipeline.body.model, options.camera)
    analysis = pipeline.analyse_samples(audio, timings, notes=notes, score=score)
    analysis.timings["load"] = 0.0 if reused else pipeline.load_seconds
    if export is not None:
        export_analysis(analysis, export, pipeline.body.model)
    if notes_out is not None:
        from violinist.models.notes_io import write_notes

        write_notes(notes_out, analysis.notes)
    config, model = render_config(options), pipeline.body.model
    if output is not None:
        with _timed(analysis.timings, "render"):
            poses, labels = analysis.panels()
            if len(poses) > 1:
                render_video(model, poses, output, config, audio_path=audio_path,
                             progress=options.progress, labels=labels, jobs=options.jobs)
            else:
                render_video(model, poses[0], output, config, audio_path=audio_path,
                             progress=options.progress, jobs=options.jobs)
    if keyframes is not None:  # rendered from the poses: no video needed
        keyframe_strip(model, analysis.qpos, keyframes, config=config)
    return analysis


def render_config(options: AnimateOptions):
    """The violinist.sim.render.RenderConfig of ``options`` (size, camera, colours, shadows)."""
    from violinist.sim.render import RenderConfig

    return RenderConfig(width=options.width, height=options.height, camera=options.camera,
                        preset=options.preset, shadows=options.shadows)


def export_analysis(analysis: Analysis, path: str | Path, model: "mujoco.MjModel") -> Path:
    """Write an analysis's skeleton to ``path`` (:func:`violinist.export.export_skeleton`);
    a ``.bvh`` also carries the bow and the hands' finger joints, read off ``model`` (the body
    it was played on)."""
    from violinist.export import BowTrack, export_skeleton

    bow, hands = None, []
    if Path(path).suffix.lower() == ".bvh":
        from violinist.sim.bow import bow_holder, stick_track
        from violinist.sim.hands import hand_tracks

        bow = BowTrack(*stick_track(model, analysis.qpos), holder=bow_holder(model))
        hands = hand_tracks(model, analysis.qpos)
    return export_skeleton(analysis.skeleton, path, bow=bow, hands=hands)


def parse_size(text: str) -> tuple[int, int]:
    """'640x480' -> (640, 480) pixels; one-line error otherwise (even sizes of at least 16)."""
    try:
        width, height = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise ViolinistError(f"--size must look like 640x480, got {text!r}") from None
    if width < 16 or height < 16 or width % 2 or height % 2:
        raise ViolinistError(f"--size must be even numbers of at least 16 pixels, got {text!r}")
    return width, height
