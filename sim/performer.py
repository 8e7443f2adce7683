"""The score-informed performer: notes -> the MuJoCo violinist playing them, frame by frame.

:func:`perform` turns notes (seconds, MIDI pitch) into kinematically exact motion of the body
in :mod:`violinist.sim.body`:

The stages live in modules of their own: the per-frame paths in :mod:`violinist.sim.playing_paths`,
the bow and finger geometry in :mod:`violinist.sim.playing_geometry`, the posture tables in
:mod:`violinist.sim.posture_table` and the per-body set-up in :mod:`violinist.sim.performer_setup`;
this module holds the performer's style and the performing.

1. **Plan.** :func:`violinist.sim.bowing_plan.plan_bowing` decides strings, bow position, direction
   and speed, the left hand's stopping place (with vibrato) and the torso sway, frame by frame.
2. **Bow path.** The bowed string becomes a continuous *string coordinate* ``s`` (0 = G ..
   3 = E; ``i + 0.5`` is the double stop on strings ``i`` and ``i + 1``). At the seven knots
   ``0, 0.5, .., 3`` :func:`violinist.sim.bow.bowing_frame` gives where and how the hair must lie;
   between knots the hair's direction and normal blend from one knot's to the next (the bow rolls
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
3. **Left hand.** The hand is placed by the plan's position, read from the left arm's
   :class:`PostureTable` (string coordinate x stopping place): there the arm, the four
   fingers and the thumb were solved together, once per body, for the fingertips on the
   string at the position's notes, the elbow drawn weakly under the violin
   (:data:`violinist.sim.performer_setup.LEFT_ELBOW_AIM_M`) and the arm, the hand and its
   phalanges kept clear of the violin (:func:`violinist.sim.performer_setup.left_hand_clearance`:
   a pad may press its flesh on the fingerboard), so the knuckles stand beside the
   fingerboard and the fingers arch over it. Each frame starts the IK of the arm, the fingers
   and the thumb from the table's pose (bilinear) over the hand's string
   (:func:`violinist.sim.playing_paths.hand_lane`: a double stop's or a chord's the middle of
   its stopped strings): the plan's
   finger (and a double stop's second finger) lies with its tip (site ``left_<finger>_tip``)
   on the string's surface at the plan's ``finger_position`` (with its glides and vibrato);
   the other fingers rest :attr:`PerformerStyle.finger_lift_m` above the hand's string over
   their own notes in the position, as all four do while an open string sounds, with a
   small weight (:data:`RESTING_TIP_WEIGHT`), so the arm turns the hand for the stopping
   fingers; the table's elbow, wrist, two knuckles and thumb tip are weak posture targets
   (the thumb moves where the clearance pushes it and comes back); the clearance holds. A
   frame whose stopping fingertip is still more than 2 mm off its note gets more iterations
   with that fingertip weighted higher (:data:`STOP_REACH`).
4. **Right arm by IK.** :func:`violinist.sim.ik.track_sites` solves the right arm for the three
   bow sites (weights :data:`violinist.sim.bow.BOW_TARGET_WEIGHTS`), each frame warm-started
   from the previous one, inside the joint limits. The arm has more joints than these targets
   fix (the elbow's swivel), and warm-started IK lets that free direction drift with the path
   taken. So the arm also follows a weak elbow target read from a :class:`PostureTable`: the
   arm's poses over a grid of string coordinate x bow position, solved once per body along
   fixed sweeps from the ``home`` pose. The same bow placement then always gives the same
   arm posture. Each arm reaches the first frame from the home pose along an interpolated
   lead-in. The two arms' tracks share nothing: on long pieces the right arm's runs in a
   forked process beside the left hand's (``parallel``), with ``refine_right`` (a policy
   driving the arm) after it there.
5. **Torso.** The plan's sway (lateral bend, flex, twist) is added to the spine joints of the
   home pose and clamped into their ranges; the neck keeps the home posture (the chin stays on
   the chinrest).
6. **Skeleton.** The 15 joints are read from the body's sites
   (:meth:`violinist.sim.body.Violinist.skeleton_sequence`), so bone lengths are exact.

The violin and both upper arms hang from one body (the thorax), so the arm joint angles that
put the bow on a string do not depend on the torso's pose: the arm IK runs in the home torso
pose, and the sway, which moves the thorax, carries violin, shoulders and arms together
(:func:`perform` checks that the model is built this way). Everything is deterministic: the
same notes, style and seed give the same ``qpos``.
"""

