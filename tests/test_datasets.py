"""Datasets: project dataset folders and their index, piece splits, the Bach Violin Dataset's
aligned notes (hand-made copies and the shared data), Kao & Su's pickles."""

from __future__ import annotations

import json
import pickle
from pathlib import Path

import numpy as np
import pytest
import soundfile as sf

from violinist.models.datasets import (INDEX_NAME, MOVEMENT_LEAD_S, BachRecording,
                                       DatasetEntry, KaoSuTest, bach_clean_summary,
                                       bach_left_out,
                                       load_bach_violin, load_dataset, load_kao_su_test,
                                       load_kao_su_train, movement_audio, parse_clock,
                                       split_by_fraction, split_by_piece, write_index)
from violinist.models.errors import DatasetError
from violinist.models.notes import REPAIRED_NOTE_S, Note
from violinist.models.skeleton import NUM_JOINTS, SkeletonSequence

SR = 44_100


# ----------------------------------------------------------------- dataset folder helpers

def _write_pair(folder: Path, name: str, seconds: float = 1.0, frames: int = 30) -> None:
    t = np.arange(int(seconds * SR)) / SR
    sf.write(folder / f"{name}.wav", (0.3 * np.sin(2 * np.pi * 440 * t)).astype(np.float32), SR)
    joints = np.zeros((frames, NUM_JOINTS, 3), np.float32)
    joints[:, :, 2] = np.linspace(0.0, 1.5, NUM_JOINTS)
    joints[:, 14, 0] = np.linspace(-0.2, 0.2, frames)  # the bow hand travels 40 cm
    SkeletonSequence(joints, annotations={"bow": np.ones(frames, np.int8)}).save(
        folder / f"{name}.npz")


def _entry(name: str, piece: str, violinist: str = "performer-a", seconds: float = 1.0,
           source: str = "synth") -> DatasetEntry:
    return DatasetEntry(name=name, piece=piece, violinist=violinist, audio=f"{name}.wav",
                        motion=f"{name}.npz", seconds=seconds, source=source)


@pytest.fixture
def dataset(tmp_path: Path) -> tuple[Path, list[DatasetEntry]]:
    entries = [_entry("bwv1002_mov6_a", "bwv1002_mov6"), _entry("bwv1002_mov6_b", "bwv1002_mov6",
                                                                 violinist="performer-b"),
               _entry("bwv1003_mov3_a", "bwv1003_mov3", seconds=2.0, source="bach-violin")]
    for e in entries:
        _write_pair(tmp_path, e.name, seconds=e.seconds, frames=int(30 * e.seconds))
    return tmp_path, entries


def _rewrite_index(folder: Path, change) -> None:
    path = folder / INDEX_NAME
    document = json.loads(path.read_text())
    change(document)
    path.write_text(json.dumps(document))


# -------------------------------------------------------------------------- dataset folders

def test_write_and_load_round_trip(dataset):
    folder, entries = dataset
    written = write_index(folder, entries)
    loaded = load_dataset(folder)
    assert loaded == written
    assert [e.name for e in loaded] == ["bwv1002_mov6_a", "bwv1002_mov6_b", "bwv1003_mov3_a"]
    assert all(e.folder == folder for e in loaded)
    third = loaded[2]
    assert third.audio_path == folder / "bwv1003_mov3_a.wav"
    assert third.motion_path == folder / "bwv1003_mov3_a.npz"
    assert third.seconds == 2.0 and third.source == "bach-violin"
    motion = third.load_motion()
    assert motion.joints.shape == (60, 15, 3)
    assert np.allclose(motion.joints[[0, -1], 14, 0], [-0.2, 0.2])
    assert np.array_equal(motion.annotations["bow"], np.ones(60, np.int8))
    assert third.load_audio().shape == (2 * SR,)
    assert not list(folder.glob("*.part"))


def test_index_holds_exactly_the_documented_fields(dataset):
    folder, entries = dataset
    write_index(folder, entries)
    document = json.loads((folder / INDEX_NAME).read_text())
    assert document["format"] == "violinist-dataset" and document["version"] == 1
    assert document["entries"][0] == {
        "name": "bwv1002_mov6_a", "piece": "bwv1002_mov6", "violinist": "performer-a",
        "audio": "bwv1002_mov6_a.wav", "motion": "bwv1002_mov6_a.npz", "seconds": 1.0,
        "source": "synth"}


