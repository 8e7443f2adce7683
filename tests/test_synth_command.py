"""``violinist synth``: dataset folders of (audio, performer motion) pairs, and its errors."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import soundfile as sf

from violinist.models.datasets import INDEX_NAME, load_dataset
from violinist.models.excerpts import builtin_excerpt
from violinist.models.music import HOP, SAMPLE_RATE
from violinist.models.skeleton import JOINT_NAMES, SkeletonSequence
from violinist.cli import main

ANNOTATIONS = ("string", "double_stop", "bow_direction", "bow_position", "bow_speed",
               "sounding", "pitch")


def _synth(*argv: str) -> int:
    return main(["synth", "--no-progress", *argv])


def test_builtin_three_notes_writes_index_motion_and_audio(tmp_path: Path, capsys) -> None:
    out = tmp_path / "data"
    assert _synth("--builtin", "three_notes", "-o", str(out)) == 0
    assert "wrote 1 pairs" in capsys.readouterr().out
    document = json.loads((out / INDEX_NAME).read_text())
    assert document["format"] == "violinist-dataset" and len(document["entries"]) == 1
    (entry,) = load_dataset(out)
    assert entry.name == "three_notes_performer-0"
    assert (entry.piece, entry.violinist, entry.source) == ("three_notes", "performer-0", "synth")
    assert entry.audio == "three_notes_performer-0.wav" and entry.motion.endswith(".npz")
    info = sf.info(entry.audio_path)
    assert info.samplerate == SAMPLE_RATE and info.channels == 1
    assert entry.seconds == pytest.approx(info.frames / SAMPLE_RATE)
    motion = SkeletonSequence.load(entry.motion_path)
    assert abs(len(motion) - info.frames // HOP) <= 1
    assert motion.fps == 30.0 and motion.joints.shape[1:] == (len(JOINT_NAMES), 3)
    with np.load(entry.motion_path) as raw:
        assert tuple(raw["joint_names"]) == JOINT_NAMES
    for key in ANNOTATIONS:
        assert len(motion.annotations[key]) == len(motion), key
    # G3, A4, D4 at 60 beats a minute: one second each on the G, A and D strings.
    string = motion.annotations["string"]
    assert list(string[[15, 45, 75]]) == [0, 2, 1]
    assert motion.annotations["sounding"][:90].all()


def test_several_violinists_differ_and_max_seconds_cuts(tmp_path: Path) -> None:
    out = tmp_path / "data"
    assert _synth("--builtin", "bwv1004", "--violinists", "2", "--max-seconds", "2.5",
                  "--seed", "3", "-o", str(out)) == 0
    entries = load_dataset(out)
    assert [e.violinist for e in entries] == ["performer-0", "performer-1"]
    assert {e.piece for e in entries} == {"bwv1004"}
    a, b = (e.load_motion() for e in entries)
    for entry, motion in zip(entries, (a, b)):
        assert entry.seconds < 2.5 + 0.5          # cut, plus the release and ring-out
        assert abs(len(motion) - sf.info(entry.audio_path).frames // HOP) <= 1
    # Different performers: different bodies and motion, different synthesized audio.
    n = min(len(a), len(b))
    assert np.abs(a.joints[:n] - b.joints[:n]).max() > 0.01
    audio_a, audio_b = entries[0].load_audio(), entries[1].load_audio()
    m = min(audio_a.size, audio_b.size)
    assert not np.allclose(audio_a[:m], audio_b[:m])
    # The same seed writes the same motion again.
    again = tmp_path / "again"
    assert _synth("--builtin", "bwv1004", "--violinists", "2", "--max-seconds", "2.5",
                  "--seed", "3", "-o", str(again)) == 0
    np.testing.assert_array_equal(load_dataset(again)[1].load_motion().joints, b.joints)


def test_bach_violin_recordings_keep_their_audio_and_credit_the_players(
        tmp_path: Path, bach_dir: Path) -> None:
    out = tmp_path / "bach"
    assert _synth("--bach-violin", str(bach_dir), "--max-seconds", "3", "-o", str(out)) == 0
    entries = load_dataset(out)
    assert {e.piece for e in entries} == {"bwv1002_mov6", "bwv1002_mov7", "bwv1003_mov3"}
    assert {e.violinist for e in entries} == {"john-garner", "minji-kim"}
    for entry in entries:
        assert entry.source == "bach-violin" and entry.audio.endswith(".flac")
        info = sf.info(entry.audio_path)
        assert info.frames == 3 * SAMPLE_RATE
        assert len(entry.load_motion()) == info.frames // HOP
    credits = (out / "ATTRIBUTION.txt").read_text()
    assert "CC BY 3.0" in credits and "John Garner" in credits and "MinJi Kim" in credits


def test_tempo_plays_scores_faster(tmp_path: Path) -> None:
    out = tmp_path / "fast"
    assert _synth("--builtin", "three_notes", "--tempo", "2", "-o", str(out)) == 0
    (entry,) = load_dataset(out)
    assert entry.name == "three_notes_performer-0_tempo2" and entry.piece == "three_notes"
    motion = entry.load_motion()
    # Half a second each now: G, A and D strings at 0.25 s, 0.75 s and 1.25 s.
    assert list(motion.annotations["string"][[7, 22, 37]]) == [0, 2, 1]
    assert motion.annotations["sounding"][:45].all()
    assert not motion.annotations["sounding"][50:].any()


def test_tempo_time_stretches_a_recording(tmp_path: Path, bach_dir: Path) -> None:
    import librosa

    from violinist.models.datasets import load_bach_violin

    out = tmp_path / "slow"
    assert _synth("--bach-violin", str(bach_dir), "--tempo", "0.5", "--max-seconds", "8",
                  "-o", str(out)) == 0
    entries = {e.name: e for e in load_dataset(out)}
    name = "john-garner_bwv1002_mov6"
    entry = entries[f"{name}_tempo0.5"]
    assert entry.piece == "bwv1002_mov6" and entry.seconds == pytest.approx(8.0)
    stretched = entry.load_audio()
    # The first 8 s of the stretched take are the recording's first 4 s, twice as slow:
    # its loudness envelope, read at half speed, follows the original's.
    recording = next(r for r in load_bach_violin(bach_dir) if r.name == name)
    original, _ = librosa.load(recording.audio_path, sr=SAMPLE_RATE, mono=True, duration=4.0)
    env_orig = librosa.feature.rms(y=original, hop_length=HOP // 2)[0]
    env_slow = librosa.feature.rms(y=stretched, hop_length=HOP)[0]
    n = min(len(env_orig), len(env_slow))
    assert np.corrcoef(env_orig[:n], env_slow[:n])[0, 1] > 0.9
    # The performer plays the notes at their stretched times.
    motion = entry.load_motion()
    first = min(recording.notes).onset
    sounding = np.flatnonzero(motion.annotations["sounding"])
    assert abs(sounding[0] / 30.0 - 2 * first) < 0.1
    credits = (out / "ATTRIBUTION.txt").read_text()
    assert f"{name}_tempo0.5.flac" in credits and "time-stretched to 0.5 times" in credits


def test_transpose_plays_higher_on_the_right_strings(tmp_path: Path) -> None:
    plain, high = tmp_path / "plain", tmp_path / "high"
    assert _synth("--builtin", "three_notes", "-o", str(plain)) == 0
    assert _synth("--builtin", "three_notes", "--transpose", "2", "-o", str(high)) == 0
    (a,), (b,) = load_dataset(plain), load_dataset(high)
    assert b.name == "three_notes_performer-0_transpose+2" and b.piece == "three_notes"
    frames = [15, 45, 75]
    pitch_a = a.load_motion().annotations["pitch"][frames].astype(int)
    pitch_b = b.load_motion().annotations["pitch"][frames].astype(int)
    np.testing.assert_array_equal(pitch_b, pitch_a + 2)
    # A3, B4, E4: still the G, A and D strings.
    assert list(b.load_motion().annotations["string"][frames]) == [0, 2, 1]


def test_transpose_pitch_shifts_a_recording(tmp_path: Path, bach_dir: Path) -> None:
    import librosa

    plain, high = tmp_path / "plain", tmp_path / "high"
    for out, extra in ((plain, ()), (high, ("--transpose", "3"))):
        assert _synth("--bach-violin", str(bach_dir), "--max-seconds", "6", *extra,
                      "-o", str(out)) == 0
    name = "john-garner_bwv1002_mov6"
    a = {e.name: e for e in load_dataset(plain)}[name].load_audio()
    b = {e.name: e for e in load_dataset(high)}[f"{name}_transpose+3"].load_audio()
    assert a.shape == b.shape                  # tempo kept
    chroma_a = librosa.feature.chroma_stft(y=a, sr=SAMPLE_RATE).mean(axis=1)
    chroma_b = librosa.feature.chroma_stft(y=b, sr=SAMPLE_RATE).mean(axis=1)
    # The pitch-class profile moved up by three semitones, and by no other amount.
    best = max(range(12), key=lambda k: np.corrcoef(np.roll(chroma_a, k), chroma_b)[0, 1])
    assert best == 3
    credits = (high / "ATTRIBUTION.txt").read_text()
    assert f"{name}_transpose+3.flac" in credits and "pitch-shifted +3 semitones" in credits


@pytest.mark.parametrize("argv, message", [
    ([], "nothing to synthesize"),
    (["--builtin", "no_such_piece"], "no built-in excerpt"),
    (["--score", "missing.mxl"], "no score file"),
    (["--notes", "missing.csv"], "no notes file"),
    (["--bach-violin", "no_such_folder"], "no Bach Violin Dataset"),
    (["--builtin", "three_notes", "--violinists", "0"], "--violinists"),
    (["--builtin", "three_notes", "--max-seconds", "-1"], "--max-seconds"),
    (["--builtin", "three_notes", "--builtin", "three_notes"], "given twice"),
    (["--builtin", "three_notes", "--tempo", "3"], "--tempo"),
    (["--builtin", "three_notes", "--tempo", "nan"], "--tempo"),
    (["--builtin", "three_notes", "--transpose", "-1"], "outside the violin"),
])
def test_bad_inputs_exit_non_zero_with_one_line(tmp_path: Path, capsys, argv, message) -> None:
    out = tmp_path / "out"
    assert _synth(*argv, "-o", str(out)) == 1
    err = capsys.readouterr().err.strip()
    assert err.startswith("violinist: error:") and message in err
    assert "\n" not in err
    assert not (out / INDEX_NAME).exists()


def test_unwritable_output_is_one_line(tmp_path: Path, capsys) -> None:
    blocker = tmp_path / "a_file"
    blocker.write_text("not a folder")
    assert _synth("--builtin", "three_notes", "-o", str(blocker / "out")) == 1
    err = capsys.readouterr().err.strip()
    assert "not writable" in err and "\n" not in err


def test_output_is_required() -> None:
    with pytest.raises(SystemExit) as exc:
        main(["synth", "--builtin", "three_notes"])
    assert exc.value.code == 2


def test_three_notes_excerpt_is_what_the_test_expects() -> None:
    notes = builtin_excerpt("three_notes")
    assert [(n.onset, n.offset, n.pitch) for n in notes] == [(0, 1, 55), (1, 2, 69), (2, 3, 62)]


def test_notes_files_are_read_cleaned_and_played(tmp_path: Path, capsys) -> None:
    """A user's CSV (one bad row, one duplicate) and a MIDI file of the same three notes."""
    from violinist.models.notes_io import write_notes

    csv_path = tmp_path / "mine.csv"
    csv_path.write_text("onset,offset,pitch,velocity\n0,1,G3,80\n1,2,69,80\n1,2,69,80\n"
                        "2,x,62,80\n2,3,62,80\n")
    midi_path = write_notes(tmp_path / "theirs.mid", builtin_excerpt("three_notes"))
    out = tmp_path / "data"
    assert _synth("--notes", str(csv_path), "--notes", str(midi_path), "-o", str(out)) == 0
    printed = capsys.readouterr().out
    assert f"{csv_path}: notes: 3 kept; dropped 1 duplicate, 1 unreadable row" in printed
    assert f"{midi_path}: notes: 3 kept; nothing to repair" in printed
    entries = {e.piece: e for e in load_dataset(out)}
    assert sorted(entries) == ["mine", "theirs"]
    for entry in entries.values():
        assert entry.name == f"{entry.piece}_performer-0" and entry.source == "synth"
        motion = entry.load_motion()
        # G3, A4, D4, one second each: the G, A and D strings (as the three_notes excerpt).
        assert list(motion.annotations["string"][[15, 45, 75]]) == [0, 2, 1]


