"""The end-to-end pipeline (toy checkpoint, short audio): exports, video, seeds, interrupts, the
notes and score sources, the shipped exports (``violinist animate`` itself:
tests/test_animate_command.py)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from violinist.models.excerpts import builtin_excerpt
from violinist.models.music import HOP
from violinist.models.skeleton import JOINT_NAMES, SkeletonSequence
from violinist.policies.rollout import CONTROL_SMOOTHING_FRAMES
from violinist.sim.body import Violinist
from violinist.sim.checks import kinematic_report
from violinist.sim.synth import synthesize, write_wav
from violinist.pipeline import AnimateOptions, Pipeline, animate


def _options(ckpt, **kw):
    return AnimateOptions(motion="a2b", refine=False, a2b_checkpoint=ckpt, progress=False,
                          width=160, height=120, **kw)


def test_export_has_one_frame_per_hop_and_a_valid_body(toy_a2b, short_wav, tmp_path):
    out = tmp_path / "take.npz"
    analysis = animate(short_wav, export=out, options=_options(toy_a2b))
    seq = SkeletonSequence.load(out)
    assert len(seq) == analysis.n_samples // HOP
    strings = np.array(["GDAE"[s] for s in analysis.bow_string])
    report = kinematic_report(Violinist().model, analysis.qpos, string=strings,
                              sounding=np.ones(len(strings), bool))
    assert report["limit_violations"] == 0
    assert report["max_bone_length_std"] < 1e-4
    assert report["contact_ratio"] >= 0.95  # the bow placement keeps the hair on a string


def test_video_is_written_without_leftovers(toy_a2b, short_wav, tmp_path):
    video = tmp_path / "take.mp4"
    animate(short_wav, output=video, options=_options(toy_a2b))
    assert video.stat().st_size > 1000
    assert sorted(p.name for p in tmp_path.iterdir()) == ["take.mp4"]


def test_same_seed_same_export_bytes(toy_a2b, short_wav, tmp_path):
    import time

    paths = [tmp_path / "a.npz", tmp_path / "b.npz", tmp_path / "a.bvh", tmp_path / "b.bvh"]
    for path in paths:
        animate(short_wav, export=path, options=_options(toy_a2b))
        time.sleep(1.1)  # a timestamp in the file would differ now
    assert paths[0].read_bytes() == paths[1].read_bytes()
    assert paths[2].read_bytes() == paths[3].read_bytes()


def test_interrupt_while_rendering_leaves_no_video(toy_a2b, short_wav, tmp_path, monkeypatch):
    import violinist.sim.render as render

    original = render.FrameRenderer._render_pose
    calls = {"n": 0}

    def interrupted(self, qpos):
        calls["n"] += 1
        if calls["n"] == 10:
            raise KeyboardInterrupt
        return original(self, qpos)

    monkeypatch.setattr(render.FrameRenderer, "_render_pose", interrupted)
    with pytest.raises(KeyboardInterrupt):  # jobs=1: rendered in this process
        animate(short_wav, output=tmp_path / "take.mp4", options=_options(toy_a2b, jobs=1))
    assert list(tmp_path.iterdir()) == []


def test_pipeline_reuses_loaded_models(toy_a2b, short_wav):
    from violinist.models.features import load_audio

    pipeline = Pipeline(_options(toy_a2b))
    audio = load_audio(short_wav)
    first = pipeline.analyse_samples(audio)
    second = pipeline.analyse_samples(audio)
    assert np.array_equal(first.qpos, second.qpos)
    assert set(first.timings) == {"features", "a2b", "retarget", "bow"}


@pytest.mark.parametrize("rate, channels", [(8_000, 1), (96_000, 2)])
def test_other_rates_and_channels_give_one_frame_per_thirtieth(rate, channels, toy_a2b, tmp_path):
    import soundfile as sf

    seconds = 2.0
    t = np.arange(int(seconds * rate)) / rate
    tone = (0.3 * np.sin(2 * np.pi * 440.0 * t)).astype(np.float32)
    path = tmp_path / f"tone_{rate}.wav"
    sf.write(path, np.stack([tone] * channels, axis=1) if channels > 1 else tone, rate)
    out = tmp_path / "take.npz"
    animate(path, export=out, options=_options(toy_a2b))
    assert abs(len(SkeletonSequence.load(out)) - seconds * 30) <= 1


def test_refined_and_compared_video_with_the_shipped_policy(toy_a2b, short_wav, tmp_path):
    from violinist.sim.body import RIGHT_ARM_JOINTS

    video = tmp_path / "cmp.mp4"
    options = AnimateOptions(motion="a2b", refine=True, compare=True, a2b_checkpoint=toy_a2b,
                             progress=False, width=320, height=120)
    analysis = animate(short_wav, output=video, options=options)
    assert analysis.refined and "refine" in analysis.timings
    assert video.stat().st_size > 1000
    body = Violinist()
    arm = body.qpos_addresses(RIGHT_ARM_JOINTS)
    assert not np.allclose(analysis.qpos[:, arm], analysis.a2b_qpos[:, arm])
    report = kinematic_report(body.model, analysis.qpos)
    assert report["limit_violations"] == 0 and report["max_bone_length_std"] < 1e-4


# ----------------------------------------------------------------------------- notes source


def test_the_performer_refines_its_right_arm_as_the_pipeline_would(short_wav):
    """The notes source hands the policy to the performer, which refines the right arm right
    after its IK (beside the left hand's on long pieces): the same arm as refining the
    finished performance."""
    pipeline = Pipeline(AnimateOptions(motion="notes", refine=True, progress=False))
    analysis = pipeline.analyse(short_wav)
    performance = analysis.performance
    assert analysis.refined and performance.refined_qpos is not None
    assert "refine" in performance.timings and "refine" not in analysis.timings
    after = pipeline.refine(performance.skeleton, performance.qpos,
                            smooth_frames=CONTROL_SMOOTHING_FRAMES)
    np.testing.assert_array_equal(performance.refined_qpos, after)
    raw = pipeline.refine(performance.skeleton, performance.qpos)
    assert not np.array_equal(raw, after)  # the performer's arm is the smoothed replay


def _heard_pitch(notes, frames: int, fps: float = 30.0) -> np.ndarray:
    """(T,) top MIDI pitch of the notes sounding at each frame's time, 0 where none."""
    out = np.zeros(frames, dtype=np.int64)
    for n in notes:
        a, b = int(np.ceil(n.onset * fps)), int(np.ceil(n.offset * fps))
        out[a:b] = np.maximum(out[a:b], n.pitch)
    return out


def test_notes_source_bows_the_planned_string(played):
    from violinist.sim.performer import string_names

    _, _, pipeline, analysis = played
    plan = analysis.skeleton.annotations
    sounding = plan["sounding"]
    assert analysis.refined and sounding.mean() > 0.8
    assert np.array_equal(analysis.bow_string[sounding], plan["string"][sounding])
    report = kinematic_report(pipeline.body.model, analysis.qpos,
                              string=string_names(plan["string"], plan["double_stop"]),
                              sounding=sounding)
    assert report["contact_ratio"] >= 0.95  # the hair touches the planned string(s)
    assert report["limit_violations"] == 0


def test_the_bow_sounds_at_the_styles_distance_from_the_bridge():
    """A style that bows 37 mm from the bridge (the default 30 mm) is bowed there by the
    pipeline's bow placement too, not at the default distance; the hair stays on the planned
    string."""
    from dataclasses import replace

    from violinist.models.features import SAMPLE_RATE
    from violinist.sim.bow import bow_contact
    from violinist.sim.performer import PerformerStyle, string_names

    notes = builtin_excerpt("three_notes")
    silence = np.zeros(int((max(n.offset for n in notes) + 0.5) * SAMPLE_RATE), np.float32)
    for distance in (0.030, 0.037):
        style = replace(PerformerStyle(), bridge_distance_m=distance)
        pipeline = Pipeline(AnimateOptions(style=style, progress=False))
        analysis = pipeline.analyse_samples(silence, notes=notes)
        plan = analysis.skeleton.annotations
        sounding = plan["sounding"]
        body = pipeline.body
        measured = []
        for q in analysis.qpos[sounding]:
            body.forward(q)
            measured.append(bow_contact(body.model, body.data).bridge_distance)
        assert abs(np.median(measured) - distance) < 0.002, (distance, np.median(measured))
        report = kinematic_report(body.model, analysis.qpos, sounding=sounding,
                                  string=string_names(plan["string"], plan["double_stop"]))
        assert report["contact_ratio"] == 1.0


def test_notes_source_left_hand_stops_the_heard_pitch(played):
    """In stopped frames away from note changes, the fingertip's place on its string,
    measured on the posed body, sounds the pitch of the note heard there (to the semitone;
    vibrato stays within it)."""
    from violinist.sim.bow import string_segments
    from violinist.models.music import OPEN_PITCHES
    from violinist.sim.body import LEFT_FINGER_TIPS, Violinist

    notes, _, _, analysis = played
    plan = analysis.skeleton.annotations
    body = Violinist()
    heard = _heard_pitch(notes, analysis.frames)
    change = np.flatnonzero(np.diff(heard)) + 1
    near_change = np.zeros(analysis.frames, bool)
    for c in change:
        near_change[max(0, c - 3):c + 3] = True
    stopped = (plan["sounding"] & (plan["finger_position"] > 0) & (plan["finger"] > 0)
               & ~plan["double_stop"]
               & ~near_change & (heard > 0))
    assert stopped.sum() >= 20
    pitches = []
    for t in np.flatnonzero(stopped):
        body.forward(analysis.qpos[t])
        k = int(plan["left_string"][t])
        nut, bridge = string_segments(body.model, body.data)["GDAE"[k]]
        span = bridge - nut
        finger = body.site_id(LEFT_FINGER_TIPS[int(plan["finger"][t]) - 1])
        place = float((body.data.site_xpos[finger] - nut) @ span / (span @ span))
        pitches.append(OPEN_PITCHES[k] + 12 * np.log2(1 / (1 - place)))
    assert np.array_equal(np.round(pitches).astype(int), heard[stopped])


def test_notes_source_keeps_the_right_arm_rigid(played):
    from violinist.models.metrics import bone_length_std
    from violinist.models.skeleton import RIGHT_ARM_BONES

    _, _, _, analysis = played
    std = bone_length_std(analysis.skeleton.joints)[list(RIGHT_ARM_BONES)]
    assert std.max() < 1e-4


def test_export_carries_the_plan_fields(played, tmp_path):
    import json

    from violinist.export import export_skeleton
    from violinist.pipeline import PLAN_FIELDS

    _, _, _, analysis = played
    npz = export_skeleton(analysis.skeleton, tmp_path / "take.npz")
    loaded = SkeletonSequence.load(npz)
    plan = analysis.performance.skeleton.annotations
    for name in ("string", "bow_direction", "bow_position", "sounding", "pitch",
                 "finger_position"):
        assert np.array_equal(loaded.annotations[name], plan[name])
    assert set(loaded.annotations) == set(PLAN_FIELDS)
    doc = json.loads(export_skeleton(analysis.skeleton, tmp_path / "take.json").read_text())
    assert doc["annotations"]["pitch"] == plan["pitch"].tolist()
    assert len(doc["joints"]) == analysis.frames


def test_a2b_source_carries_no_plan_and_is_the_default_only_by_choice(toy_a2b, short_wav):
    from violinist.pipeline import DEFAULT_MOTION, MOTION_SOURCES

    assert DEFAULT_MOTION in MOTION_SOURCES
    analysis = Pipeline(_options(toy_a2b)).analyse(short_wav)
    assert analysis.skeleton.annotations == {} and analysis.notes is None


# ----------------------------------------------------------------------------- a2b unchanged

BASELINE = Path(__file__).parent / "data"
"""Exports of the a2b source: 3 s of the synthesized BWV 1004 excerpt (seed 0), shipped
checkpoints, raw and DDPG-refined. First made before the notes and score sources existed;
made again when the violin's hold moved (the body's home pose, the retargeting's start) and
the A2B and tracking policies were retrained on that body's performances."""


@pytest.mark.parametrize("refine, name", [(False, "raw"), (True, "refined")])
def test_a2b_source_exports_are_unchanged(refine, name, tmp_path):
    wav = write_wav(tmp_path / "a2b_baseline.wav",
                    synthesize(builtin_excerpt("bwv1004"), seed=0)[: 44_100 * 3])
    out = tmp_path / "take.npz"
    animate(wav, export=out, options=AnimateOptions(motion="a2b", refine=refine, seed=0,
                                                    progress=False))
    before = SkeletonSequence.load(BASELINE / f"a2b_baseline_{name}.npz")
    after = SkeletonSequence.load(out)
    assert after.annotations == {} and before.annotations == {}
    np.testing.assert_allclose(after.joints, before.joints, atol=1e-5, rtol=0)
    if refine:
        bvh = tmp_path / "take.bvh"
        animate(wav, export=bvh, options=AnimateOptions(motion="a2b", refine=True, seed=0,
                                                        progress=False))
        # The BVH carries the bow (a joint under the right wrist) and the hands' finger joints
        # beside the 15 skeleton joints: the 15 joints it gives back are those of before.
        from violinist.export import BOW_JOINT, bvh_positions, read_bvh
        from violinist.sim.body import load_model
        from violinist.sim.hands import HAND_BODIES, hand_segments

        baseline = BASELINE / "a2b_baseline_refined.bvh"
        np.testing.assert_allclose(read_bvh(bvh).joints, read_bvh(baseline).joints,
                                   atol=1e-5, rtol=0)
        joints = {n for n in bvh_positions(bvh)[0] if not n.endswith("/end")}
        before = {n for n in bvh_positions(baseline)[0] if not n.endswith("/end")}
        model = load_model()
        fingers = {model.body(b).name for hand in HAND_BODIES for b in hand_segments(model, hand)}
        # The baseline predates the bow hand's joints: it has every other joint.
        bow_hand = {"r_thumb_metacarpal", "r_thumb_proximal", "r_fingers"}
        assert bow_hand <= fingers and not bow_hand & before
        assert before == set(JOINT_NAMES) | {BOW_JOINT} | (fingers - bow_hand)
        assert joints == before | bow_hand


def test_a2b_fingers_beside_the_policy_give_the_same_motion(tmp_path, monkeypatch):
    """On long pieces the a2b source clears the left fingers in a process beside the policy's
    rollout: the same poses as one after the other."""
    import violinist.sim.side_process as side_process

    started = []

    class Counted(side_process.Beside):
        def __init__(self, job, **kw):
            started.append(kw.get("name"))
            super().__init__(job, **kw)

    monkeypatch.setattr(side_process, "Beside", Counted)
    monkeypatch.setattr(side_process, "cores", lambda: 2)
    wav = write_wav(tmp_path / "long.wav", synthesize(builtin_excerpt("bwv1004"), seed=0)
                    [: 44_100 * 12])
    pipeline = Pipeline(AnimateOptions(motion="a2b", refine=True, progress=False))
    monkeypatch.setattr(side_process, "MIN_FRAMES", 10)
    beside = pipeline.analyse(wav)
    assert started == ["violinist-left-fingers"]
    monkeypatch.setattr(side_process, "MIN_FRAMES", 10**9)
    in_turn = pipeline.analyse(wav)
    assert len(started) == 1
    np.testing.assert_array_equal(beside.qpos, in_turn.qpos)
    np.testing.assert_array_equal(beside.motion.unrefined_qpos, in_turn.motion.unrefined_qpos)


def test_notes_source_without_notes_rests(short_wav):
    """No notes (silence, or a file of none): the violinist rests, nothing sounds."""
    pipeline = Pipeline(AnimateOptions(motion="notes", refine=False, progress=False))
    analysis = pipeline.analyse(short_wav, notes=[])
    plan = analysis.skeleton.annotations
    assert analysis.notes == [] and not plan["sounding"].any()
    assert (plan["string"] == -1).all() and (plan["pitch"] == 0).all()
    report = kinematic_report(pipeline.body.model, analysis.qpos)
    assert report["limit_violations"] == 0


def test_compare_puts_a2b_beside_the_notes_source(toy_a2b, played, tmp_path):
    notes, wav, _, _ = played
    video = tmp_path / "cmp.mp4"
    options = AnimateOptions(motion="notes", compare=True, a2b_checkpoint=toy_a2b,
                             progress=False, width=320, height=120)
    analysis = animate(wav, output=video, notes=notes, options=options)
    poses, labels = analysis.panels()
    assert labels == ["A2B-DDPG", "notes-DDPG"]
    assert poses[0].shape == poses[1].shape and not np.allclose(poses[0], poses[1])
    assert video.stat().st_size > 1000


def test_no_refine_keeps_the_performers_arm(played):
    """Without refinement the arm is the performer's, but for the frames where the hand's
    joints alone leave the hair short of the planned string (and the frames the arm's reach
    is eased over around them)."""
    from violinist.sim.body import RIGHT_ARM_JOINTS
    from violinist.sim.bow_placement import (HAND_JOINTS, REACH_EASE_FRAMES, REACH_RETRY_M,
                                             place_bow)

    notes, wav, _, _ = played
    analysis = Pipeline(AnimateOptions(motion="notes", refine=False, progress=False)).analyse(
        wav, notes=notes)
    body = Violinist()
    moved_by_ik = [j for j in RIGHT_ARM_JOINTS if j not in HAND_JOINTS]
    arm = body.qpos_addresses(moved_by_ik)
    assert not analysis.refined and "refine" not in analysis.timings
    plan = analysis.performance.skeleton.annotations
    hand_only = place_bow(body.model, analysis.performance.qpos, reach=False,
                          strings=np.asarray(plan["string"], np.int64),
                          double_stops=np.asarray(plan["double_stop"], bool))
    short = np.convolve(hand_only.gap > REACH_RETRY_M, np.ones(2 * REACH_EASE_FRAMES + 1),
                        mode="same") > 0
    assert short.mean() < 0.5
    assert np.array_equal(analysis.qpos[~short][:, arm], analysis.performance.qpos[~short][:, arm])