def test_missing_folder_and_index_raise(tmp_path):
    with pytest.raises(DatasetError, match="no dataset folder"):
        load_dataset(tmp_path / "absent")
    with pytest.raises(DatasetError, match="no dataset folder"):
        write_index(tmp_path / "absent", [_entry("a", "p")])
    with pytest.raises(DatasetError, match="has no index.json"):
        load_dataset(tmp_path)


@pytest.mark.parametrize("text, message", [
    ("{not json", "cannot read"), ("[]", "not a violinist-dataset index"),
    ('{"format": "other", "version": 1, "entries": []}', "not a violinist-dataset index"),
    ('{"format": "violinist-dataset", "version": 2, "entries": []}', "version 2"),
    ('{"format": "violinist-dataset", "version": 1, "entries": []}', "lists no entries"),
    ('{"format": "violinist-dataset", "version": 1, "entries": [3]}', "must be an object"),
])
def test_malformed_index_raises(tmp_path, text, message):
    (tmp_path / INDEX_NAME).write_text(text)
    with pytest.raises(DatasetError, match=message):
        load_dataset(tmp_path)


@pytest.mark.parametrize("change, message", [
    (lambda d: d["entries"][0].pop("piece"), "lacks piece"),
    (lambda d: d["entries"][0].update(tempo=120), "unknown keys tempo"),
    (lambda d: d["entries"][0].update(seconds=0), "seconds must be a number > 0"),
    (lambda d: d["entries"][0].update(seconds="1.0"), "seconds must be a number > 0"),
    (lambda d: d["entries"][0].update(motion="../elsewhere.npz"), "inside the dataset folder"),
    (lambda d: d["entries"][0].update(audio="/etc/take.wav"), "inside the dataset folder"),
    (lambda d: d["entries"][1].update(name="bwv1002_mov6_a"), "twice"),
])
def test_bad_entries_raise(dataset, change, message):
    folder, entries = dataset
    write_index(folder, entries)
    _rewrite_index(folder, change)
    with pytest.raises(DatasetError, match=message):
        load_dataset(folder)


@pytest.mark.parametrize("suffix, kind", [(".wav", "audio"), (".npz", "motion")])
def test_missing_file_raises(dataset, suffix, kind):
    folder, entries = dataset
    write_index(folder, entries)
    (folder / f"bwv1003_mov3_a{suffix}").unlink()
    with pytest.raises(DatasetError, match=f"{kind} file .* is missing"):
        load_dataset(folder)
    with pytest.raises(DatasetError, match=f"{kind} file .* is missing"):
        write_index(folder, entries)


def test_motion_removed_after_loading_raises(dataset):
    folder, entries = dataset
    entry = write_index(folder, entries)[0]
    entry.motion_path.unlink()
    with pytest.raises(DatasetError, match="motion file .* is missing"):
        entry.load_motion()


def test_corrupt_motion_raises_dataset_error(dataset):
    folder, entries = dataset
    entry = write_index(folder, entries)[0]
    entry.motion_path.write_bytes(b"not an npz")
    with pytest.raises(DatasetError, match="bwv1002_mov6_a"):
        entry.load_motion()


@pytest.mark.parametrize("fields, message", [
    ({"name": ""}, "entry name"), ({"name": "a/b"}, "path separator"),
    ({"piece": " "}, "piece"), ({"motion": "take.bvh"}, "must be a .npz file"),
    ({"seconds": float("nan")}, "seconds"), ({"seconds": -1.0}, "seconds"),
    ({"seconds": True}, "seconds"), ({"source": None}, "source"),
])
def test_entry_validation(fields, message):
    values = dict(name="take", piece="p", violinist="v", audio="take.wav", motion="take.npz",
                  seconds=1.0, source="synth")
    values.update(fields)
    with pytest.raises(DatasetError, match=message):
        DatasetEntry(**values)


def test_unbound_entry_and_empty_index_raise(tmp_path):
    entry = _entry("take", "p")
    with pytest.raises(DatasetError, match="no dataset folder yet"):
        entry.audio_path
    with pytest.raises(DatasetError, match="no entries"):
        write_index(tmp_path, [])


def test_duplicate_names_refused_on_write(dataset):
    folder, entries = dataset
    with pytest.raises(DatasetError, match="twice"):
        write_index(folder, [entries[0], entries[0]])
    assert not (folder / INDEX_NAME).exists()


# ------------------------------------------------------------------------------------ splits