from __future__ import annotations

import functools
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, fields, replace

import numpy as np

import violinist.sim  # noqa: F401  (sets MUJOCO_GL before mujoco is imported)
import mujoco

from violinist.models.errors import PerformerError
from violinist.models.music import FPS, STRINGS
from violinist.models.notes import Note
from violinist.models.skeleton import SkeletonSequence
from violinist.sim.body import (LEFT_FINGER_TIPS, RIGHT_ARM_JOINTS, BodyScale, Violinist,
                                load_model)
from violinist.sim.bow import DEFAULT_BRIDGE_DISTANCE
from violinist.sim.bowing_plan import BowingPlan, PlayingStyle, plan_bowing
from violinist.sim.checks import kinematic_report
from violinist.sim.ik import Clearance, Reach, track_sites
from violinist.sim.performer_setup import (LEFT_HAND_JOINTS, POSTURE_WEIGHT, PerformerSetup,
                                          performer_setup)
from violinist.sim.playing_paths import (bow_lift_profile, bow_positions, bow_string_coordinate,
                                         finger_paths, hand_lane, hand_places,
                                         within_frog_reach)
from violinist.sim.posture_table import FIRST_FRAME_STEPS, IK_TOLERANCE
from violinist.sim.side_process import Beside, can_fork, worth_forking

# --- IK -------------------------------------------------------------------------------------
LEAD_IN_FRAMES = 40
"""IK frames that carry each arm from the home pose to the performance's first pose."""
RIGHT_STEPS_PER_FRAME = 6
"""Right-arm IK iterations per frame (warm-started from the previous frame). The posture
targets are never met exactly, so every frame runs them all."""
LEFT_STEPS_PER_FRAME = 4
"""IK iterations per frame of the left arm and fingers (from the posture table's pose)."""
STOPPING_TIP_WEIGHT = 3.0
"""IK weight of a stopping fingertip's target (the clearance rows weigh
:data:`violinist.sim.performer_setup.LEFT_CLEARANCE_WEIGHT`, the table's posture sites
:data:`violinist.sim.performer_setup.POSTURE_WEIGHT`): the arm turns the hand for the
fingers on the strings."""
RESTING_TIP_WEIGHT = 0.2
"""IK weight of a resting fingertip's target: it follows as the hand allows."""
STOP_REACH = Reach({}, tol_m=0.002, depth_m=0.003, max_steps=16, boost=10.0, restart=True)
"""What a left-hand frame must reach before its IK stops (:class:`violinist.sim.ik.Reach`):
each stopping fingertip within 2 mm of its stopping point and no phalanx more than 3 mm past
its clearance. A frame left short after :data:`LEFT_STEPS_PER_FRAME` iterations gets up to 16
more with the stopping fingertips weighted 10 times higher: where the hand's posture targets
or the clearance pull a finger off its note (a first finger reaching back toward the nut, a
double stop's second finger), the finger wins. Most frames need none. A frame still more
than 3 mm inside is solved again from the posture table's pose there, the better kept: after
a shift of half the string in one frame (a transcribed E6 between two B-flats of first
position, in the Borea), the track warm-started from the high hand kept the first finger's
tip phalanx 6 mm inside the fingerboard for ten frames."""
PROGRESS_CHUNK = 256
"""Frames per IK call when a progress bar is shown."""