def test_an_empty_notes_file_is_one_line(tmp_path: Path, capsys) -> None:
    path = tmp_path / "empty.csv"
    path.write_text("onset,offset,pitch,velocity\nx,y,z,w\n")
    assert _synth("--notes", str(path), "-o", str(tmp_path / "out")) == 1
    err = capsys.readouterr().err.strip()
    assert err == f"violinist: error: {path}: no notes to play"


def _bach_layout(root: Path) -> Path:
    """A made-up copy of the Bach Violin Dataset's layout: one 3-second recording whose
    estimated alignment holds two zero-length notes and a duplicate row."""
    root.mkdir()
    (root / "info.csv").write_text(
        "filename,collection,violinist,violinist_name,work,title,mov,movement,"
        "source_filename,start,end,length,repeat1,repeat2,score_filename,baroque_tuning\n"
        "ann_bwv1001_mov1,ann,ann,Ann A,BWV1001,Sonata No. 1,1,Adagio,ann.wav,0:00:00,"
        "0:00:03,0:00:03,0,0,bwv1001_mov1,0\n")
    for sub in ("audio", "notes", "alignments"):
        (root / sub / "ann").mkdir(parents=True)
    sf.write(root / "audio" / "ann" / "ann.wav",
             0.1 * np.sin(2 * np.pi * 196.0 * np.arange(3 * SAMPLE_RATE) / SAMPLE_RATE),
             SAMPLE_RATE)
    (root / "notes/ann/ann_bwv1001_mov1.csv").write_text(
        "onset,offset,pitch,velocity\n0,12,55,64\n12,24,69,64\n12,24,69,64\n24,36,62,64\n"
        "36,48,64,64\n")
    (root / "alignments/ann/ann_bwv1001_mov1.csv").write_text(
        "start,end\n0.2,0.9\n1.0,1.0\n1.0,1.0\n1.5,2.2\n2.2,2.2\n")
    return root