def _many(pieces: int = 20, violinists: int = 3) -> list[DatasetEntry]:
    return [_entry(f"p{p:02d}_v{v}", f"piece{p:02d}", violinist=f"v{v}")
            for p in range(pieces) for v in range(violinists)]


def test_split_by_named_pieces():
    items = _many(4, 2)
    split = split_by_piece(items, val_pieces=["piece01"], test_pieces={"piece03"})
    assert [e.name for e in split.val] == ["p01_v0", "p01_v1"]
    assert [e.name for e in split.test] == ["p03_v0", "p03_v1"]
    assert [e.name for e in split.train] == ["p00_v0", "p00_v1", "p02_v0", "p02_v1"]
    assert split.pieces() == {"train": {"piece00", "piece02"}, "val": {"piece01"},
                              "test": {"piece03"}}


@pytest.mark.parametrize("val, test, message", [
    (["piece01"], ["piece01"], "both validation and test"),
    (["piece99"], [], "no item plays"),
    (["piece00", "piece01"], ["piece02", "piece03"], "no piece left for training"),
])
def test_split_by_piece_errors(val, test, message):
    with pytest.raises(DatasetError, match=message):
        split_by_piece(_many(4, 2), val, test)


def test_split_of_nothing_raises():
    with pytest.raises(DatasetError, match="no items"):
        split_by_piece([])


@pytest.mark.parametrize("seed", range(12))
def test_split_by_fraction_never_shares_a_piece(seed):
    items = _many(20, 3)
    split = split_by_fraction(items, val_fraction=0.1, test_fraction=0.15, seed=seed)
    pieces = split.pieces()
    assert len(pieces["val"]) == 2 and len(pieces["test"]) == 3 and len(pieces["train"]) == 15
    assert not pieces["train"] & pieces["val"]
    assert not pieces["train"] & pieces["test"]
    assert not pieces["val"] & pieces["test"]
    everything = split.train + split.val + split.test
    assert sorted(e.name for e in everything) == sorted(e.name for e in items)
    assert len(split.val) == 3 * len(pieces["val"])  # whole pieces move, every violinist


def test_split_by_fraction_is_seeded():
    items = _many(20, 3)
    first = split_by_fraction(items, seed=5)
    assert split_by_fraction(items, seed=5) == first
    others = {split_by_fraction(items, seed=s).pieces()["test"] for s in range(6, 12)}
    assert len(others | {first.pieces()["test"]}) > 1


def test_small_fractions_still_hold_out_one_piece():
    split = split_by_fraction(_many(3, 1), val_fraction=0.01, test_fraction=0.01)
    assert [len(split.train), len(split.val), len(split.test)] == [1, 1, 1]
    no_test = split_by_fraction(_many(3, 1), val_fraction=0.3, test_fraction=0.0)
    assert len(no_test.test) == 0 and len(no_test.val) == 1


@pytest.mark.parametrize("val, test, pieces", [(0.1, 0.1, 2), (0.5, 0.5, 10), (1.0, 0.0, 5),
                                               (-0.1, 0.1, 5)])
def test_split_by_fraction_errors(val, test, pieces):
    with pytest.raises(DatasetError):
        split_by_fraction(_many(pieces, 1), val_fraction=val, test_fraction=test)


# ------------------------------------------------------------- Bach layout, hand-made copy

INFO_HEADER = ("filename,collection,violinist,violinist_name,work,title,mov,movement,"
               "source_filename,start,end,length,repeat1,repeat2,score_filename,baroque_tuning\n")


def _bach_copy(root: Path, start: str = "0:00:02") -> Path:
    """Two recordings: 'ann_bwv1001_mov1' complete (3 notes, a double stop), 'bob_bwv1001_mov2'
    without an alignment."""
    rows = [f"ann_bwv1001_mov1,ann,ann,Ann A,BWV1001,Sonata No. 1,1,Adagio,ann.wav,{start},"
            "0:00:10,0:00:08,0,0,bwv1001_mov1,0\n",
            "bob_bwv1001_mov2,bob,bob,Bob B,BWV1001,Sonata No. 1,2,Fuga,bob.wav,0:00:00,"
            "0:00:10,0:00:10,0,0,bwv1001_mov2,0\n"]
    (root / "info.csv").write_text(INFO_HEADER + "".join(rows))
    for collection in ("ann", "bob"):
        for sub in ("audio", "notes", "alignments"):
            (root / sub / collection).mkdir(parents=True, exist_ok=True)
        sf.write(root / "audio" / collection / f"{collection}.wav", np.zeros(SR, np.float32), SR)
    (root / "notes/ann/ann_bwv1001_mov1.csv").write_text(
        "onset,offset,pitch,velocity\n0,12,67,64\n0,12,74,70\n12,24,79,80\n")
    (root / "alignments/ann/ann_bwv1001_mov1.csv").write_text(
        "start,end\n0.5,1.25\n0.5,1.25\n1.25,2.0\n")
    (root / "notes/bob/bob_bwv1001_mov2.csv").write_text("onset,offset,pitch,velocity\n0,1,60,64\n")
    return root


