"""The score-informed performer: notes -> the MuJoCo violinist playing them, frame by frame.

:func:`perform` turns notes (seconds, MIDI pitch) into kinematically exact motion of the body
in :mod:`sim.body`:

1. **Plan.** :func:`sim.bowing_plan.plan_bowing` decides strings, bow position, direction and
   speed, the left hand's stopping place (with vibrato) and the torso sway, frame by frame.
2. **Bow path.** The bowed string becomes a continuous *string coordinate* ``s`` (0 = G ..
   3 = E; ``i + 0.5`` is the double stop on strings ``i`` and ``i + 1``). At the seven knots
   ``0, 0.5, .., 3`` :func:`sim.bow.bowing_frame` gives where and how the hair must lie; between
   knots the hair's direction and normal blend from one knot's to the next (the bow rolls
   over the strings) and the contact point moves on the straight line joining the knots'
   contact points, so the hair stays on the nearer knot's string(s). A string crossing is the
   plan's step in ``s`` smoothed with :data:`CROSSING_KERNEL` (the bow rolls over the two
   strings' double-stop plane); each sounding frame's ``s`` is then kept inside the interval
   where the hair touches its annotated string(s), and larger jumps are spread so that ``s``
   moves at most :data:`MAX_STRING_STEP` per frame wherever contact allows (only leaps such as
   the E string to a G-D double stop jump further). The hair point at the plan's bow position
   (0 frog .. 1 tip) lies on the contact point; in the rests where the plan lifts the bow
   (see :func:`bow_lift_profile`) the hair rises :attr:`PerformerStyle.bow_lift_m` off the
   strings along its normal, and after the last stroke the lifted bow is carried to mid-bow
   (:func:`bow_positions`).
3. **Left hand.** The stopping fingertip (site ``left_finger``) lies on the string's surface at
   the plan's ``hand_position`` (the stopping place with glides and vibrato); it moves across
   to another string during the plan's finger glide before the note; while an open string
   sounds it hovers :attr:`PerformerStyle.finger_lift_m` above that place.
4. **Arms by IK.** :func:`sim.ik.track_sites` solves the right arm for the three bow sites
   (weights :data:`sim.bow.BOW_TARGET_WEIGHTS`) and the left arm for the fingertip, each frame
   warm-started from the previous one, inside the joint limits. The arms have more joints than
   these targets fix (the elbow's swivel; the left hand's orientation), and warm-started IK
   lets those free directions drift with the path taken. So each arm also follows weak
   posture targets (elbow, and the left wrist) read from a :class:`PostureTable`: the arm's
   poses over a grid of its task coordinates (string coordinate x bow position; string x
   stopping place), solved once per body along fixed sweeps from the ``home`` pose. The same
   bow or finger placement then always gives the same arm posture. Each arm reaches the first
   frame from the home pose along an interpolated lead-in.
5. **Torso.** The plan's sway (lateral bend, flex, twist) is added to the spine joints of the
   home pose and clamped into their ranges; the neck keeps the home posture (the chin stays on
   the chinrest).
6. **Skeleton.** The 15 joints are read from the body's sites
   (:meth:`sim.body.Violinist.skeleton_sequence`), so bone lengths are exact.

The violin and both upper arms hang from one body (the thorax), so the arm joint angles that
put the bow on a string do not depend on the torso's pose: the arm IK runs in the home torso
pose, and the sway, which moves the thorax, carries violin, shoulders and arms together
(:func:`perform` checks that the model is built this way). Everything is deterministic: the
same notes, style and seed give the same ``qpos``.
"""

from __future__ import annotations

import functools
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, fields, replace

import numpy as np

import sim  # noqa: F401  (sets MUJOCO_GL before mujoco is imported)
import mujoco

from models.errors import ScoreError, ViolinistError
from models.notes import Note
from models.skeleton import SkeletonSequence
from sim.body import LEFT_ARM_JOINTS, RIGHT_ARM_JOINTS, BodyScale, Violinist, load_model
from sim.bow import (BOW_TARGET_WEIGHTS, CONTACT_TOLERANCE, DEFAULT_BRIDGE_DISTANCE,
                     HAIR_FROG_SITE, HAIR_TIP_SITE, STICK_FROG_SITE, STRINGS, bow_contact,
                     bowing_frame, segment_distance, string_segments)
from sim.bowing_plan import FINGER_GLIDE_S, BowingPlan, PlayingStyle, plan_bowing
from sim.checks import kinematic_report
from sim.ik import track_sites

FPS = 30.0
"""Frames per second of a performance (the project's skeleton rate)."""

# --- paths ----------------------------------------------------------------------------------
CROSSING_KERNEL: tuple[float, ...] = (1 / 16, 4 / 16, 6 / 16, 4 / 16, 1 / 16)
"""Binomial kernel that smooths the string coordinate: a crossing takes about four frames
(0.13 s at 30 fps), centred on the note boundary, so the frame before a one-string crossing
is still on the old string and the frame after it on the new one."""
CONTACT_MARGIN = 0.1
"""How far inside the interval of string coordinates where the hair touches a frame's
string(s) that frame's coordinate is kept (in strings; about 0.4 mm of hair-string distance)."""
MAX_STRING_STEP = 1.5
"""Largest change of the string coordinate from one frame to the next, where contact allows
(strings per frame: a bow-plane turn of about 27 degrees in 1/30 s, a chord's quick roll)."""
STEP_LIMIT_ROUNDS = 16
"""Rounds of clamping and step spreading in :func:`bow_string_coordinate`."""
MAX_KNOT_TURN_DEG = 30.0
"""Neighbouring knots' bowing planes must turn less than this (else the blend is not a
roll over the strings)."""
CONTACT_SAMPLES = 601
"""String coordinates sampled over 0..3 to find where the hair touches each string."""
LIFT_RAMP_S = 0.12
"""The bow (or a finger) takes this long to rise off, or settle on, the strings (s)."""
REST_POSITION = 0.5
"""Bow position the lifted bow is carried to after the last stroke (mid-bow, where the arm
is relaxed and clear of the violin)."""
REST_CARRY_S = 0.6
"""Time the bow takes to reach :data:`REST_POSITION` once lifted after the last stroke (s)."""