SWAY_JOINTS: tuple[str, ...] = ("spine_bend", "spine_flex", "spine_twist")
"""Spine joints that take the plan's sway columns (lateral bend, flex, twist), in that order."""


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
    """Height of the resting fingertips above the string (every finger while an open string
    sounds)."""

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
    per-frame annotations: ``string`` (bowed string, index 0-3 into ``violinist.sim.bow.STRINGS``,
    the lower one of a double stop, -1 when nothing sounds), ``double_stop`` (bool),
    ``bow_direction`` (+1 down, -1 up, 0 none), ``bow_position`` (0 frog .. 1 tip),
    ``bow_speed`` (m/s along the hair), ``sounding`` (bool), ``pitch`` (top sounding MIDI
    pitch, 0 in rests), ``finger_position`` (stopping place, fraction of the string from the
    nut, 0 open), ``left_string`` (the string the finger is on), ``finger`` (the finger that
    stops it: 0 open, 1 index .. 4 little), ``position`` (the hand's position, 1 first ..),
    ``second_string``, ``second_finger``, ``second_finger_position`` (a double stop's other
    stopped note: string -1, finger 0 and place 0 where none), the same with ``third_`` and
    ``fourth_`` (a chord's lower stopped notes, from the top) and ``qpos``; ``plan`` the
    bowing plan; ``model`` the body it was played on (shared by the performances of one body:
    copy it before changing it); ``timings`` seconds per stage.
    """

    qpos: np.ndarray
    skeleton: SkeletonSequence
    plan: BowingPlan
    style: PerformerStyle
    model: mujoco.MjModel
    timings: dict[str, float] = field(default_factory=dict)
    refined_qpos: np.ndarray | None = None
    """(T, nq) ``qpos`` with the right arm that :func:`perform`'s ``refine_right`` gave."""

    @property
    def num_frames(self) -> int:
        return int(self.qpos.shape[0])

    @property
    def string_names(self) -> list[str]:
        """Per frame, the strings that should sound: ``"A"``, ``"DA"``, ``""`` in rests."""
        return string_names(self.skeleton.annotations["string"],
                            self.skeleton.annotations["double_stop"])

    def report(self) -> dict:
        """:func:`violinist.sim.checks.kinematic_report` of this performance against its
        annotations."""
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


@dataclass(frozen=True, eq=False)
class PlayedPiece:
    """One performance as an item to split by piece
    (:func:`violinist.models.datasets.split_by_piece`): its ``piece`` and its skeleton ``joints``
    (T, 15, 3) m."""

    piece: str
    joints: np.ndarray


def perform_in_styles(recordings: Sequence, styles: int, seed: int) -> list[PlayedPiece]:
    """Every recording's notes (``.notes``, ``.piece``: e.g.
    :class:`violinist.models.datasets.BachRecording`) played in ``styles`` random playing styles on
    the shipped body: recording ``i``'s style ``k`` is :func:`random_style` of
    ``seed + 100 i + k`` (its body left out) and its motion seed ``seed + k``."""
    played = []
    for i, rec in enumerate(recordings):
        for k in range(styles):
            style = replace(random_style(seed + 100 * i + k), body=None)
            played.append(PlayedPiece(rec.piece, perform(rec.notes, style, seed=seed + k)
                                      .skeleton.joints))
    return played


def perform(notes: Sequence[Note], style: PerformerStyle = PerformerStyle(), *, seed: int = 0,
            fps: float = FPS, num_frames: int | None = None,
            progress: bool = False, parallel: bool | None = None,
            refine_right: Callable[[np.ndarray], np.ndarray] | None = None) -> Performance:
    """Play ``notes`` (seconds) on the violinist of ``style``.

    ``num_frames`` fixes the length (e.g. to a recording's ``n_samples // 1470``; see
    :func:`violinist.sim.bowing_plan.plan_bowing`). ``progress`` shows a tqdm bar over the IK
    frames. ``parallel`` runs the right arm's IK in a second process beside the left hand's
    (None: where :func:`violinist.sim.side_process.worth_forking` says so: 30 s or more, two
    cores or more, not inside a daemonic process); the result is the same. ``refine_right``,
    given body poses (T, nq) with the right arm's track and the torso's sway (the left hand
    at home), returns poses whose right-arm joints go into ``Performance.refined_qpos`` (e.g.
    a policy driving the arm toward them); it runs after the right arm's IK, beside the left
    hand's where ``parallel``. Raises ScoreError for notes the plan cannot play,
    PerformerError for a bad style or model.
    """
    if not isinstance(style, PerformerStyle):
        raise PerformerError(f"style must be a PerformerStyle, got {type(style).__name__}")
    timings: dict[str, float] = {}
    clock = time.perf_counter()
    plan = plan_bowing(list(notes), style.playing, fps=fps, seed=seed, num_frames=num_frames)
    timings["plan"] = time.perf_counter() - clock

    clock = time.perf_counter()
    setup = performer_setup(style.body, style.bridge_distance_m, style.bow_tilt_rad)
    timings["setup"] = time.perf_counter() - clock

    clock = time.perf_counter()
    T = plan.num_frames
    coordinate = bow_string_coordinate(plan, setup.bow.touch_ranges)
    bow_position = _played_bow_positions(setup, plan, coordinate)
    right_targets = _right_arm_targets(setup, plan, style, coordinate, bow_position)
    arm, left_postures = _left_hand_poses(setup, plan)
    left_targets, left_weights, stopping = _finger_targets(setup, plan, style)
    left_targets.update(left_postures)
    timings["targets"] = time.perf_counter() - clock

    from tqdm import tqdm  # imported here: the library stays light to import

    bar = tqdm(total=2 * T, unit="frame", desc="performer", disable=not progress, leave=False)

    def right_arm(bar) -> tuple[np.ndarray, np.ndarray | None, dict[str, float]]:
        clock = time.perf_counter()
        track = _track(setup.model, right_targets, RIGHT_ARM_JOINTS, setup.home,
                       setup.right_weights, RIGHT_STEPS_PER_FRAME, bar,
                       setup.right_clearance)[LEAD_IN_FRAMES:]
        seconds = {"right_arm": time.perf_counter() - clock}
        refined = None
        if refine_right is not None:
            clock = time.perf_counter()
            poses = _assemble(setup, plan, right=track)
            refined = np.asarray(refine_right(poses), dtype=np.float64)
            if refined.shape != poses.shape:
                raise PerformerError(f"the right arm's refiner gave {refined.shape} poses for "
                                     f"{poses.shape}")
            seconds["refine"] = time.perf_counter() - clock
        return track, refined, seconds

    parallel = worth_forking(T) if parallel is None else parallel and can_fork()
    side = None
    try:
        clock = time.perf_counter()
        if parallel:
            side = Beside(lambda: right_arm(None), name="violinist-right-arm")
        else:
            right, refined, seconds = right_arm(bar)
            timings.update(seconds)
            clock = time.perf_counter()
        left = _track(setup.model, left_targets, LEFT_HAND_JOINTS, arm[0],
                      {site: POSTURE_WEIGHT for site in left_postures}, LEFT_STEPS_PER_FRAME,
                      bar, setup.left_clearance, base=arm, frame_weights=left_weights,
                      reach=replace(STOP_REACH, sites=stopping))[LEAD_IN_FRAMES:]
        timings["left_arm"] = time.perf_counter() - clock
        if side is not None:
            right, refined, seconds = side.result()
            timings.update(seconds)
            bar.update(T)
            timings["arms"] = time.perf_counter() - clock  # both, side by side
    finally:
        if side is not None:
            side.stop()
        bar.close()

    clock = time.perf_counter()
    violinist = Violinist(setup.model)
    qpos = _assemble(setup, plan, right=right, left=left)
    joints = violinist.skeleton_sequence(qpos)
    timings["skeleton"] = time.perf_counter() - clock
    if refined is not None:
        adr = violinist.qpos_addresses(RIGHT_ARM_JOINTS)
        refined_qpos = qpos.copy()
        refined_qpos[:, adr] = refined[:, adr]
        refined = refined_qpos

    annotations = _annotations(plan, qpos, bow_position)
    skeleton = SkeletonSequence(joints, fps=plan.fps, annotations=annotations)
    return Performance(qpos=qpos, skeleton=skeleton, plan=plan, style=style,
                       model=setup.model, timings=timings, refined_qpos=refined)


def _assemble(setup: PerformerSetup, plan: BowingPlan, *, right: np.ndarray,
              left: np.ndarray | None = None) -> np.ndarray:
    """Body poses (T, nq): the home pose with the right arm's joints of the track ``right``
    (T, nq), the left hand's of ``left`` (T, nq; None: at home) and the plan's sway."""
    violinist = Violinist(setup.model)
    qpos = np.tile(setup.home, (len(right), 1))
    for joints, track in ((RIGHT_ARM_JOINTS, right), (LEFT_HAND_JOINTS, left)):
        if track is not None:
            adr = violinist.qpos_addresses(joints)
            qpos[:, adr] = track[:, adr]
    sway_adr = violinist.qpos_addresses(SWAY_JOINTS)
    lo, hi = violinist.joint_ranges(SWAY_JOINTS).T
    qpos[:, sway_adr] = np.clip(setup.home[sway_adr] + plan.sway, lo, hi)
    return qpos


def _lead_in(start: float, first: float) -> np.ndarray:
    """(LEAD_IN_FRAMES,) from the home pose's value to the first frame's, linearly."""
    return start + np.linspace(0.0, 1.0, LEAD_IN_FRAMES) * (first - start)


def _right_arm_targets(setup: PerformerSetup, plan: BowingPlan, style: PerformerStyle,
                       coordinate: np.ndarray, position: np.ndarray) -> dict[str, np.ndarray]:
    """(LEAD_IN_FRAMES + T, 3) targets of the bow's sites and the right elbow's posture, for
    the bow's string ``coordinate`` (T,) and its ``position`` along the hair (T,)."""
    lift = style.bow_lift_m * bow_lift_profile(plan)
    home_s, home_u = setup.home_bow
    s = np.concatenate([_lead_in(home_s, coordinate[0]), coordinate])
    u = np.concatenate([_lead_in(home_u, position[0]), position])
    lift = np.concatenate([_lead_in(0.0, lift[0]), lift])
    targets = setup.bow.targets(s, u, lift)
    raised = lift[:, None] * setup.bow.frame(s)[2]
    for site, path in setup.right_table.postures(s, u).items():
        targets[site] = path + raised
    return targets


def _left_hand_poses(setup: PerformerSetup, plan: BowingPlan
                     ) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """The left posture table read at the plan's hand place
    (:func:`violinist.sim.playing_paths.hand_places`) over the stopping finger's string, or the
    middle of a double stop's or a chord's stopped strings
    (:func:`violinist.sim.playing_paths.hand_lane`): (LEAD_IN_FRAMES + T, nq) the home pose
    with the left arm's, fingers' and thumb's joints from the table (the IK's start), and
    the positions (LEAD_IN_FRAMES + T, 3) there of the table's posture sites (elbow, wrist,
    two knuckles, thumb tip: the IK's posture targets). The lead-in moves
    the joints linearly from the home pose to the first frame's and holds the first frame's
    postures."""
    lane, place = hand_lane(plan), hand_places(plan)
    poses = setup.left_table.pose_values(lane, place)
    out = np.tile(setup.home, (LEAD_IN_FRAMES + plan.num_frames, 1))
    adr = Violinist(setup.model).qpos_addresses(LEFT_HAND_JOINTS)
    lead = np.linspace(0.0, 1.0, LEAD_IN_FRAMES)[:, None]
    start = setup.home[adr]
    out[:LEAD_IN_FRAMES, adr] = start + lead * (poses[0, adr] - start)
    out[LEAD_IN_FRAMES:, adr] = poses[:, adr]
    postures = {site: np.concatenate([np.repeat(path[:1], LEAD_IN_FRAMES, axis=0), path])
                for site, path in setup.left_table.postures(lane, place).items()}
    return out, postures


def _finger_targets(setup: PerformerSetup, plan: BowingPlan, style: PerformerStyle
                    ) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray],
                               dict[str, np.ndarray]]:
    """(LEAD_IN_FRAMES + T, 3) targets of the four fingertips
    (:func:`violinist.sim.playing_paths.finger_paths`): on the string where they stop, the
    style's finger lift above it where they rest; the lead-in carries each from its home
    place. And their IK weights per frame, (LEAD_IN_FRAMES + T,): :data:`STOPPING_TIP_WEIGHT`
    on the string, :data:`RESTING_TIP_WEIGHT` lifted, in between as a finger rises or
    settles. And the frames (LEAD_IN_FRAMES + T,) bool in which each is down on its
    string."""
    lane, place, lift = finger_paths(plan)
    home = Violinist(setup.model).site_positions(setup.home, LEFT_FINGER_TIPS)
    targets, weights, stopping = {}, {}, {}
    for f, site in enumerate(LEFT_FINGER_TIPS):
        path = setup.finger.targets(lane[f], place[f], style.finger_lift_m * lift[f])
        lead = home[f] + np.linspace(0.0, 1.0, LEAD_IN_FRAMES)[:, None] * (path[0] - home[f])
        targets[site] = np.concatenate([lead, path])
        weight = STOPPING_TIP_WEIGHT - (STOPPING_TIP_WEIGHT - RESTING_TIP_WEIGHT) * lift[f]
        weights[site] = np.concatenate([np.full(LEAD_IN_FRAMES, weight[0]), weight])
        stopping[site] = np.concatenate([np.zeros(LEAD_IN_FRAMES, dtype=bool), lift[f] == 0])
    return targets, weights, stopping