def test_bach_copy_counts_from_a_second_before_the_movement_start(tmp_path):
    recordings = load_bach_violin(_bach_copy(tmp_path))
    assert [r.name for r in recordings] == ["ann_bwv1001_mov1"]  # bob has no alignment
    ann = recordings[0]
    assert isinstance(ann, BachRecording)
    assert ann.start == 2.0 and ann.end == 10.0
    assert ann.audio_offset == 2.0 - MOVEMENT_LEAD_S == 1.0 and ann.seconds == 9.0
    # alignment times + start, counted from the audio's offset in the file
    assert ann.notes == [Note(1.5, 2.25, 67, 64), Note(1.5, 2.25, 74, 70), Note(2.25, 3.0, 79, 80)]
    assert all(type(n.onset) is float for n in ann.notes)
    assert ann.piece == "bwv1001_mov1" and ann.violinist == "Ann A" and ann.collection == "ann"
    assert ann.movement == "Adagio" and ann.work == "BWV1001"
    assert ann.audio_path == tmp_path / "audio" / "ann" / "ann.wav"


def test_a_file_of_two_movements_gives_each_its_own_audio_and_clock(two_movements):
    root, samples = two_movements
    first, second = load_bach_violin(root)
    assert (first.audio_offset, first.seconds) == (0.0, 4.0)
    assert (second.audio_offset, second.seconds) == (4.0, 6.0)
    np.testing.assert_array_equal(first.audio(), samples[:4 * SR])
    np.testing.assert_array_equal(second.audio(), samples[4 * SR:10 * SR])
    # the second movement's notes: its alignment + 5 s in the file, 4 s into its audio
    assert [(n.onset, n.pitch) for n in second.notes] == [(1.5, 76), (2.5, 78)]
    assert [(n.onset, n.pitch) for n in first.notes] == [(0.5, 69), (1.5, 71)]


def test_the_movements_of_one_file_share_one_decoding(two_movements, monkeypatch):
    import violinist.models.datasets as datasets
    from violinist.models.features import load_audio

    root, samples = two_movements
    decoded = []

    def counting(path, **kwargs):
        decoded.append(Path(path).name)
        return load_audio(path, **kwargs)

    monkeypatch.setattr(datasets, "load_audio", counting)
    first, second = load_bach_violin(root)
    audio = [first.audio(), second.audio(), first.audio()]
    assert decoded == ["cat.wav"]
    np.testing.assert_array_equal(audio[2], samples[:4 * SR])
    audio[2][:] = 0.0  # each movement's samples are its own copy
    np.testing.assert_array_equal(first.audio(), samples[:4 * SR])
    # a changed file is decoded again
    sf.write(root / "audio/cat/cat.wav", samples[:8 * SR], SR)
    assert len(first.audio()) == 4 * SR and decoded == ["cat.wav", "cat.wav"]


def test_a_movement_past_the_audio_s_end_is_one_line(two_movements):
    from violinist.models.errors import AudioError

    root, _ = two_movements
    with pytest.raises(AudioError, match=r"lies past the audio's end \(10.0 s\)"):
        movement_audio(root / "audio/cat/cat.wav", 12.0, 20.0)


def test_bach_copy_without_audio_is_left_out(tmp_path):
    root = _bach_copy(tmp_path)
    (root / "audio/ann/ann.wav").unlink()
    with pytest.raises(DatasetError, match="no recording .* has notes, an alignment and audio"):
        load_bach_violin(root)


@pytest.mark.parametrize("file, text, message", [
    ("alignments/ann/ann_bwv1001_mov1.csv", "start,end\n0.5,1.0\n", "has 3 notes but"),
    ("notes/ann/ann_bwv1001_mov1.csv", "onset,offset,pitch\n0,1,60\n", "lacks the column"),
    ("alignments/ann/ann_bwv1001_mov1.csv", "start,end\nx,1\n0.5,y\n,\n",
     "holds no playable note .*3 unreadable rows"),
    ("info.csv", "filename,collection\nann_bwv1001_mov1,ann\n", "lacks the column"),
])
def test_bach_copy_malformed_files_raise(tmp_path, file, text, message):
    root = _bach_copy(tmp_path)
    (root / file).write_text(text)
    with pytest.raises(DatasetError, match=message):
        load_bach_violin(root)


