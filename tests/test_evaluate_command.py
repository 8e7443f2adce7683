"""``violinist evaluate`` on a tiny dataset: the tables and plot it writes, the other audio it
adds, the pieces and checkpoints it refuses, the bow-change table of a model with a head; on a
tiny Bach Violin Dataset layout: the notes-path tables per recording and their summary, an A2B
that saw the piece, the synthesized truth's style."""

from __future__ import annotations

import json
from dataclasses import replace

import imageio.v3 as iio
import numpy as np
import pytest

from violinist import evaluation as ev
from violinist import motion_evaluation as me
from violinist.cli import main
from violinist.models.a2b import save_checkpoint
from violinist.models.notes import Note
from test_evaluation import CONFIG, posed_model
from test_train_a2b_command import write_tiny_dataset


@pytest.fixture(scope="module")
def tiny_eval(tmp_path_factory):
    """A tiny dataset and an untrained checkpoint whose manifest holds out 'gamma'."""
    root = tmp_path_factory.mktemp("eval")
    data = write_tiny_dataset(root / "data", seconds=2.0)
    ckpt = save_checkpoint(posed_model(), root / "a2b.pt",
                           {"held_out_piece": "gamma", "data": {"train_pieces": ["alpha"]}})
    return root, data, ckpt


def test_evaluate_command_writes_tables_and_plot(tiny_eval, tmp_path, capsys):
    root, data, ckpt = tiny_eval
    out = tmp_path / "out"
    argv = ["evaluate", "--data", str(data), "--checkpoint", str(ckpt), "--no-refiners",
            "--cache", str(root / "cache"), "-o", str(out)]
    assert main(argv) == 0
    printed = capsys.readouterr().out
    assert "A2B on gamma" in printed and ev.OTHER_AUDIO_ROW in printed
    document = json.loads((out / "a2b.json").read_text())
    assert list(document["rows"]) == [ev.A2B_ROW, ev.MEAN_POSE_ROW, ev.OTHER_AUDIO_ROW,
                                      ev.TIME_SHIFT_ROW]
    assert document["meta"]["piece"] == "gamma" and document["meta"]["other_piece"] != "gamma"
    assert (out / "a2b.md").read_text().startswith("| method | L1 (m) |")
    assert iio.imread(out / "right_wrist.png").shape[:2] == (750, 1000)
    attack = json.loads((out / "attack_f1.json").read_text())
    others = attack["meta"]["other_takes"]
    assert others and all("gamma" not in name for name in others)
    assert list(attack["rows"]) == ([ev.A2B_ROW, ev.MEAN_POSE_ROW]
                                    + [f"A2B, audio of {name}" for name in others]
                                    + ([f"A2B, other pieces' audio, {len(others)} pooled"]
                                       if len(others) > 1 else [])
                                    + [ev.TIME_SHIFT_ROW])
    assert "share A2B above" in printed


def test_evaluate_other_data_adds_other_audio_and_refuses_the_same_piece(tiny_eval, tmp_path,
                                                                        capsys):
    root, data, ckpt = tiny_eval
    base = ["evaluate", "--data", str(data), "--checkpoint", str(ckpt), "--no-refiners",
            "--cache", str(root / "cache")]
    assert main(base + ["-o", str(tmp_path / "one")]) == 0
    assert main(base + ["--other-data", str(data), "-o", str(tmp_path / "bad")]) == 1
    err = capsys.readouterr().err.strip()
    assert "holds takes of the evaluated piece 'gamma'" in err and len(err.splitlines()) == 1
    extra = write_tiny_dataset(tmp_path / "extra", seconds=2.0, pieces=("delta",))
    assert main(base + ["--other-data", str(extra), "-o", str(tmp_path / "two")]) == 0
    one = json.loads((tmp_path / "one" / "attack_f1.json").read_text())["meta"]["other_takes"]
    two = json.loads((tmp_path / "two" / "attack_f1.json").read_text())["meta"]["other_takes"]
    assert two[:len(one)] == one and len(two) > len(one)


@pytest.mark.parametrize("piece, message", [("nope", "holds no take of 'nope'"),
                                            ("alpha", "was trained on 'alpha'")])
