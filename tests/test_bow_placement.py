"""Bow placement: the hand joints put the hair on a string without moving the wrist."""

from pathlib import Path

import numpy as np
import pytest

from violinist.models.excerpts import builtin_excerpt
from violinist.models.skeleton import RIGHT_ELBOW, RIGHT_WRIST
from violinist.sim.body import Violinist
from violinist.models.music import STRINGS
from violinist.sim.bow import bow_contact
from violinist.sim.bow_grip import GRIP_JOINTS, BowGrip, finger_flex_target
from violinist.sim.bow_placement import ARM_JOINTS, HAND_JOINTS, BowPlacementError, place_bow
from violinist.sim.checks import kinematic_report
from violinist.sim.performer import perform


@pytest.fixture(scope="module")
def scrambled():
    """The performer's three-note motion with the hand joints reset to the home pose."""
    body = Violinist()
    qpos = perform(builtin_excerpt("three_notes")).qpos.copy()
    adr = body.qpos_addresses(HAND_JOINTS)
    qpos[:, adr] = body.home_qpos()[adr]
    return body, qpos


def test_hair_touches_the_chosen_string_in_every_frame(scrambled):
    body, qpos = scrambled
    placed = place_bow(body.model, qpos)
    touching = []
    for q, s in zip(placed.qpos, placed.string):
        body.forward(q)
        touching.append(STRINGS[s] in bow_contact(body.model, body.data).strings)
    assert np.mean(touching) >= 0.95
    assert np.median(placed.gap) < 1e-3


def test_wrist_and_elbow_do_not_move_and_limits_hold(scrambled):
    body, qpos = scrambled
    placed = place_bow(body.model, qpos, arm_joints=())  # the hand joints alone
    before = body.skeleton_sequence(qpos)
    after = body.skeleton_sequence(placed.qpos)
    for joint in (RIGHT_ELBOW, RIGHT_WRIST):
        assert np.abs(after[:, joint] - before[:, joint]).max() < 1e-6
    moved = HAND_JOINTS + GRIP_JOINTS  # the hand's, and the bow hand's fingers and thumb
    adr = body.qpos_addresses(moved)
    ranges = body.joint_ranges(moved)
    assert np.all(placed.qpos[:, adr] >= ranges[:, 0])
    assert np.all(placed.qpos[:, adr] <= ranges[:, 1])
    others = np.setdiff1d(np.arange(body.model.nq), adr)
    assert np.array_equal(placed.qpos[:, others], qpos[:, others])


def test_the_fingers_flex_toward_the_frog_and_straighten_toward_the_tip(scrambled):
    """The bow hand's fingers take their stroke's angle for where the hair meets the string
    (within a frame's lag), the thumb follows them, and the hair still meets its string."""
    body, qpos = scrambled
    placed = place_bow(body.model, qpos)
    grip = BowGrip(body.model)
    fraction = []
    for q in placed.qpos:
        body.forward(q)
        fraction.append(bow_contact(body.model, body.data).position)
    fraction = np.array(fraction)
    fingers = placed.qpos[:, grip.fingers]
    assert np.ptp(fraction) > 0.4  # the bow travels: the stroke has something to follow
    # From the second frame on (the first from the pose given).
    assert np.abs(fingers - finger_flex_target(fraction))[1:].max() < np.radians(2.0)
    frog, tip = fraction < np.quantile(fraction, 0.25), fraction > np.quantile(fraction, 0.75)
    assert fingers[frog].mean() - fingers[tip].mean() > np.radians(5.0)
    assert np.allclose(grip.hold(placed.qpos.copy()), placed.qpos)  # the thumb follows
    assert np.median(placed.gap) < 1e-3


def test_without_the_finger_stroke_the_grip_keeps_the_poses(scrambled):
    body, qpos = scrambled
    placed = place_bow(body.model, qpos, finger_stroke=False)
    adr = body.qpos_addresses(GRIP_JOINTS)
    assert np.array_equal(placed.qpos[:, adr], qpos[:, adr])