def test_the_rows_left_out_are_named_and_counted_in_the_summary_line(tmp_path):
    root = _bach_copy(tmp_path)
    with (root / "info.csv").open("a") as fh:
        fh.write("cat_bwv1001_mov1,cat,cat,Cat C,BWV1001,Sonata No. 1,1,Adagio,cat.wav,0:00:00,"
                 "0:00:10,0:00:10,0,0,bwv1001_mov1,0\n")
    for sub in ("notes", "alignments"):
        (root / sub / "cat").mkdir(parents=True)
        (root / sub / "cat/cat_bwv1001_mov1.csv").write_text(
            (root / sub / "ann/ann_bwv1001_mov1.csv").read_text())
    left_out = bach_left_out(root)  # bob has no alignment, cat's audio was never downloaded
    assert left_out == {"bob_bwv1001_mov2": "no notes or alignment file",
                        "cat_bwv1001_mov1": "no audio file"}
    recordings = load_bach_violin(root)
    assert bach_clean_summary(recordings, left_out) == (
        "1 recording: notes: 3 kept; nothing to repair; left out 2 of info.csv's 3 rows (1 with "
        "no notes or alignment file, 1 with no audio file)")
    assert bach_clean_summary(recordings, {}) == "1 recording: notes: 3 kept; nothing to repair"


def test_bach_copy_repairs_zero_length_notes_and_counts_them(tmp_path):
    """Estimated alignments hold notes whose start equals their end: repaired, never fatal."""
    root = _bach_copy(tmp_path)
    (root / "alignments/ann/ann_bwv1001_mov1.csv").write_text(
        "start,end\n0.5,0.5\n0.5,1.25\n1.25,1.25\n")
    (ann,) = load_bach_violin(root)
    assert ann.clean_report.zero_length == 2 and ann.clean_report.kept == 3
    assert ann.clean_report.summary() == "notes: 3 kept; repaired 2 zero-length"
    assert bach_clean_summary([ann, ann]) == "2 recordings: notes: 6 kept; repaired 4 zero-length"
    # The first ends after REPAIRED_NOTE_S (no later onset comes sooner); the last likewise.
    # (times from the audio's offset, 1 s into the file: the start, 2 s, less the lead)
    assert ann.notes == [Note(1.5, 1.5 + REPAIRED_NOTE_S, 67, 64), Note(1.5, 2.25, 74, 70),
                         Note(2.25, 2.25 + REPAIRED_NOTE_S, 79, 80)]


def test_bach_copy_bad_rows_are_dropped_and_counted(tmp_path):
    root = _bach_copy(tmp_path)
    (root / "notes/ann/ann_bwv1001_mov1.csv").write_text(
        "onset,offset,pitch,velocity\n0,12,67,64\n0,12,67,64\n12,24,x,80\n24,36,79,80\n")
    (root / "alignments/ann/ann_bwv1001_mov1.csv").write_text(
        "start,end\n0.5,1.25\n0.5,1.25\n1.25,2.0\nnan,2.5\n")
    (ann,) = load_bach_violin(root)
    assert ann.notes == [Note(1.5, 2.25, 67, 64)]
    assert ann.clean_report.summary() == ("notes: 1 kept; dropped 1 duplicate, "
                                          "1 non-finite time, 1 unreadable row")


def test_bach_missing_root_or_info_raises(tmp_path):
    with pytest.raises(DatasetError, match="no Bach Violin Dataset"):
        load_bach_violin(tmp_path / "absent")
    with pytest.raises(DatasetError, match="no info.csv"):
        load_bach_violin(tmp_path)


@pytest.mark.parametrize("text, seconds", [("0:00:01", 1.0), ("1:02:03.5", 3723.5),
                                           ("2:30", 150.0), ("45", 45.0)])
def test_parse_clock(text, seconds):
    assert parse_clock(text) == seconds


@pytest.mark.parametrize("text", ["", "a:b", "-1", "1:2:3:4", "nan"])
def test_parse_clock_rejects(text):
    with pytest.raises(DatasetError, match="h:mm:ss"):
        parse_clock(text)