# --- IK -------------------------------------------------------------------------------------
LEAD_IN_FRAMES = 40
"""IK frames that carry each arm from the home pose to the performance's first pose."""
RIGHT_STEPS_PER_FRAME = 6
"""Right-arm IK iterations per frame (warm-started from the previous frame). The posture
targets are never met exactly, so every frame runs them all."""
LEFT_STEPS_PER_FRAME = 3
"""Left-arm IK iterations per frame (the fingertip moves millimetres a frame)."""
IK_TOLERANCE = 5e-5
"""Stacked site error (m) at which a frame's IK stops early."""
FIRST_FRAME_STEPS = 300
"""IK iterations on the first frame of a track (the first lead-in frame or table sweep)."""
POSTURE_WEIGHT = 0.05
"""IK weight of the posture targets (elbow, left wrist) against 1 for the bow's hair ends and
the fingertip: they steer only the directions the task leaves free."""
PROGRESS_CHUNK = 256
"""Frames per IK call when a progress bar is shown."""

# --- posture tables -------------------------------------------------------------------------
RIGHT_TABLE_STRINGS = np.linspace(0.0, 3.0, 7)
"""String coordinates of the right arm's posture table (the bowing-frame knots)."""
RIGHT_TABLE_POSITIONS = np.linspace(0.0, 1.0, 11)
"""Bow positions of the right arm's posture table (0 frog .. 1 tip)."""
LEFT_TABLE_STRINGS = np.linspace(0.0, 3.0, 7)
"""String coordinates of the left arm's posture table (half strings)."""
LEFT_TABLE_POSITIONS = np.linspace(0.0, 0.8, 9)
"""Stopping places of the left arm's posture table (fraction of the string from the nut; 0.8
is the E string's G7, the top of the violin's range)."""
TABLE_SUBSTEPS = 3
"""IK frames per grid cell on a table sweep."""
TABLE_STEPS_PER_FRAME = 12
"""IK iterations per frame of a table sweep."""

RIGHT_POSTURE_SITES: tuple[str, ...] = ("right_elbow",)
LEFT_POSTURE_SITES: tuple[str, ...] = ("left_elbow", "left_wrist")
FINGER_SITE = "left_finger"
SWAY_JOINTS: tuple[str, ...] = ("spine_bend", "spine_flex", "spine_twist")
"""Spine joints that take the plan's sway columns (lateral bend, flex, twist), in that order."""
STRING_KNOTS = np.arange(2 * len(STRINGS) - 1) * 0.5
"""String coordinates of the bowing-frame knots: G, GD, D, DA, A, AE, E."""

BENCH_EXCERPT = "bwv1004"
"""Built-in excerpt :func:`performer_bench` plays (repeated to the asked length)."""


class PerformerError(ViolinistError):
    """A performance that cannot be set up (bad style, a model the performer cannot drive)."""


@dataclass(frozen=True)
class PerformerStyle:
    """One violinist: body, playing habits (the bowing plan's :class:`PlayingStyle`, which also
    holds the sway amplitude and the vibrato rate and depth), where the bow meets the strings,
    how bow and finger lift. Lengths in metres, angles in radians.
    """

    playing: PlayingStyle = field(default_factory=PlayingStyle)
    body: BodyScale | None = None
    """Segment lengths of the body; None plays on the shipped body."""
    bridge_distance_m: float = DEFAULT_BRIDGE_DISTANCE
    """Sounding point: distance from the bridge along the string."""
    bow_tilt_rad: float = 0.0
    """Roll of the stick about the hair toward the fingerboard (the hair line is unchanged)."""
    bow_lift_m: float = 0.015
    """Height of the hair above the strings when the bow is lifted in a rest."""
    finger_lift_m: float = 0.008
    """Height of the stopping fingertip above the string while an open string sounds."""

    def __post_init__(self) -> None:
        if not isinstance(self.playing, PlayingStyle):
            raise PerformerError(f"playing must be a PlayingStyle, got "
                                 f"{type(self.playing).__name__}")
        if self.body is not None and not isinstance(self.body, BodyScale):
            raise PerformerError(f"body must be a BodyScale or None, got "
                                 f"{type(self.body).__name__}")
        checks = (
            (0.01 <= self.bridge_distance_m <= 0.06, "bridge_distance_m must be in [0.01, 0.06]"),
            (0.0 <= self.bow_tilt_rad <= 0.6, "bow_tilt_rad must be in [0, 0.6]"),
            (0.003 <= self.bow_lift_m <= 0.05, "bow_lift_m must be in [0.003, 0.05]"),
            (0.002 <= self.finger_lift_m <= 0.03, "finger_lift_m must be in [0.002, 0.03]"),
        )
        for ok, message in checks:
            if not ok:
                raise PerformerError(f"PerformerStyle: {message}")