def test_the_arm_reaches_where_the_hand_at_its_limits_falls_short():
    """The performer's three notes with the upper arm swung forward (shoulder flexion +0.3
    rad) in frames 20-29, as a lagging refiner might leave it: the hand's joints alone leave
    the hair 9 mm short of its sounding point there; with the arm's joints the hair is on
    its string in every frame, and the arm's correction is carried in and out over
    REACH_EASE_FRAMES frames on each side (smaller the further out), the arm as given
    elsewhere."""
    from violinist.sim.bow import CONTACT_TOLERANCE
    from violinist.sim.bow_placement import REACH_EASE_FRAMES, REACH_RETRY_M

    body = Violinist()
    played = perform(builtin_excerpt("three_notes"))
    arm = body.qpos_addresses(ARM_JOINTS)
    qpos = played.qpos.copy()
    qpos[20:30, arm[ARM_JOINTS.index("r_shoulder_flex")]] += 0.3
    plan = played.plan.string_index
    hand_only = place_bow(body.model, qpos, strings=plan, arm_joints=())
    assert hand_only.gap[20:30].max() > 5 * REACH_RETRY_M
    placed = place_bow(body.model, qpos, strings=plan)
    assert placed.gap.max() < CONTACT_TOLERANCE
    moved = np.abs(placed.qpos[:, arm] - qpos[:, arm]).max(axis=1)
    reached = np.flatnonzero(moved > 1e-9)
    assert reached.min() >= 20 - REACH_EASE_FRAMES and reached.max() < 30 + REACH_EASE_FRAMES
    first = reached.min()
    assert 0 < moved[first] < moved[first + 1] < moved[first + 2]
    ranges = body.joint_ranges(ARM_JOINTS)
    assert np.all(placed.qpos[:, arm] >= ranges[:, 0])
    assert np.all(placed.qpos[:, arm] <= ranges[:, 1])


def test_the_arm_moves_only_where_the_hand_cannot_keep_clear_or_reach(scrambled):
    from violinist.sim.body import RIGHT_ARM_JOINTS
    from violinist.sim.bow_placement import placement_clearance

    body, qpos = scrambled
    placed = place_bow(body.model, qpos)
    adr = body.qpos_addresses(RIGHT_ARM_JOINTS)
    others = np.setdiff1d(np.arange(body.model.nq),
                          np.concatenate([adr, body.qpos_addresses(GRIP_JOINTS)]))
    assert np.array_equal(placed.qpos[:, others], qpos[:, others])
    ranges = body.joint_ranges(RIGHT_ARM_JOINTS)
    assert np.all(placed.qpos[:, adr] >= ranges[:, 0])
    assert np.all(placed.qpos[:, adr] <= ranges[:, 1])
    # At home nothing comes near the margin: the arm stays where it is.
    home = np.tile(body.home_qpos(), (5, 1))
    assert placement_clearance(body.model).pairs
    at_home = place_bow(body.model, home)
    arm = body.qpos_addresses(ARM_JOINTS)
    assert np.array_equal(at_home.qpos[:, arm], home[:, arm])


def test_a_string_crossing_at_the_frog_keeps_the_frog_out_of_the_violin():
    """40 frames of a real recording (MinJi Kim, BWV 1003 mov. 3, Bach Violin Dataset, CC BY
    3.0, frames 1883-1922) as the true notes -> performer + DDPG play them before the bow
    placement, near the frog on the A and E strings, with the upper arm lowered 0.25 rad
    (shoulder abduction, the elbow dropped as a lagging policy drops it; the arm as played
    keeps clear there). The hand joints alone put the forearm into the violin's body and
    the grip's fingers into the waist; with the clearance no frame is more than 5 mm inside,
    and the hair stays on its string in every sounding frame (the arm's joints reach where
    the hand's, at their limits, fall short: before they did, 3 of the 40 frames were 12 mm
    off). Without the grip's fingers in the clearance, the thumb enters the waist."""
    import violinist.sim.checks as checks
    from violinist.sim.body import is_digit_geom
    from violinist.sim.bow_placement import placement_clearance
    from violinist.sim.ik import Clearance
    from violinist.sim.performer import string_names

    body = Violinist()
    with np.load(Path(__file__).parent / "data" / "frog_crossing.npz") as data:
        qpos, plan, sounding = data["qpos"], data["string"].astype(np.int64), data["sounding"]
    names = string_names(np.where(sounding, plan, -1), np.zeros(len(plan), bool))

    def report(clearance):
        placed = place_bow(body.model, qpos, strings=plan, clearance=clearance)
        return checks.kinematic_report(body.model, placed.qpos, string=names, sounding=sounding,
                                       penetration_depth=0.005)

    full = placement_clearance(body.model, HAND_JOINTS + ARM_JOINTS)
    no_fingers = Clearance(pairs=tuple(p for p in full.pairs if not is_digit_geom(p[0])),
                           margin_m=full.margin_m, weight=full.weight)
    unclear, clear = report(Clearance(pairs=())), report(None)
    fingers_in = report(no_fingers)
    assert unclear["penetration_frames"] > 10
    assert fingers_in["penetration_frames"] > 0
    assert all(is_digit_geom(n) for pair in fingers_in["penetrating_pairs"]
               for n in pair.split("|") if n.startswith("right_arm"))
    assert clear["penetration_frames"] == 0
    assert clear["limit_violations"] == 0
    assert clear["contact_ratio"] == 1.0