def test_splits_work_on_recordings(tmp_path):
    ann = load_bach_violin(_bach_copy(tmp_path))[0]
    split = split_by_piece([ann], val_pieces=[], test_pieces=[])
    assert split.train == (ann,) and split.val == () and split.test == ()


# ----------------------------------------------------------- Bach Violin Dataset (shared copy)

def _data_rows(path: Path) -> int:
    return len(path.read_text().strip().splitlines()) - 1  # minus the header


def test_shared_bach_recordings_and_note_counts(bach_dir):
    recordings = {r.name: r for r in load_bach_violin(bach_dir)}
    # The three aligned recordings; emil-telmanyi's excerpt has no notes and is left out.
    assert sorted(recordings) == ["john-garner_bwv1002_mov6", "john-garner_bwv1002_mov7",
                                  "minji-kim_bwv1003_mov3"]
    counts = {name: len(r.notes) for name, r in recordings.items()}
    # Unisons written twice in the score (two rows of one pitch, one alignment) become one note,
    # as load_score reads them; one of minji-kim's held notes overlaps its next attack.
    assert counts == {"john-garner_bwv1002_mov6": 569, "john-garner_bwv1002_mov7": 684,
                      "minji-kim_bwv1003_mov3": 380}
    assert recordings["john-garner_bwv1002_mov7"].clean_report.duplicate == 2
    assert recordings["minji-kim_bwv1003_mov3"].clean_report.overlap_trimmed == 1
    for name, r in recordings.items():
        rows = _data_rows(bach_dir / "notes" / r.collection / f"{name}.csv")
        assert counts[name] == r.clean_report.kept == rows - r.clean_report.dropped
        onsets = np.array([n.onset for n in r.notes])
        assert np.all(np.diff(onsets) >= 0)
        assert r.start < r.notes[0].onset and r.notes[-1].offset <= r.end
    mov6 = recordings["john-garner_bwv1002_mov6"]
    assert mov6.start == 1.0 and mov6.piece == "bwv1002_mov6" and mov6.violinist == "John Garner"
    assert mov6.notes[0] == Note(onset=pytest.approx(2.12), offset=pytest.approx(2.248),
                                 pitch=71, velocity=64)
    mov7 = recordings["john-garner_bwv1002_mov7"]
    assert mov7.start == 0.0 and mov7.notes[0].onset == pytest.approx(1.856)
    minji = recordings["minji-kim_bwv1003_mov3"]
    assert minji.audio_path.suffix == ".opus"
    assert minji.notes[0].onset == minji.notes[1].onset == pytest.approx(2.536)  # double stop


ONSET_SR = 22_050
ONSET_HOP = 512


def _onset_score(envelope: np.ndarray, times: np.ndarray) -> float:
    """Mean onset strength in the 3 frames (~70 ms) from each time: the envelope peaks a few
    tens of ms after a note starts."""
    idx = np.round(np.asarray(times) * ONSET_SR / ONSET_HOP).astype(int)
    idx = idx[(idx >= 0) & (idx + 2 < len(envelope))]
    return float(np.max(np.stack([envelope[idx + d] for d in range(3)]), axis=0).mean())


def test_shared_bach_onsets_line_up_with_the_audio(bach_dir):
    import librosa

    from violinist.models.features import load_audio

    rng = np.random.default_rng(0)
    for r in load_bach_violin(bach_dir):
        audio = load_audio(r.audio_path, sample_rate=ONSET_SR)
        envelope = librosa.onset.onset_strength(y=audio, sr=ONSET_SR, hop_length=ONSET_HOP)
        onsets = np.unique([n.onset for n in r.notes])
        at_onsets = _onset_score(envelope, onsets)
        at_random = _onset_score(envelope, rng.uniform(onsets[0], onsets[-1], size=2_000))
        assert at_onsets > 1.5 * np.median(envelope), r.name
        assert at_onsets > 1.15 * at_random, r.name
        assert r.audio_offset == 0.0  # each shared movement has its own file: its clock
        if r.start > 0:  # without the movement's start the notes fall off their onsets
            assert at_onsets > 1.1 * _onset_score(envelope, onsets - r.start), r.name


# ---------------------------------------------------------------------- Kao & Su's pickles

