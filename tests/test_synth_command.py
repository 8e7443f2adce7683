"""``violinist synth``: dataset folders of (audio, performer motion) pairs, and its errors."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import soundfile as sf

from models.datasets import INDEX_NAME, load_dataset
from models.excerpts import builtin_excerpt
from models.features import HOP, SAMPLE_RATE
from models.skeleton import JOINT_NAMES, SkeletonSequence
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


@pytest.mark.parametrize("argv, message", [
    ([], "nothing to synthesize"),
    (["--builtin", "no_such_piece"], "no built-in excerpt"),
    (["--score", "missing.mxl"], "no score file"),
    (["--bach-violin", "no_such_folder"], "no Bach Violin Dataset"),
    (["--builtin", "three_notes", "--violinists", "0"], "--violinists"),
    (["--builtin", "three_notes", "--max-seconds", "-1"], "--max-seconds"),
    (["--builtin", "three_notes", "--builtin", "three_notes"], "given twice"),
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