def random_style(seed: int) -> PerformerStyle:
    """A different violinist for each ``seed`` (the same seed gives the same one): body size
    within +-5 % of the shipped body with +-1.5 % per segment, and bow use, slurs, vibrato,
    sway, sounding point, bow tilt and lifts drawn from ranges typical of players."""
    if isinstance(seed, bool) or not (isinstance(seed, (int, np.integer)) and seed >= 0):
        raise PerformerError(f"seed must be a non-negative integer, got {seed!r}")
    rng = np.random.default_rng([int(seed), 0x5EED])
    playing = PlayingStyle(
        bow_usage=float(rng.uniform(0.35, 0.7)),
        bow_centre=float(rng.uniform(0.4, 0.6)),
        slur_max_note_s=float(rng.uniform(0.12, 0.25)),
        slur_max_notes=int(rng.integers(2, 5)),
        slur_max_stroke_s=float(rng.uniform(0.5, 1.0)),
        phrase_rest_s=float(rng.uniform(0.35, 0.7)),
        vibrato_rate_hz=float(rng.uniform(4.8, 6.5)),
        vibrato_depth_semitones=float(rng.uniform(0.15, 0.35)),
        vibrato_min_note_s=float(rng.uniform(0.25, 0.4)),
        vibrato_delay_s=float(rng.uniform(0.08, 0.18)),
        sway_amplitude_rad=float(rng.uniform(0.02, 0.07)),
        sway_period_s=float(rng.uniform(3.0, 6.0)),
        dynamic_lean_rad=float(rng.uniform(0.02, 0.07)),
        personality=int(rng.integers(0, 2**31 - 1)),
    )
    shipped = _shipped_scale()
    size = rng.uniform(0.95, 1.05)
    jitter = rng.normal(1.0, 0.015, size=len(fields(BodyScale)))
    body = BodyScale(**{f.name: float(getattr(shipped, f.name) * size * j)
                        for f, j in zip(fields(BodyScale), jitter)})
    return PerformerStyle(
        playing=playing,
        body=body,
        bridge_distance_m=float(rng.uniform(0.022, 0.038)),
        bow_tilt_rad=float(rng.uniform(0.0, 0.35)),
        bow_lift_m=float(rng.uniform(0.01, 0.02)),
        finger_lift_m=float(rng.uniform(0.005, 0.012)),
    )


@dataclass(frozen=True, eq=False)
class Performance:
    """A played performance.

    ``qpos`` (T, nq) body poses; ``skeleton`` the 15 joints (T, 15, 3) read from them, with
    per-frame annotations: ``string`` (bowed string, index 0-3 into ``sim.bow.STRINGS``, the
    lower one of a double stop, -1 when nothing sounds), ``double_stop`` (bool),
    ``bow_direction`` (+1 down, -1 up, 0 none), ``bow_position`` (0 frog .. 1 tip),
    ``bow_speed`` (m/s along the hair), ``sounding`` (bool), ``pitch`` (top sounding MIDI
    pitch, 0 in rests), ``finger_position`` (stopping place, fraction of the string from the
    nut, 0 open), ``left_string`` (the string the finger is on) and ``qpos``; ``plan`` the
    bowing plan; ``model`` the body it was played on (shared by the performances of one body:
    copy it before changing it); ``timings`` seconds per stage.
    """

    qpos: np.ndarray
    skeleton: SkeletonSequence
    plan: BowingPlan
    style: PerformerStyle
    model: mujoco.MjModel
    timings: dict[str, float] = field(default_factory=dict)

    @property
    def num_frames(self) -> int:
        return int(self.qpos.shape[0])

    @property
    def string_names(self) -> list[str]:
        """Per frame, the strings that should sound: ``"A"``, ``"DA"``, ``""`` in rests."""
        return string_names(self.skeleton.annotations["string"],
                            self.skeleton.annotations["double_stop"])

    def report(self) -> dict:
        """:func:`sim.checks.kinematic_report` of this performance against its annotations."""
        return kinematic_report(self.model, self.qpos, string=self.string_names,
                                sounding=self.skeleton.annotations["sounding"])


def string_names(string: np.ndarray, double_stop: np.ndarray) -> list[str]:
    """Per-frame string annotations (index, -1 for none; double-stop flags) -> names."""
    out = []
    for index, double in zip(np.asarray(string).tolist(), np.asarray(double_stop).tolist()):
        if index < 0:
            out.append("")
        else:
            out.append("".join(STRINGS[index:index + 2]) if double else STRINGS[index])
    return out


def perform(notes: Sequence[Note], style: PerformerStyle = PerformerStyle(), *, seed: int = 0,
            fps: float = FPS, num_frames: int | None = None,
            progress: bool = False) -> Performance:
    """Play ``notes`` (seconds) on the violinist of ``style``.

    ``num_frames`` fixes the length (e.g. to a recording's ``n_samples // 1470``; see
    :func:`sim.bowing_plan.plan_bowing`). ``progress`` shows a tqdm bar over the IK frames.
    Raises ScoreError for notes the plan cannot play, PerformerError for a bad style or model.
    """
    if not isinstance(style, PerformerStyle):
        raise PerformerError(f"style must be a PerformerStyle, got {type(style).__name__}")
    timings: dict[str, float] = {}
    clock = time.perf_counter()
    plan = plan_bowing(list(notes), style.playing, fps=fps, seed=seed, num_frames=num_frames)
    timings["plan"] = time.perf_counter() - clock

    clock = time.perf_counter()
    setup = _setup(style.body, style.bridge_distance_m, style.bow_tilt_rad)
    timings["setup"] = time.perf_counter() - clock

    clock = time.perf_counter()
    T = plan.num_frames
    right_targets = _right_arm_targets(setup, plan, style)
    left_targets = _left_arm_targets(setup, plan, style)
    timings["targets"] = time.perf_counter() - clock

    from tqdm import tqdm  # imported here: the library stays light to import

    bar = tqdm(total=2 * T, unit="frame", desc="performer", disable=not progress, leave=False)
    try:
        clock = time.perf_counter()
        right = _track(setup.model, right_targets, RIGHT_ARM_JOINTS, setup.home,
                       setup.right_weights, RIGHT_STEPS_PER_FRAME, bar)[LEAD_IN_FRAMES:]
        timings["right_arm"] = time.perf_counter() - clock
        clock = time.perf_counter()
        left = _track(setup.model, left_targets, LEFT_ARM_JOINTS, setup.home,
                      setup.left_weights, LEFT_STEPS_PER_FRAME, bar)[LEAD_IN_FRAMES:]
        timings["left_arm"] = time.perf_counter() - clock
    finally:
        bar.close()

    clock = time.perf_counter()
    violinist = Violinist(setup.model)
    qpos = np.tile(setup.home, (T, 1))
    for joints, track in ((RIGHT_ARM_JOINTS, right), (LEFT_ARM_JOINTS, left)):
        adr = violinist.qpos_addresses(joints)
        qpos[:, adr] = track[:, adr]
    sway_adr = violinist.qpos_addresses(SWAY_JOINTS)
    lo, hi = violinist.joint_ranges(SWAY_JOINTS).T
    qpos[:, sway_adr] = np.clip(setup.home[sway_adr] + plan.sway, lo, hi)
    joints = violinist.skeleton_sequence(qpos)
    timings["skeleton"] = time.perf_counter() - clock

    annotations = _annotations(plan, qpos)
    skeleton = SkeletonSequence(joints, fps=plan.fps, annotations=annotations)
    return Performance(qpos=qpos, skeleton=skeleton, plan=plan, style=style,
                       model=setup.model, timings=timings)