def _train_split(n: int, t: int, lengths: list[int], offset: float) -> dict:
    keypoints = np.arange(n * t * 45, dtype=np.float64).reshape(n, t, 45) + offset
    aud = np.arange(n * t * 28, dtype=np.float64).reshape(n, t, 28) - offset
    for i, length in enumerate(lengths):  # Kao & Su pad with zeros past seq_len
        keypoints[i, length:] = 0.0
        aud[i, length:] = 0.0
    return {"aud": aud, "keypoints": keypoints, "seq_len": np.array(lengths)}


def _write_pickle(path: Path, data) -> Path:
    with path.open("wb") as fh:
        pickle.dump(data, fh)
    return path


def test_kao_su_train_reshapes_and_cuts(tmp_path):
    path = _write_pickle(tmp_path / "train.pkl", {"train": _train_split(3, 10, [10, 7, 4], 0.0),
                                                  "val": _train_split(2, 6, [6, 1], 0.5)})
    data = load_kao_su_train(path)
    assert len(data.train) == 3 and len(data.val) == 2
    assert list(data.train.lengths) == [10, 7, 4] and list(data.val.lengths) == [6, 1]
    second = data.train.keypoints[1]
    assert second.shape == (7, 15, 3) and second.dtype == np.float32
    # Row-major: value of (sequence 1, frame t, joint j, axis a) is ((1*10 + t)*15 + j)*3 + a.
    assert second[2, 14, 1] == ((1 * 10 + 2) * 15 + 14) * 3 + 1
    assert second[6, 0, 0] == (1 * 10 + 6) * 45
    assert data.train.features[2].shape == (4, 28)
    assert data.train.features[2][3, 27] == (2 * 10 + 3) * 28 + 27
    assert data.val.keypoints[0][0, 0, 0] == 0.5 and data.val.features[1].shape == (1, 28)


def _train_with(change) -> dict:
    data = {"train": _train_split(2, 5, [5, 3], 0.0), "val": _train_split(1, 5, [5], 0.0)}
    change(data)
    return data


@pytest.mark.parametrize("change, message", [
    (lambda d: d.pop("val"), "lacks the key 'val'"),
    (lambda d: d["train"].pop("seq_len"), "lacks the key 'seq_len'"),
    (lambda d: d["train"].update(aud=np.zeros((2, 5, 27))), r"\(N, T, 28\)"),
    (lambda d: d["train"].update(keypoints=np.zeros((2, 5, 42))), r"\(N, T, 45\)"),
    (lambda d: d["train"].update(keypoints=np.zeros((2, 4, 45))), "differ"),
    (lambda d: d["train"].update(seq_len=np.array([6, 3])), "whole lengths in 1..5"),
    (lambda d: d["train"].update(seq_len=np.array([0, 3])), "whole lengths"),
    (lambda d: d["train"].update(seq_len=np.array([2.5, 3])), "whole lengths"),
    (lambda d: d["train"].update(seq_len=np.array([5])), "N = 2"),
    (lambda d: d["train"]["aud"].__setitem__((0, 0, 0), np.nan), "NaN"),
    (lambda d: d.update(train=[1, 2]), "not a dict"),
])
def test_kao_su_train_errors(tmp_path, change, message):
    path = _write_pickle(tmp_path / "train.pkl", _train_with(change))
    with pytest.raises(DatasetError, match=message):
        load_kao_su_train(path)


def test_missing_or_corrupt_pickles_raise(tmp_path):
    with pytest.raises(DatasetError, match="no pickle file"):
        load_kao_su_train(tmp_path / "absent.pkl")
    corrupt = tmp_path / "corrupt.pkl"
    corrupt.write_bytes(b"\x80\x04not really a pickle")
    with pytest.raises(DatasetError, match="cannot read pickle"):
        load_kao_su_test(corrupt)
    truncated = tmp_path / "truncated.pkl"
    truncated.write_bytes(pickle.dumps({"train": {}})[:-3])
    with pytest.raises(DatasetError, match="cannot read pickle"):
        load_kao_su_train(truncated)
    with pytest.raises(DatasetError, match="not a dict"):
        load_kao_su_test(_write_pickle(tmp_path / "list.pkl", [1, 2, 3]))


def _test_data(t: int = 6) -> dict:
    keypoints = np.arange(t * 45, dtype=np.float64).reshape(1, t, 45)
    return {
        "keypoints_mean": np.arange(45, dtype=np.float64),
        "keypoints_std": np.full(45, 2.0),
        "Data": {"flower": {
            "02": {"aud": np.ones((t, 28)), "keypoints": keypoints[0],  # no batch axis
                   "sample_frame": np.arange(100, 100 + t)},
            "01": {"aud": np.zeros((1, t, 28)), "keypoints": keypoints,
                   "sample_frame": np.arange(t)[None]},
        }},
    }