def _played_bow_positions(setup: PerformerSetup, plan: BowingPlan, coordinate: np.ndarray
                          ) -> np.ndarray:
    """(T,) the contact point along the hair (0 frog .. 1 tip) the bow is played at, for the
    bow's string ``coordinate`` (T,): the plan's
    (:func:`violinist.sim.playing_paths.bow_positions`) kept within the body's reach at the
    frog (:func:`violinist.sim.playing_paths.within_frog_reach`)."""
    lifted = bow_lift_profile(plan) > 0
    return within_frog_reach(bow_positions(plan), coordinate, lifted,
                             setup.right_table.grid_a, setup.frog_limit)


def _annotations(plan: BowingPlan, qpos: np.ndarray, bow_position: np.ndarray
                 ) -> dict[str, np.ndarray]:
    """The per-frame annotations of :class:`Performance` (see there)."""
    sounding = plan.sounding.copy()
    return {
        "string": np.where(sounding, plan.string_index, -1).astype(np.int8),
        "double_stop": plan.double_stop & sounding,
        "bow_direction": plan.bow_direction.astype(np.int8),
        "bow_position": bow_position.astype(np.float32),
        "bow_speed": plan.bow_speed.astype(np.float32),
        "sounding": sounding,
        "pitch": plan.pitch.astype(np.int16),
        "finger_position": plan.finger_position.astype(np.float32),
        "left_string": plan.left_string_index.astype(np.int8),
        "finger": plan.finger.astype(np.int8),
        "position": plan.position.astype(np.int8),
        # second_, third_, fourth_ string, finger and finger_position: the other stops.
        **{key: value for name, string, finger, place in plan.other_stops()
           for key, value in ((f"{name}_string", string.astype(np.int8)),
                              (f"{name}_finger", finger.astype(np.int8)),
                              (f"{name}_finger_position", place.astype(np.float32)))},
        "qpos": qpos.astype(np.float32),
    }