def _lead_in(start: float, first: float) -> np.ndarray:
    """(LEAD_IN_FRAMES,) from the home pose's value to the first frame's, linearly."""
    return start + np.linspace(0.0, 1.0, LEAD_IN_FRAMES) * (first - start)


def _right_arm_targets(setup: "_Setup", plan: BowingPlan, style: PerformerStyle
                       ) -> dict[str, np.ndarray]:
    """(LEAD_IN_FRAMES + T, 3) targets of the bow's sites and the right elbow's posture."""
    coordinate = bow_string_coordinate(plan, setup.bow.touch_ranges)
    lift = style.bow_lift_m * bow_lift_profile(plan)
    position = bow_positions(plan)
    home_s, home_u = setup.home_bow
    s = np.concatenate([_lead_in(home_s, coordinate[0]), coordinate])
    u = np.concatenate([_lead_in(home_u, position[0]), position])
    lift = np.concatenate([_lead_in(0.0, lift[0]), lift])
    targets = setup.bow.targets(s, u, lift)
    raised = lift[:, None] * setup.bow.frame(s)[2]
    for site, path in setup.right_table.postures(s, u).items():
        targets[site] = path + raised
    return targets


def _left_arm_targets(setup: "_Setup", plan: BowingPlan, style: PerformerStyle
                      ) -> dict[str, np.ndarray]:
    """(LEAD_IN_FRAMES + T, 3) targets of the fingertip and the left elbow's and wrist's
    postures."""
    lane = finger_lane(plan)
    hover = style.finger_lift_m * finger_hover_profile(plan)
    home_lane, home_place = setup.home_finger
    lane = np.concatenate([_lead_in(home_lane, lane[0]), lane])
    place = np.concatenate([_lead_in(home_place, plan.hand_position[0]), plan.hand_position])
    hover = np.concatenate([_lead_in(0.0, hover[0]), hover])
    targets = {FINGER_SITE: setup.finger.targets(lane, place, hover)}
    raised = hover[:, None] * setup.finger.top
    for site, path in setup.left_table.postures(lane, place).items():
        targets[site] = path + raised
    return targets


def _annotations(plan: BowingPlan, qpos: np.ndarray) -> dict[str, np.ndarray]:
    """The per-frame annotations of :class:`Performance` (see there)."""
    sounding = plan.sounding.copy()
    return {
        "string": np.where(sounding, plan.string_index, -1).astype(np.int8),
        "double_stop": plan.double_stop & sounding,
        "bow_direction": plan.bow_direction.astype(np.int8),
        "bow_position": bow_positions(plan).astype(np.float32),
        "bow_speed": plan.bow_speed.astype(np.float32),
        "sounding": sounding,
        "pitch": plan.pitch.astype(np.int16),
        "finger_position": plan.finger_position.astype(np.float32),
        "left_string": plan.left_string_index.astype(np.int8),
        "qpos": qpos.astype(np.float32),
    }


def performer_bench(seconds: float = 60.0, *, seed: int = 0) -> dict[str, float | int]:
    """Frames per second of :func:`perform` on ``seconds`` of the built-in Bach excerpt
    (repeated), default style: once cold (the body's posture tables built in the run) and
    once warm (tables cached, as for every further piece a violinist plays). Keys ``frames``,
    ``cold_wall_s``, ``cold_frames_per_s``, ``wall_s``, ``frames_per_s``,
    ``realtime_factor`` (seconds of music per second of work, warm) and ``<stage>_s`` (warm).
    """
    if isinstance(seconds, bool) or not (isinstance(seconds, (int, float))
                                         and math.isfinite(seconds) and seconds > 0):
        raise PerformerError(f"seconds must be a positive number, got {seconds!r}")
    from models.excerpts import builtin_excerpt

    notes = repeat_notes(builtin_excerpt(BENCH_EXCERPT), seconds)
    frames = max(1, int(round(seconds * FPS)))
    _setup.cache_clear()
    clock = time.perf_counter()
    perform(notes, seed=seed, num_frames=frames)
    cold = time.perf_counter() - clock
    clock = time.perf_counter()
    performance = perform(notes, seed=seed, num_frames=frames)
    wall = time.perf_counter() - clock
    out: dict[str, float | int] = {
        "frames": performance.num_frames,
        "cold_wall_s": cold,
        "cold_frames_per_s": performance.num_frames / cold,
        "wall_s": wall,
        "frames_per_s": performance.num_frames / wall,
        "realtime_factor": performance.num_frames / FPS / wall,
    }
    out.update({f"{stage}_s": value for stage, value in performance.timings.items()})
    return out


def repeat_notes(notes: Sequence[Note], seconds: float) -> list[Note]:
    """``notes`` played again and again (each pass starting where the previous one's last
    note ends) until ``seconds`` are covered; notes starting after ``seconds`` are left out."""
    notes = list(notes)
    if not notes:
        raise ScoreError("no notes to repeat")
    period = max(n.offset for n in notes)
    out: list[Note] = []
    shift = 0.0
    while shift < seconds:
        out.extend(replace(n, onset=n.onset + shift, offset=n.offset + shift) for n in notes
                   if n.onset + shift < seconds)
        shift += period
    return out