def test_bach_alignment_with_zero_length_notes_is_repaired_and_counted(
        tmp_path: Path, capsys) -> None:
    root = _bach_layout(tmp_path / "bach")
    out = tmp_path / "out"
    assert _synth("--bach-violin", str(root), "-o", str(out)) == 0
    printed = capsys.readouterr().out
    line = "notes: 4 kept; repaired 2 zero-length; dropped 1 duplicate"
    assert f"ann_bwv1001_mov1: {line}" in printed
    assert f"{root}, 1 recording: {line}" in printed
    (entry,) = load_dataset(out)
    assert entry.name == "ann_bwv1001_mov1" and entry.source == "bach-violin"
    assert entry.seconds == pytest.approx(3.0)
    motion = entry.load_motion()
    # The repaired A4 (1.0 s) sounds on the A string, the G3 before it on the G string.
    assert motion.annotations["string"][15] == 0 and motion.annotations["string"][30] == 2


def test_bach_movements_of_one_file_are_cut_from_it(two_movements, tmp_path: Path) -> None:
    """A file holding two movements: each pair is its movement's stretch of the file (a
    second before its start to its end), the motion playing its notes there."""
    root, samples = two_movements
    out = tmp_path / "out"
    assert _synth("--bach-violin", str(root), "-o", str(out), "--no-progress") == 0
    entries = {entry.name: entry for entry in load_dataset(out)}
    second = entries["cat_bwv1001_mov2"]
    assert entries["cat_bwv1001_mov1"].seconds == pytest.approx(4.0)
    assert second.seconds == pytest.approx(6.0)
    audio = second.load_audio()
    np.testing.assert_allclose(audio, samples[4 * SAMPLE_RATE:10 * SAMPLE_RATE], atol=1e-4)
    pitch = second.load_motion().annotations["pitch"]
    # E5 from 1.5 s, F#5 from 2.5 s of the movement's audio (5.5 and 6.5 s into the file)
    assert pitch[int(2.0 * 30)] == 76 and pitch[int(3.0 * 30)] == 78 and pitch[15] == 0