def test_evaluate_refuses_unknown_or_trained_pieces(tiny_eval, tmp_path, capsys, piece, message):
    root, data, ckpt = tiny_eval
    argv = ["evaluate", "--data", str(data), "--checkpoint", str(ckpt), "--piece", piece,
            "--no-refiners", "--cache", str(root / "cache"), "-o", str(tmp_path)]
    assert main(argv) == 1
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1


def test_evaluate_missing_checkpoint_fails_in_one_line(tiny_eval, tmp_path, capsys):
    _, data, _ = tiny_eval
    assert main(["evaluate", "--data", str(data), "--checkpoint", str(tmp_path / "no.pt"),
                 "-o", str(tmp_path)]) == 1
    assert "no checkpoint at" in capsys.readouterr().err


def test_evaluate_adds_the_bow_change_table_for_a_model_with_a_head(tmp_path, capsys):
    import torch

    from violinist.models.datasets import load_dataset
    from violinist.models.skeleton import SkeletonSequence

    data = write_tiny_dataset(tmp_path / "data", seconds=2.0)
    for entry in load_dataset(data):  # give the motion the performer's bow directions
        motion = entry.load_motion()
        direction = np.where((np.arange(len(motion)) // 9) % 2 == 0, 1, -1)
        SkeletonSequence(motion.joints, annotations={"bow_direction": direction}).save(
            entry.motion_path)
    torch.manual_seed(0)
    model = replace(posed_model(), bow_change_head=torch.nn.Linear(CONFIG.hidden, 1).eval())
    ckpt = save_checkpoint(model, tmp_path / "a2b.pt",
                           {"held_out_piece": "gamma", "data": {"train_pieces": ["alpha"]}})
    out = tmp_path / "out"
    argv = ["evaluate", "--data", str(data), "--checkpoint", str(ckpt), "--no-refiners",
            "--cache", str(tmp_path / "cache"), "-o", str(out)]
    assert main(argv) == 0
    assert "Bow changes from A2B's hidden state" in capsys.readouterr().out
    document = json.loads((out / "bow_changes.json").read_text())
    assert list(document["rows"]) == [ev.BOW_CHANGE_ROW, ev.BOW_CHANGE_SHIFT_ROW, ev.WRIST_ROW,
                                      ev.WRIST_SHIFT_ROW, ev.HEAD_STROKES_ROW,
                                      ev.HEAD_STROKES_SHIFT_ROW]
    # 60 frames, the bow changing every 9 after the first stroke: 6 changes
    assert document["rows"][ev.BOW_CHANGE_ROW]["true"] == 6.0


# ----------------------------------------------- the notes path on a Bach Violin Dataset layout

INFO_HEADER = ("filename,collection,violinist,violinist_name,work,title,mov,movement,"
               "source_filename,start,end,length,repeat1,repeat2,score_filename,baroque_tuning\n")
RECORDINGS = (("ann", "BWV9001", 1, (67, 69, 71, 74)), ("bob", "BWV9001", 2, (74, 72, 69, 67)))
"""(collection, work, movement, pitches): two tiny aligned recordings of two pieces."""


@pytest.fixture(scope="module")
def tiny_bach(tmp_path_factory):
    """A Bach Violin Dataset layout with two 3-s recordings (synthesized audio, one note
    every 0.5 s from 0.5 s)."""
    import soundfile as sf

    from violinist.models.features import SAMPLE_RATE
    from violinist.sim.synth import synthesize

    root = tmp_path_factory.mktemp("bach")
    rows = []
    for collection, work, mov, pitches in RECORDINGS:
        name = f"{collection}_{work.lower()}_mov{mov}"
        rows.append(f"{name},{collection},{collection},{collection.title()},{work},Sonata,{mov},"
                    f"Movement,{collection}.wav,0:00:00,0:00:03,0:00:03,0,0,x,0\n")
        for sub in ("audio", "notes", "alignments"):
            (root / sub / collection).mkdir(parents=True, exist_ok=True)
        notes = [Note(0.5 + 0.5 * i, 0.95 + 0.5 * i, p) for i, p in enumerate(pitches)]
        audio = synthesize(notes)
        sf.write(root / "audio" / collection / f"{collection}.wav", audio, SAMPLE_RATE)
        (root / "notes" / collection / f"{name}.csv").write_text(
            "onset,offset,pitch,velocity\n" + "".join(
                f"{4 * i},{4 * i + 3},{n.pitch},80\n" for i, n in enumerate(notes)))
        (root / "alignments" / collection / f"{name}.csv").write_text(
            "start,end\n" + "".join(f"{n.onset},{n.offset}\n" for n in notes))
    (root / "info.csv").write_text(INFO_HEADER + "".join(rows))
    return root


def test_evaluate_bach_violin_writes_a_table_per_recording_and_a_summary(tiny_bach, tmp_path,
                                                                         capsys, monkeypatch):
    import json

    from violinist.models import transcription_tuning
    from violinist.cli import main

    # two configs instead of the full grid: the tuning's own tests cover the grid
    monkeypatch.setattr(transcription_tuning, "GRID", {"onset_threshold": (0.4, 0.5)})

    out = tmp_path / "out"
    argv = ["evaluate", "--bach-violin", str(tiny_bach), "--no-figure", "--no-progress",
            "--cache", str(tmp_path / "cache"), "-o", str(out)]
    assert main(argv) == 0
    printed = capsys.readouterr().out
    assert "ann_bwv9001_mov1 held out" in printed and "Summary over 2" in printed
    assert f"{tiny_bach}, 2 recordings: notes: 8 kept" in printed  # the cleaner's line
    assert "no score row: " in printed  # the tiny layout's score_filename is 'x'
    assert "'ann_bwv9001_mov1' has no usable score_filename" in printed
    for name in ("ann_bwv9001_mov1", "bob_bwv9001_mov2", "summary"):
        document = json.loads((out / "notes" / f"{name}.json").read_text())
        rows = document["rows"]
        # the shipped A2B never trained on these pieces, so its rows count as held out
        assert list(rows)[:2] == [me.A2B_ROW, me.A2B_DDPG_ROW]
        assert list(rows)[2:] == [me.NOTES_ROW, me.NOTES_DDPG_ROW, me.ORACLE_ROW]
        assert rows[me.ORACLE_ROW]["stroke F1 +-3"] == 1.0
        assert rows[me.ORACLE_ROW]["onset F1"] == 1.0
        assert 0.0 <= rows[me.NOTES_ROW]["onset F1"] <= 1.0
        assert "stroke F1 +-1" not in rows[me.A2B_ROW]
        header = (out / "notes" / f"{name}.md").read_text().splitlines()[0]
        assert header.startswith("| method | onset F1 |")  # the columns' own order
    meta = json.loads((out / "notes" / "ann_bwv9001_mov1.json").read_text())["meta"]
    assert meta["a2b_held_out"] is True and meta["tuned_on"] == ["bob_bwv9001_mov2"]
    assert meta["transcription"]["tuned_on"] == ["bob_bwv9001_mov2"]
    assert meta["transcription"]["grid_size"] == 2
    timing = json.loads((out / "notes" / "timing.json").read_text())["rows"]
    assert sorted(timing) == sorted(f"{name}: true notes, onsets +- {ms} ms"
                                    for name in ("ann_bwv9001_mov1", "bob_bwv9001_mov2")
                                    for ms in (10, 20))
    assert all(0.0 <= row[key] <= 1.0 for row in timing.values() for key in row)
    # a second run reads every motion from the cache and gives the same tables
    first = (out / "notes" / "summary.md").read_text()
    assert main(argv) == 0
    assert (out / "notes" / "summary.md").read_text() == first


def test_a_recording_whose_audio_does_not_open_is_left_out_and_said(tiny_bach, tmp_path,
                                                                     capsys, monkeypatch):
    """A third recording in the folder whose audio is 5000 bytes of noise: the other two are
    evaluated, the line says which was left out and why, the JSON keeps it; naming it with
    ``--recording`` refuses in one line."""
    import json
    import shutil

    from violinist.models import transcription_tuning
    from violinist.cli import main

    monkeypatch.setattr(transcription_tuning, "GRID", {"onset_threshold": (0.5,)})
    folder = tmp_path / "bach"
    shutil.copytree(tiny_bach, folder)
    name = "cat_bwv9001_mov3"
    for sub in ("audio", "notes", "alignments"):
        (folder / sub / "cat").mkdir()
    (folder / "audio" / "cat" / "cat.mp3").write_bytes(
        np.random.default_rng(0).integers(0, 256, 5000, np.uint8).tobytes())
    for sub in ("notes", "alignments"):
        shutil.copy(folder / sub / "ann" / "ann_bwv9001_mov1.csv",
                    folder / sub / "cat" / f"{name}.csv")
    with (folder / "info.csv").open("a") as fh:
        fh.write(f"{name},cat,cat,Cat,BWV9001,Sonata,3,Movement,cat.mp3,0:00:00,0:00:03,"
                 "0:00:03,0,0,x,0\n")
    out = tmp_path / "out"
    common = ["evaluate", "--bach-violin", str(folder), "--no-figure", "--no-progress",
              "--no-unseen-scores", "--cache", str(tmp_path / "cache"), "-o", str(out)]
    assert main(common) == 0
    printed = capsys.readouterr().out
    assert f"left out: {name}: " in printed and "is not a readable audio file" in printed
    assert "Summary over 2" in printed and f"{name} held out" not in printed
    meta = json.loads((out / "notes" / "summary.json").read_text())["meta"]
    assert list(meta["left_out_recordings"]) == [name]
    assert main([*common, "--recording", name]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "is not a readable audio file" in err[0]


def test_a2b_that_saw_the_piece_is_marked_and_refused_when_given_for_it(tiny_bach, tmp_path,
                                                                       capsys, monkeypatch):
    import json

    from violinist.models import transcription_tuning
    from violinist.models.a2b import save_checkpoint
    from test_evaluation import posed_model
    from violinist.cli import main

    monkeypatch.setattr(transcription_tuning, "GRID", {"onset_threshold": (0.5,)})
    saw = save_checkpoint(posed_model(), tmp_path / "saw.pt",
                          {"held_out_piece": "bwv9001_mov2",
                           "data": {"train_pieces": ["bwv9001_mov1"]}})
    common = ["evaluate", "--bach-violin", str(tiny_bach), "--no-figure", "--no-progress",
              "--policy", str(tmp_path / "none.pt"), "--cache", str(tmp_path / "cache"),
              "-o", str(tmp_path / "out")]
    assert main(common + ["--checkpoint", str(saw)]) == 0
    notes = tmp_path / "out" / "notes"
    ann = json.loads((notes / "ann_bwv9001_mov1.json").read_text())["rows"]
    assert list(ann)[0] == me.A2B_ROW + me.NOT_HELD_OUT
    bob = json.loads((notes / "bob_bwv9001_mov2.json").read_text())["rows"]
    assert me.A2B_ROW in bob and me.A2B_DDPG_ROW not in bob  # no policy: no refined rows
    summary = json.loads((notes / "summary.json").read_text())["rows"]
    assert f"{me.A2B_ROW} (1 of 2 recordings)" in summary and me.NOTES_ROW in summary
    assert not any(me.NOT_HELD_OUT in row for row in summary)
    capsys.readouterr()
    assert main(common + ["--a2b-checkpoint", f"bwv9001_mov1={saw}"]) == 1
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "trained on 'bwv9001_mov1'" in err
    assert main(common + ["--a2b-checkpoint", "bwv9001_mov1"]) == 1
    assert "PIECE=PATH" in capsys.readouterr().err
    assert main(common + ["--recording", "nobody"]) == 1
    assert "no recording nobody" in capsys.readouterr().err


def test_evaluate_writes_the_unseen_scores_table_unless_told_not_to(tiny_bach, tmp_path,
                                                                    monkeypatch):
    """``evaluate --bach-violin`` on a folder holding a score with no recording (a tiny
    MusicXML: C4, D4, E4, a chord G4+B4) writes its table; ``--no-unseen-scores`` does not."""
    import json
    import shutil

    from test_scores import tiny_score_xml
    from violinist import unseen_scores
    from violinist.cli import main
    from violinist.models import transcription_tuning

    monkeypatch.setattr(transcription_tuning, "GRID", {"onset_threshold": (0.5,)})
    folder = tmp_path / "bach"
    shutil.copytree(tiny_bach, folder)
    (folder / "scores" / "bwv9003").mkdir(parents=True)
    (folder / "scores" / "bwv9003" / "bwv9003_mov1.musicxml").write_text(tiny_score_xml())
    common = ["evaluate", "--bach-violin", str(folder), "--no-figure", "--no-progress",
              "--cache", str(tmp_path / "cache")]
    assert main(common + ["-o", str(tmp_path / "with")]) == 0
    rows = json.loads((tmp_path / "with" / "notes" / "unseen_scores.json").read_text())["rows"]
    assert set(rows) == {f"bwv9003_mov1: {v.name}" for v in unseen_scores.VARIANTS}
    for name, row in rows.items():
        assert row["stops"] > 0 and row["within 3 mm"] == 1.0, name
        assert row["penetr. frames (>5 mm)"] == 0 and row["limit viol."] == 0, name
    assert main(common + ["--no-unseen-scores", "-o", str(tmp_path / "without")]) == 0
    assert not (tmp_path / "without" / "notes" / "unseen_scores.json").exists()


@pytest.mark.parametrize("argv, message", [
    (["--bach-violin", "{missing}"], "no Bach Violin Dataset at"),
    (["--bach-violin", "{empty}"], "holds no score without an aligned recording"),
    (["--max-seconds", "0"], "--max-seconds must be positive"),
])
def test_the_unseen_scores_command_refuses_bad_input_in_one_line(argv, message, tmp_path, capsys, tiny_bach):
    from violinist.unseen_scores import main

    argv = [a.format(missing=tmp_path / "missing", empty=tiny_bach) for a in argv]
    assert main(argv) == 1
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1


@pytest.mark.slow
def test_evaluate_on_the_shared_recordings_each_held_out(bach_dir, tmp_path):
    """The whole notes-path table on the three shared recordings (their first 30 s; the
    transcription tuned on the other two recordings in full; the command's own cache, whose
    entries are keyed by content, so a run of the command before makes this one short)."""
    import json

    from violinist.cli import main

    out = tmp_path / "out"
    assert main(["evaluate", "--bach-violin", str(bach_dir), "--max-seconds", "30",
                 "--no-progress", "--no-figure", "-o", str(out)]) == 0
    summary = json.loads((out / "notes" / "summary.json").read_text())
    rows = summary["rows"]
    assert me.NOTES_DDPG_ROW in rows and me.SCORE_DDPG_ROW in rows and me.ORACLE_ROW in rows
    for name, meta in summary["meta"]["recordings"].items():
        assert name not in meta["transcription"]["tuned_on"] and len(meta["tuned_on"]) == 2
    oracle, notes = rows[me.ORACLE_ROW], rows[me.NOTES_DDPG_ROW]
    assert oracle["onset F1"] == 1.0 and oracle["pitch agr."] == 1.0
    assert notes["onset F1"] > notes["onset F1 shifted"]
    assert notes["stroke F1 +-3"] > notes["stroke F1 +-3 shifted"]
    assert oracle["limit viol."] == 0 and notes["limit viol."] == 0
    unseen = json.loads((out / "notes" / "unseen_scores.json").read_text())["rows"]
    assert {name.split(":")[0] for name in unseen} == {"bwv1004_mov1", "bwv1004_mov2",
                                                       "bwv1004_mov3", "bwv1004_mov4", "all"}
    for name, row in unseen.items():
        assert row["within 3 mm"] == 1.0 and row["penetr. frames (>5 mm)"] == 0, name
        assert row["bow on string"] >= 0.95 and row["limit viol."] == 0, name


def test_the_synth_truth_style_is_the_one_synth_plays_the_recording_with(tiny_bach):
    import argparse

    from violinist.models.datasets import load_bach_violin
    from violinist.commands import synth
    from violinist.commands.evaluate import _truth_player

    recording = load_bach_violin(tiny_bach)[0]
    assert _truth_player("default", recording) is None
    style, seed = _truth_player("synth", recording)
    parser = argparse.ArgumentParser()
    synth.add_arguments(parser)
    jobs = synth._jobs(parser.parse_args(["--bach-violin", str(tiny_bach), "--same-body",
                                          "-o", "unused"]))
    job = next(j for j in jobs if j.name == recording.name)
    assert style == job.style and seed == job.seed and style.body is None