# --- per-frame paths --------------------------------------------------------------------------
def bow_string_coordinate(plan: BowingPlan, touch_ranges: np.ndarray) -> np.ndarray:
    """(T,) string coordinate (0 G .. 3 E, ``i + 0.5`` the double stop on ``i, i + 1``).

    The plan's strings, crossings smoothed by :data:`CROSSING_KERNEL`; then, alternately,
    every sounding frame is clamped into the interval of coordinates where the hair touches
    its string(s) (``touch_ranges`` (7, 2), one row per knot G, GD, D, .., E, e.g.
    :attr:`BowGeometry.touch_ranges`) and steps over :data:`MAX_STRING_STEP` per frame are
    spread onto the neighbouring frames. The clamp has the last word: contact wins over the
    step limit where both cannot hold (a leap from the E string to a G-D double stop).
    """
    touch_ranges = np.asarray(touch_ranges, dtype=np.float64)
    if touch_ranges.shape != (len(STRING_KNOTS), 2):
        raise PerformerError(f"touch_ranges must have shape ({len(STRING_KNOTS)}, 2), "
                             f"got {touch_ranges.shape}")
    knot = 2 * plan.string_index + plan.double_stop.astype(np.int64)
    raw = 0.5 * knot
    lo = np.where(plan.sounding, touch_ranges[knot, 0], STRING_KNOTS[0])
    hi = np.where(plan.sounding, touch_ranges[knot, 1], STRING_KNOTS[-1])
    coordinate = np.clip(_smooth(raw, np.asarray(CROSSING_KERNEL)), lo, hi)
    for _ in range(STEP_LIMIT_ROUNDS):
        limited = np.clip(_limit_steps(coordinate, MAX_STRING_STEP), lo, hi)
        if np.array_equal(limited, coordinate):
            break
        coordinate = limited
    return coordinate


def bow_lift_profile(plan: BowingPlan) -> np.ndarray:
    """(T,) in [0, 1]: how far the bow is lifted (1 = the style's full lift).

    The bow is off the strings before the first stroke, after the last one, and in the gaps
    between strokes that last longer than the style's ``phrase_rest_s`` or in which the plan
    carries the bow to a new place; it rises and settles over :data:`LIFT_RAMP_S`.
    """
    T = plan.num_frames
    strokes = plan.strokes
    if not strokes:
        return np.ones(T)
    lifted = np.zeros(T, dtype=bool)
    lifted[:strokes[0][0]] = True
    lifted[strokes[-1][1]:] = True
    for (_, end, _), (start, _, _) in zip(strokes[:-1], strokes[1:]):
        if start <= end:
            continue
        gap_s = (start - end) / plan.fps
        carried = np.ptp(plan.bow_position[end:start + 1]) > 1e-9
        if gap_s > plan.style.phrase_rest_s or carried:
            lifted[end:start] = True
    return _ramped(lifted, plan.fps)


def bow_positions(plan: BowingPlan) -> np.ndarray:
    """(T,) contact point along the hair (0 frog .. 1 tip): the plan's, except that after the
    last stroke the lifted bow is carried to :data:`REST_POSITION` over :data:`REST_CARRY_S`
    (once it has risen, :data:`LIFT_RAMP_S`)."""
    position = plan.bow_position.astype(np.float64).copy()
    if not plan.strokes:
        return position
    end = plan.strokes[-1][1]
    after = np.arange(position.size - end) / plan.fps
    carry = _smoothstep((after - LIFT_RAMP_S) / REST_CARRY_S)
    last = position[end - 1]
    position[end:] = last + (REST_POSITION - last) * carry
    return position