def test_the_string_does_not_flicker(scrambled):
    body, qpos = scrambled
    placed = place_bow(body.model, qpos)
    changes = np.count_nonzero(np.diff(placed.string))
    assert changes <= 6  # three notes on three strings, each crossing at most once or twice


def test_the_bow_lies_across_the_string(scrambled):
    body, qpos = scrambled
    placed = place_bow(body.model, qpos)
    angles = []
    for q in placed.qpos:
        body.forward(q)
        angles.append(bow_contact(body.model, body.data).angle)
    assert np.percentile(angles, 5) > 80.0  # degrees between hair and string


def test_planned_string_is_bowed_and_unplanned_frames_keep_the_nearest(scrambled):
    body, qpos = scrambled
    T = len(qpos)
    free = place_bow(body.model, qpos)
    plan = np.full(T, -1)
    plan[: T // 2] = (free.string[0] + 1) % len(STRINGS)  # not the string it would choose
    placed = place_bow(body.model, qpos, strings=plan)
    assert np.array_equal(placed.string[: T // 2], plan[: T // 2])
    touching = []
    for q, s in zip(placed.qpos[: T // 2], plan[: T // 2]):
        body.forward(q)
        touching.append(STRINGS[s] in bow_contact(body.model, body.data).strings)
    assert np.mean(touching) >= 0.95
    # All -1 is the nearest-string rule itself.
    unplanned = place_bow(body.model, qpos, strings=np.full(T, -1))
    assert np.array_equal(unplanned.qpos, free.qpos)
    assert np.array_equal(unplanned.string, free.string)


@pytest.mark.parametrize("plan", [np.zeros(3, dtype=int), np.full(10, 4), np.full(10, 0.5)])
def test_bad_string_plan_is_a_violinist_error(scrambled, plan):
    from violinist.models.errors import ViolinistError

    body, qpos = scrambled
    with pytest.raises(ViolinistError):
        place_bow(body.model, qpos[:10], strings=plan)


def test_model_without_the_hand_joints_is_a_violinist_error(scrambled):
    from violinist.sim.bow_placement import BowPlacementError

    body, qpos = scrambled
    with pytest.raises(BowPlacementError, match="no joint named"):
        place_bow(body.model, qpos[:2], joints=("no_such_joint",))
def test_bad_input_is_a_one_line_error():
    from violinist.models.errors import ViolinistError
    from violinist.sim.body import Violinist

    body = Violinist()
    home = body.home_qpos()
    for bad in (home, np.zeros((0, body.model.nq)), np.zeros((3, body.model.nq + 1))):
        with pytest.raises(ViolinistError, match="poses must be"):
            place_bow(body.model, bad)
    with pytest.raises(ViolinistError, match="no joint named 'r_nothing'"):
        place_bow(body.model, home[None], joints=("r_nothing",))
    with pytest.raises(ViolinistError, match="mocap poses must be"):
        place_bow(body.model, home[None], mocap=np.zeros((1, 1, 7)))


@pytest.fixture(scope="module", params=["transcription", "alignment"])
def shared_motions(request, bach_dir, tmp_path_factory):
    """The default source (the transcription tuned on the other recordings) or the true
    aligned notes, each through the performer, the DDPG arm and the bow placement, on every
    shared recording: (recording name, motion) pairs."""
    from violinist import motion_evaluation as me
    from violinist import notes_sources
    from violinist.models.datasets import load_bach_violin
    from violinist.models.features import num_frames
    from violinist.models.music import FPS
    from violinist.pipeline import AnimateOptions, Pipeline

    recordings = load_bach_violin(bach_dir)
    pipeline = Pipeline(AnimateOptions(motion="notes", refine=True, seed=0, progress=False))
    transcriber = notes_sources.transcriber(tmp_path_factory.mktemp("transcriptions"))
    made = []
    for recording in recordings:
        audio = recording.audio()
        frames = num_frames(len(audio))
        if request.param == "transcription":
            others = [r for r in recordings if r.name != recording.name]
            notes = me._cut_notes(transcriber(recording, others, audio)[0], frames / FPS)
        else:
            notes = list(recording.notes)
        made.append((recording.name, me.notes_motion(pipeline, notes, audio)))
    return pipeline.body.model, made


@pytest.mark.slow
def test_the_shared_recordings_keep_the_bow_and_arm_out_of_the_violin(shared_motions):
    """On every shared recording (both sources): no frame with the bow, the right arm or the
    bow hand's fingers more than 5 mm inside anything, no joint-limit violation, the hair on
    the planned strings in at least 95 % of sounding frames."""
    from violinist import motion_evaluation as me
    from violinist.sim.performer import string_names

    model, made = shared_motions
    for name, motion in made:
        own = motion.sounding
        report = kinematic_report(
            model, motion.qpos,
            string=string_names(np.where(own, motion.string, -1), motion.double_stop & own),
            sounding=own, penetration_depth=me.PENETRATION_COUNT_DEPTH_M,
            digit_parts=("right_arm",))
        assert report["penetration_frames"] == 0, (name, report["penetrating_pairs"])
        assert report["limit_violations"] == 0, name
        assert report["contact_ratio"] >= 0.95, name


@pytest.mark.slow
def test_the_shared_recordings_keep_the_left_hand_out_of_the_violin(shared_motions):
    """Issue 14's target for the stopping hand: no frame with a left finger or thumb phalanx
    more than 5 mm inside the violin, the body or the other arm (a pad allowed its flesh on
    the fingerboard), on every shared recording."""
    from violinist import motion_evaluation as me
    from violinist.sim.checks import digit_penetration

    model, made = shared_motions
    for name, motion in made:
        left = digit_penetration(model, motion.qpos, ("left_arm",),
                                 penetration_depth=me.PENETRATION_COUNT_DEPTH_M)
        assert left["frames"] == 0, (name, left["pairs"])


@pytest.mark.slow
def test_the_shared_recordings_stop_every_note_with_the_planned_fingertip(shared_motions):
    """Issue 14's target for the fingers: in every stopped sounding frame of every shared
    recording (both sources), the plan's finger (and a double stop's second) has its tip
    within 3 mm of its string at the stopping point, on the body as played."""
    from violinist import motion_evaluation as me
    from violinist.sim.checks import FINGER_STOP_TOLERANCE_M

    model, made = shared_motions
    for name, motion in made:
        errors = me.finger_errors(motion, model)
        assert errors is not None and errors.size > 1000, name
        assert errors.max() <= FINGER_STOP_TOLERANCE_M, (
            name, errors.max(), float(np.mean(errors <= FINGER_STOP_TOLERANCE_M)))


def test_a_planned_double_stop_puts_the_hair_on_both_strings():
    """Four double stops (G-D, D-A, D-A, A-E) as the performer plays them: placed on the
    plan's lower string alone, the hand's roll is left where the last frame had it and the
    hair leaves the upper string in a sixth of the frames; told the double stops, the
    placement lays the hair across both."""
    from violinist.models.notes import Note
    from violinist.sim.performer import PerformerStyle, perform, string_names

    notes = [Note(0.0, 1.0, 55), Note(0.0, 1.0, 62), Note(1.0, 2.0, 62), Note(1.0, 2.0, 69),
             Note(2.0, 3.0, 57), Note(2.0, 3.0, 64), Note(3.0, 4.0, 71), Note(3.0, 4.0, 76)]
    played = perform(notes, PerformerStyle(), seed=0)
    ann, model = played.skeleton.annotations, played.model
    sounding, double = ann["sounding"], ann["double_stop"]
    assert np.all(double[sounding])
    names = string_names(np.where(sounding, ann["string"], -1), double & sounding)
    plan = np.asarray(ann["string"], dtype=np.int64)

    def contact(double_stops, finger_stroke):
        placed = place_bow(model, played.qpos, strings=plan, double_stops=double_stops,
                           finger_stroke=finger_stroke)
        report = kinematic_report(model, placed.qpos, string=names, sounding=sounding)
        assert report["limit_violations"] == 0
        return report["contact_ratio"]

    # The hand as drawn (fingers still): the roll across both strings is the double stops'.
    alone, both = contact(None, False), contact(double, False)
    assert both >= 0.95 and both > alone + 0.05
    assert contact(double, True) >= 0.95  # and with the fingers' stroke
    with pytest.raises(BowPlacementError):
        place_bow(model, played.qpos[:3], strings=plan[:3], double_stops=double[:2])