# --- helpers ------------------------------------------------------------------------------
def _track(model: mujoco.MjModel, targets: dict[str, np.ndarray], joints: Sequence[str],
           start: np.ndarray, weights: dict[str, float] | None, steps: int, bar,
           clearance: Clearance | None = None, base: np.ndarray | None = None,
           frame_weights: dict[str, np.ndarray] | None = None,
           reach: Reach | None = None) -> np.ndarray:
    """:func:`violinist.sim.ik.track_sites` in chunks of :data:`PROGRESS_CHUNK` frames (to move the
    progress bar, when ``bar`` is given); the result equals one call over all frames. ``base``
    (T, nq) sets the joints not moved, ``frame_weights`` (T,) per site the sites' weights,
    frame by frame."""
    T = len(next(iter(targets.values())))
    out = np.empty((T, model.nq))
    q = start
    for a in range(0, T, PROGRESS_CHUNK):
        b = min(T, a + PROGRESS_CHUNK)
        chunk = track_sites(model, {k: v[a:b] for k, v in targets.items()}, joints, q,
                            tol=IK_TOLERANCE, steps_per_frame=steps,
                            first_frame_steps=FIRST_FRAME_STEPS if a == 0 else steps,
                            weights=weights, clearance=clearance,
                            base=None if base is None else base[a:b],
                            frame_weights=None if frame_weights is None else
                            {k: v[a:b] for k, v in frame_weights.items()},
                            reach=None if reach is None else
                            replace(reach, sites={k: v[a:b] for k, v in reach.sites.items()}))
        out[a:b] = chunk
        q = chunk[-1]
        if bar is not None:
            bar.update(max(0, b - max(a, LEAD_IN_FRAMES)))
    return out


@functools.lru_cache(maxsize=1)
def _shipped_scale() -> BodyScale:
    return BodyScale.of(load_model(scene=False))