def finger_lane(plan: BowingPlan) -> np.ndarray:
    """(T,) string coordinate of the stopping finger (0 G .. 3 E): the plan's left-hand string,
    moving to the next string in a straight line over the plan's finger glide
    (:data:`sim.bowing_plan.FINGER_GLIDE_S`, at most half the previous note) that ends at the
    new note's first frame, so the finger is in place when the note starts."""
    string = plan.left_string_index.astype(np.float64)
    changes = np.flatnonzero(np.diff(string)) + 1
    if changes.size == 0:
        return string
    glide = max(1, int(round(FINGER_GLIDE_S * plan.fps)))
    previous = np.diff(np.concatenate([[0], changes]))
    start = changes - np.minimum(glide, previous // 2)
    knots = np.concatenate([[0], np.stack([start, changes], axis=1).ravel(), [string.size - 1]])
    values = np.concatenate([[string[0]], np.stack([string[changes - 1], string[changes]],
                                                   axis=1).ravel(), [string[-1]]])
    return np.interp(np.arange(string.size), knots, values)


def finger_hover_profile(plan: BowingPlan) -> np.ndarray:
    """(T,) in [0, 1]: how far the stopping finger is raised (1 = the style's finger lift);
    raised while an open string sounds, down on every stopped frame."""
    return _ramped(plan.finger_position <= 0.0, plan.fps)


# --- geometry -------------------------------------------------------------------------------
class BowGeometry:
    """Where the bow lies for a string coordinate, bow position and lift, in one torso pose
    (the home pose: the arms' joint angles do not depend on it)."""

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData,
                 bridge_distance: float = DEFAULT_BRIDGE_DISTANCE, tilt: float = 0.0) -> None:
        knots = []
        for k in range(len(STRING_KNOTS)):
            i = k // 2
            strings = STRINGS[i] if k % 2 == 0 else STRINGS[i:i + 2]
            knots.append(bowing_frame(model, data, strings, bridge_distance))
        self.contacts = np.array([c for c, _, _ in knots])        # (K, 3) world
        self.directions = np.array([d for _, d, _ in knots])
        self.normals = np.array([n for _, _, n in knots])
        turn = np.einsum("ij,ij->i", self.normals[:-1], self.normals[1:])
        if np.any(turn < math.cos(math.radians(MAX_KNOT_TURN_DEG))):
            raise PerformerError("neighbouring bowing planes of the strings differ by more "
                                 f"than {MAX_KNOT_TURN_DEG} degrees")
        bow = model.body("bow").id
        self.site_local = {name: model.site(name).pos.copy()
                           for name in (HAIR_FROG_SITE, HAIR_TIP_SITE, STICK_FROG_SITE)}
        for name in self.site_local:
            if int(model.site(name).bodyid[0]) != bow:
                raise PerformerError(f"site {name!r} is not on the bow")
        self.hair_length = float(np.linalg.norm(self.site_local[HAIR_TIP_SITE]
                                                - self.site_local[HAIR_FROG_SITE]))
        # The bow frame's y is z x x = normal x direction: along the strings toward the
        # bridge. A positive tilt turns the stick (bow z) toward -y, the fingerboard.
        self.tilt = float(tilt)
        self.touch_ranges = self._touch_ranges(model, data)
        """(7, 2): per knot (G, GD, D, DA, A, AE, E), the string coordinates over which the
        hair touches all of the knot's strings, :data:`CONTACT_MARGIN` inside the edges."""

    def _touch_ranges(self, model: mujoco.MjModel, data: mujoco.MjData) -> np.ndarray:
        coordinate = np.linspace(STRING_KNOTS[0], STRING_KNOTS[-1], CONTACT_SAMPLES)
        middle = np.full(coordinate.size, 0.5)
        hair = self.targets(coordinate, middle, np.zeros(coordinate.size))
        segments = string_segments(model, data)
        touching = np.array([[segment_distance(f, t, segments[s][1], segments[s][0])[0]
                              <= CONTACT_TOLERANCE for s in STRINGS]
                             for f, t in zip(hair[HAIR_FROG_SITE], hair[HAIR_TIP_SITE])])
        ranges = np.empty((len(STRING_KNOTS), 2))
        for k in range(len(STRING_KNOTS)):
            i = k // 2
            both = touching[:, i] & touching[:, min(i + k % 2, len(STRINGS) - 1)]
            inside = coordinate[both]
            if inside.size == 0 or not inside[0] <= STRING_KNOTS[k] <= inside[-1]:
                raise PerformerError(f"the hair does not touch {STRINGS[i:i + 1 + k % 2]} at "
                                     "its own bowing frame")
            ranges[k] = (inside[0] + CONTACT_MARGIN, inside[-1] - CONTACT_MARGIN)
        ranges[:, 0] = np.minimum(ranges[:, 0], STRING_KNOTS)
        ranges[:, 1] = np.maximum(ranges[:, 1], STRING_KNOTS)
        return ranges

    def frame(self, coordinate: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(T, 3) contact points, hair directions (frog -> tip) and hair normals (toward the
        stick) for (T,) string coordinates: the knots' frames, blended linearly between knots
        (contact point on the line between the knots' contacts; direction and normal
        normalised and kept perpendicular)."""
        coordinate = np.clip(np.asarray(coordinate, dtype=np.float64), STRING_KNOTS[0],
                             STRING_KNOTS[-1])
        k = np.clip(np.searchsorted(STRING_KNOTS, coordinate, side="right") - 1, 0,
                    len(STRING_KNOTS) - 2)
        w = ((coordinate - STRING_KNOTS[k]) / (STRING_KNOTS[k + 1] - STRING_KNOTS[k]))[:, None]

        def blend(values: np.ndarray) -> np.ndarray:
            return (1.0 - w) * values[k] + w * values[k + 1]

        direction = _unit_rows(blend(self.directions))
        normal = blend(self.normals)
        normal = _unit_rows(normal - np.einsum("ij,ij->i", normal, direction)[:, None] * direction)
        return blend(self.contacts), direction, normal

    def pose(self, coordinate: np.ndarray, position: np.ndarray, lift: np.ndarray
             ) -> tuple[np.ndarray, np.ndarray]:
        """The bow body's world pose: origin (T, 3) and rotation (T, 3, 3) whose columns are
        the bow's x (along the stick to the tip), y and z (from the hair to the stick)."""
        contact, direction, normal = self.frame(coordinate)
        side = np.cross(normal, direction)
        c, s = math.cos(self.tilt), math.sin(self.tilt)
        rotation = np.stack([direction, c * side + s * normal, -s * side + c * normal], axis=2)
        position = np.asarray(position, dtype=np.float64)[:, None]
        lift = np.asarray(lift, dtype=np.float64)[:, None]
        frog = contact - position * self.hair_length * direction + lift * normal
        return frog - rotation @ self.site_local[HAIR_FROG_SITE], rotation

    def targets(self, coordinate: np.ndarray, position: np.ndarray, lift: np.ndarray
                ) -> dict[str, np.ndarray]:
        """IK targets (T, 3) of the hair's two ends and the stick's frog end."""
        origin, rotation = self.pose(coordinate, position, lift)
        return {name: origin + rotation @ local for name, local in self.site_local.items()}


class FingerGeometry:
    """Where the stopping fingertip lies for a string coordinate and a stopping place, in the
    home torso pose."""

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        segments = string_segments(model, data)
        self.nut = np.array([segments[s][0] for s in STRINGS])
        self.bridge = np.array([segments[s][1] for s in STRINGS])
        self.radius = np.array([float(model.geom(f"string_{s}").size[0]) for s in STRINGS])
        self.top = data.xmat[model.body("violin").id].reshape(3, 3)[:, 2].copy()

    def targets(self, lane: np.ndarray, place: np.ndarray, hover: np.ndarray) -> np.ndarray:
        """(T, 3) fingertip targets: on the surface of the string(s) at ``lane`` (0 G .. 3 E,
        between strings interpolated), ``place`` (fraction from the nut), ``hover`` (m) above."""
        lane = np.asarray(lane, dtype=np.float64)
        lower = np.clip(np.floor(lane).astype(int), 0, len(STRINGS) - 2)
        w = np.clip(lane - lower, 0.0, 1.0)[:, None]
        place = np.asarray(place, dtype=np.float64)[:, None]
        points = [self.nut[k] + place * (self.bridge[k] - self.nut[k]) for k in (lower, lower + 1)]
        surface = (1 - w[:, 0]) * self.radius[lower] + w[:, 0] * self.radius[lower + 1]
        height = surface + np.asarray(hover, dtype=np.float64)
        return (1 - w) * points[0] + w * points[1] + height[:, None] * self.top

    def locate(self, point: np.ndarray) -> tuple[float, float]:
        """(string coordinate, stopping place) of the string point nearest ``point`` (3,)."""
        best = (math.inf, 0.0, 0.0)
        for k in range(len(STRINGS)):
            span = self.bridge[k] - self.nut[k]
            place = float(np.clip((point - self.nut[k]) @ span / (span @ span), 0.0, 1.0))
            gap = float(np.linalg.norm(self.nut[k] + place * span - point))
            best = min(best, (gap, float(k), place))
        return best[1], best[2]


class PostureTable:
    """An arm's poses over a grid of two task coordinates ``(a, b)`` (e.g. string coordinate
    and bow position), solved by IK along fixed sweeps from a start pose: from ``start_ab`` to
    the nearest grid point, along ``a`` in both directions, then along ``b`` from each of those
    poses in both directions. :meth:`postures` interpolates (bilinearly) the world positions of
    the posture sites in those poses: weak IK targets that give a placement the same posture
    wherever in a performance it occurs.
    """

    def __init__(self, model: mujoco.MjModel, start: np.ndarray, joints: Sequence[str],
                 task: Callable[[np.ndarray, np.ndarray], dict[str, np.ndarray]],
                 weights: dict[str, float] | None, sites: Sequence[str],
                 grid_a: np.ndarray, grid_b: np.ndarray, start_ab: tuple[float, float]) -> None:
        self.grid_a = np.asarray(grid_a, dtype=np.float64)
        self.grid_b = np.asarray(grid_b, dtype=np.float64)
        self.sites = tuple(sites)
        self._model, self._joints, self._task, self._weights = model, joints, task, weights
        ja = int(np.argmin(np.abs(self.grid_a - start_ab[0])))
        jb = int(np.argmin(np.abs(self.grid_b - start_ab[1])))
        poses = np.empty((len(self.grid_a), len(self.grid_b), model.nq))
        poses[ja, jb] = self._sweep(start, [start_ab[0], self.grid_a[ja]],
                                    [start_ab[1], self.grid_b[jb]],
                                    first_steps=FIRST_FRAME_STEPS)[-1]
        for rows in (range(ja, -1, -1), range(ja, len(self.grid_a))):
            rows = list(rows)
            path = self._sweep(poses[ja, jb], self.grid_a[rows],
                               np.full(len(rows), self.grid_b[jb]))
            poses[rows, jb] = path[::TABLE_SUBSTEPS]
        for i in range(len(self.grid_a)):
            for cols in (range(jb, -1, -1), range(jb, len(self.grid_b))):
                cols = list(cols)
                path = self._sweep(poses[i, jb], np.full(len(cols), self.grid_a[i]),
                                   self.grid_b[cols])
                poses[i, cols] = path[::TABLE_SUBSTEPS]
        self.poses = poses
        """(len(grid_a), len(grid_b), nq) the solved poses."""
        data = mujoco.MjData(model)
        ids = [model.site(name).id for name in self.sites]
        self.positions = np.empty((len(self.grid_a), len(self.grid_b), len(ids), 3))
        for i in range(len(self.grid_a)):
            for j in range(len(self.grid_b)):
                data.qpos[:] = poses[i, j]
                mujoco.mj_kinematics(model, data)
                self.positions[i, j] = data.site_xpos[ids]

    def _sweep(self, start: np.ndarray, a_knots: Sequence[float], b_knots: Sequence[float],
               first_steps: int = TABLE_STEPS_PER_FRAME) -> np.ndarray:
        """Track the task from ``start`` through the knots, :data:`TABLE_SUBSTEPS` frames per
        knot interval; returns the poses, one per frame, the knots at multiples of SUBSTEPS."""
        a_knots, b_knots = np.asarray(a_knots, float), np.asarray(b_knots, float)
        if len(a_knots) == 1:
            a, b = a_knots, b_knots
        else:
            t = np.arange((len(a_knots) - 1) * TABLE_SUBSTEPS + 1) / TABLE_SUBSTEPS
            k = np.arange(len(a_knots))
            a, b = np.interp(t, k, a_knots), np.interp(t, k, b_knots)
        return track_sites(self._model, self._task(a, b), self._joints, start,
                           tol=IK_TOLERANCE, steps_per_frame=TABLE_STEPS_PER_FRAME,
                           first_frame_steps=first_steps, weights=self._weights)

    def postures(self, a: np.ndarray, b: np.ndarray) -> dict[str, np.ndarray]:
        """Posture-site positions (T, 3) for coordinates (T,), bilinear in the grid (clamped)."""
        a = np.clip(np.asarray(a, dtype=np.float64), self.grid_a[0], self.grid_a[-1])
        b = np.clip(np.asarray(b, dtype=np.float64), self.grid_b[0], self.grid_b[-1])
        i = np.clip(np.searchsorted(self.grid_a, a, side="right") - 1, 0, len(self.grid_a) - 2)
        j = np.clip(np.searchsorted(self.grid_b, b, side="right") - 1, 0, len(self.grid_b) - 2)
        wa = ((a - self.grid_a[i]) / (self.grid_a[i + 1] - self.grid_a[i]))[:, None, None]
        wb = ((b - self.grid_b[j]) / (self.grid_b[j + 1] - self.grid_b[j]))[:, None, None]
        p = self.positions
        value = ((1 - wa) * (1 - wb) * p[i, j] + wa * (1 - wb) * p[i + 1, j]
                 + (1 - wa) * wb * p[i, j + 1] + wa * wb * p[i + 1, j + 1])
        return {site: value[:, k] for k, site in enumerate(self.sites)}


@dataclass(frozen=True, eq=False)
class _Setup:
    """What a performance on one body and bow setting needs, built once and cached."""

    model: mujoco.MjModel
    home: np.ndarray
    bow: BowGeometry
    finger: FingerGeometry
    home_bow: tuple[float, float]
    home_finger: tuple[float, float]
    right_table: PostureTable
    left_table: PostureTable
    right_weights: dict[str, float]
    left_weights: dict[str, float]


@functools.lru_cache(maxsize=16)
def _setup(body: BodyScale | None, bridge_distance: float, tilt: float) -> _Setup:
    model = load_model(scale=body)
    _check_thorax_carries_violin_and_arms(model)
    violinist = Violinist(model)
    home = violinist.home_qpos()
    data = violinist.forward(home)
    bow = BowGeometry(model, data, bridge_distance, tilt)
    finger = FingerGeometry(model, data)
    contact = bow_contact(model, data)
    home_bow = (float(STRINGS.index(contact.nearest)), float(np.clip(contact.position, 0, 1)))
    home_finger = finger.locate(data.site_xpos[violinist.site_id(FINGER_SITE)])
    right_weights = dict(BOW_TARGET_WEIGHTS, **{s: POSTURE_WEIGHT for s in RIGHT_POSTURE_SITES})
    left_weights = {FINGER_SITE: 1.0, **{s: POSTURE_WEIGHT for s in LEFT_POSTURE_SITES}}
    right_table = PostureTable(
        model, home, RIGHT_ARM_JOINTS, lambda s, u: bow.targets(s, u, np.zeros(len(s))),
        dict(BOW_TARGET_WEIGHTS), RIGHT_POSTURE_SITES, RIGHT_TABLE_STRINGS,
        RIGHT_TABLE_POSITIONS, home_bow)
    left_table = PostureTable(
        model, home, LEFT_ARM_JOINTS,
        lambda lane, place: {FINGER_SITE: finger.targets(lane, place, np.zeros(len(lane)))},
        None, LEFT_POSTURE_SITES, LEFT_TABLE_STRINGS, LEFT_TABLE_POSITIONS, home_finger)
    return _Setup(model=model, home=home, bow=bow, finger=finger, home_bow=home_bow,
                  home_finger=home_finger, right_table=right_table, left_table=left_table,
                  right_weights=right_weights, left_weights=left_weights)


# --- helpers ------------------------------------------------------------------------------
def _track(model: mujoco.MjModel, targets: dict[str, np.ndarray], joints: Sequence[str],
           start: np.ndarray, weights: dict[str, float] | None, steps: int, bar) -> np.ndarray:
    """:func:`sim.ik.track_sites` in chunks of :data:`PROGRESS_CHUNK` frames (to move the
    progress bar); the result equals one call over all frames."""
    T = len(next(iter(targets.values())))
    out = np.empty((T, model.nq))
    q = start
    for a in range(0, T, PROGRESS_CHUNK):
        b = min(T, a + PROGRESS_CHUNK)
        chunk = track_sites(model, {k: v[a:b] for k, v in targets.items()}, joints, q,
                            tol=IK_TOLERANCE, steps_per_frame=steps,
                            first_frame_steps=FIRST_FRAME_STEPS if a == 0 else steps,
                            weights=weights)
        out[a:b] = chunk
        q = chunk[-1]
        bar.update(max(0, b - max(a, LEAD_IN_FRAMES)))
    return out


def _smooth(signal: np.ndarray, kernel: np.ndarray) -> np.ndarray:
    """Centred convolution with a normalised odd-length ``kernel``, edges held."""
    half = len(kernel) // 2
    padded = np.pad(signal, half, mode="edge")
    return np.convolve(padded, kernel / kernel.sum(), mode="valid")


def _limit_steps(signal: np.ndarray, max_step: float, max_passes: int = 64) -> np.ndarray:
    """Spread steps larger than ``max_step`` over the neighbouring frames, symmetrically: each
    pass moves both ends of every too-large step toward each other by half the excess."""
    out = signal.astype(np.float64).copy()
    for _ in range(max_passes):
        step = np.diff(out)
        excess = np.abs(step) - max_step
        bad = excess > 1e-12
        if not bad.any():
            break
        shift = np.where(bad, 0.5 * np.sign(step) * excess, 0.0)
        out[:-1] += shift
        out[1:] -= shift
    return out


def _ramped(mask: np.ndarray, fps: float) -> np.ndarray:
    """(T,) in [0, 1]: 1 inside ``mask`` farther than :data:`LIFT_RAMP_S` from its edges,
    rising and falling smoothly (smoothstep) across that time, 0 outside."""
    ramp = max(1.0, LIFT_RAMP_S * fps)
    return _smoothstep(np.minimum(1.0, _distance_from(~mask) / ramp))


def _distance_from(mask: np.ndarray) -> np.ndarray:
    """(T,) frames from each frame to the nearest frame where ``mask`` is True (0 there; inf
    when ``mask`` is all False)."""
    index = np.arange(mask.size, dtype=np.float64)
    last = np.maximum.accumulate(np.where(mask, index, -np.inf))
    following = np.minimum.accumulate(np.where(mask, index, np.inf)[::-1])[::-1]
    return np.minimum(index - last, following - index)


def _smoothstep(x: np.ndarray) -> np.ndarray:
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


def _unit_rows(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def _check_thorax_carries_violin_and_arms(model: mujoco.MjModel) -> None:
    """The violin (without joints) and both upper arms must hang from one body."""
    parents = {int(model.body_parentid[model.body(name).id])
               for name in ("violin", "r_upper_arm", "l_upper_arm")}
    if len(parents) != 1 or int(model.body_jntnum[model.body("violin").id]) != 0:
        raise PerformerError("the performer needs the violin (without joints) and both upper "
                             "arms attached to one body")


@functools.lru_cache(maxsize=1)
def _shipped_scale() -> BodyScale:
    return BodyScale.of(load_model(scene=False))