def test_kao_su_test_takes_and_denormalize(tmp_path):
    data = load_kao_su_test(_write_pickle(tmp_path / "test.pkl", _test_data()))
    assert isinstance(data, KaoSuTest)
    assert [(t.piece, t.violinist) for t in data.takes] == [("flower", "01"), ("flower", "02")]
    assert data.keypoints_mean.shape == (15, 3) and data.keypoints_mean[1, 2] == 5.0
    first = data.take("flower", "01")
    assert first.features.shape == (6, 28) and first.keypoints.shape == (6, 15, 3)
    assert first.keypoints[1, 2, 0] == 45 + 6
    assert list(data.take("flower", "02").sample_frame) == list(range(100, 106))
    world = data.denormalize(first.keypoints)
    # world[t, j, a] = k * 2 + (3j + a)
    assert world[1, 2, 0] == (45 + 6) * 2 + 6
    assert world.shape == (6, 15, 3) and world.dtype == np.float32
    with pytest.raises(DatasetError, match="no test take"):
        data.take("flower", "10")


def _test_with(change) -> dict:
    data = _test_data()
    change(data)
    return data


@pytest.mark.parametrize("change, message", [
    (lambda d: d.pop("keypoints_std"), "lacks the key 'keypoints_std'"),
    (lambda d: d.update(keypoints_mean=np.zeros(44)), "must hold 45 values"),
    (lambda d: d.pop("Data"), "lacks the key 'Data'"),
    (lambda d: d.update(Data={}), "non-empty dict of pieces"),
    (lambda d: d["Data"].update(flower={}), "non-empty dict of violinists"),
    (lambda d: d["Data"]["flower"]["01"].pop("sample_frame"), "lacks the key 'sample_frame'"),
    (lambda d: d["Data"]["flower"]["01"].update(aud=np.zeros((1, 5, 28))), "differ in length"),
    (lambda d: d["Data"]["flower"]["01"].update(aud=np.zeros((1, 6, 20))), r"\(T, 28\)"),
    (lambda d: d["Data"]["flower"]["01"].update(keypoints=np.zeros((2, 6, 45))), "shape"),
])
def test_kao_su_test_errors(tmp_path, change, message):
    path = _write_pickle(tmp_path / "test.pkl", _test_with(change))
    with pytest.raises(DatasetError, match=message):
        load_kao_su_test(path)


def test_split_by_frames_holds_out_a_fifth_of_the_frames_and_never_leaks():
    from violinist.models.a2b_data import TrainingSequence
    from violinist.models.datasets import split_by_frames

    rng = np.random.default_rng(0)
    pieces = [f"p{i}" for i in range(6)]
    seqs = []
    for i in range(30):
        n = int(rng.integers(5, 40))
        seqs.append(TrainingSequence(np.zeros((n, 28), np.float32), np.zeros((n, 15, 3)),
                                     piece=pieces[i % 6], name=f"s{i}"))
    chosen = set()
    for seed in range(20):
        split = split_by_frames(seqs, seed=seed)
        train_pieces, val_pieces = split.pieces()["train"], split.pieces()["val"]
        assert train_pieces and val_pieces and not split.test
        assert not train_pieces & val_pieces
        assert len(split.train) + len(split.val) == len(seqs)
        assert sum(map(len, split.val)) >= 0.2 * sum(map(len, seqs))
        assert split_by_frames(seqs, seed=seed) == split  # seeded
        chosen.add(val_pieces)
    assert len(chosen) > 3  # the seed chooses
    one = [TrainingSequence(np.zeros((3, 28)), np.zeros((3, 15, 3)), "p", "a")]
    with pytest.raises(DatasetError):
        split_by_frames(one)
    with pytest.raises(DatasetError):
        split_by_frames(seqs, val_fraction=1.0)



def test_a_baroque_tuned_recording_says_it_sounds_a_semitone_low(tmp_path):
    root = _bach_copy(tmp_path)
    info = (root / "info.csv").read_text()
    (root / "info.csv").write_text(info.replace("bwv1001_mov1,0\n", "bwv1001_mov1,1\n"))
    (ann,) = load_bach_violin(root)
    assert ann.tuning_semitones == 1
    (tmp_path / "plain").mkdir()
    (plain,) = load_bach_violin(_bach_copy(tmp_path / "plain"))
    assert plain.tuning_semitones == 0
