"""The body on scores nothing was tuned on (violinist.unseen_scores)."""

from __future__ import annotations

import shutil

import pytest

from violinist.models.notes import NO_SLUR, Note
from violinist.unseen_scores import (COLUMNS, VARIANTS, Variant, played_notes, pooled_row,
                                     unseen_rows, unseen_scores, variant_style)


def test_the_unseen_scores_are_those_without_an_aligned_recording(bach_dir):
    from violinist.models.datasets import load_bach_violin

    recordings = load_bach_violin(bach_dir)
    found = unseen_scores(bach_dir, recordings)
    assert [p.stem for p in found] == [f"bwv1004_mov{k}" for k in (1, 2, 3, 4)]
    assert not {p.stem for p in found} & {r.piece for r in recordings}


def test_a_folder_without_scores_has_none(tmp_path):
    assert unseen_scores(tmp_path, []) == []


def test_every_musicxml_suffix_counts_and_a_recorded_piece_does_not(tmp_path):
    from types import SimpleNamespace

    scores = tmp_path / "scores" / "bwv9001"
    scores.mkdir(parents=True)
    for name in ("bwv9001_mov1.mxl", "bwv9001_mov2.musicxml", "bwv9001_mov3.xml", "notes.txt"):
        (scores / name).write_text("")
    found = unseen_scores(tmp_path, [SimpleNamespace(piece="bwv9001_mov1")])
    assert [p.name for p in found] == ["bwv9001_mov2.musicxml", "bwv9001_mov3.xml"]


def test_played_notes_drop_slurs_unless_kept_and_transpose_within_the_range():
    notes = [Note(0.0, 0.5, 67, slur=0), Note(0.5, 1.0, 69, slur=0), Note(2.0, 3.0, 71)]
    kept = played_notes(notes, Variant("kept", slurs=True, style=0))
    assert [n.slur for n in kept] == [0, 0, NO_SLUR]
    dropped = played_notes(notes, Variant("dropped", slurs=False, style=0))
    assert [(n.pitch, n.slur) for n in dropped] == [(67, NO_SLUR), (69, NO_SLUR), (71, NO_SLUR)]
    higher = played_notes(notes + [Note(3.0, 4.0, 100)], Variant("kept", slurs=True, style=0),
                          transpose=5)
    assert [(n.pitch, n.slur) for n in higher] == [(72, 0), (74, 0), (76, NO_SLUR)]


def test_the_variants_styles_are_seeded_and_on_the_shipped_body():
    from violinist.sim.performer import PerformerStyle

    assert variant_style(VARIANTS[0]) == PerformerStyle()
    other = variant_style(VARIANTS[-1], seed=3)
    assert other.body is None and other == variant_style(VARIANTS[-1], seed=3)
    assert other != variant_style(VARIANTS[-1], seed=4)


def test_pooled_rows_sum_counts_keep_the_worst_and_weight_the_shares():
    a = dict.fromkeys(COLUMNS, 0.0) | {"frames": 100.0, "sounding": 90.0, "stops": 80.0,
                                       "tip max (mm)": 1.5, "within 3 mm": 1.0,
                                       "bow on string": 1.0, "R-arm bone std (mm)": 1e-5}
    b = a | {"sounding": 10.0, "stops": 20.0, "tip max (mm)": 2.5, "within 3 mm": 0.5,
             "bow on string": 0.0, "penetr. frames (>5 mm)": 2.0}
    pooled = pooled_row([a, b])
    assert pooled["frames"] == 200 and pooled["sounding"] == 100 and pooled["stops"] == 100
    assert pooled["tip max (mm)"] == 2.5 and pooled["penetr. frames (>5 mm)"] == 2
    assert pooled["within 3 mm"] == pytest.approx(0.9)
    assert pooled["bow on string"] == pytest.approx(0.9)


def test_an_unseen_score_is_played_within_the_body_targets(bach_dir, tmp_path):
    """The first 12 s of BWV 1004's Sarabanda (chords of three and four notes), which no
    constant of the body was set on, through the notes path with its slurs in the default
    style and without them in a random style: every planned stop within 3 mm, the hair on
    the planned strings in at least 95 % of sounding frames, nothing 5 mm inside anything,
    no joint past its range, the right arm rigid."""
    score = bach_dir / "scores" / "bwv1004" / "bwv1004_mov3.mxl"
    copy = tmp_path / "sarabanda.mxl"
    shutil.copy(score, copy)  # the row is named after the file
    rows = unseen_rows([copy], variants=(VARIANTS[0], VARIANTS[-1]), max_seconds=12.0)
    assert set(rows) == {f"sarabanda: {VARIANTS[0].name}", f"sarabanda: {VARIANTS[-1].name}"}
    for name, row in rows.items():
        assert set(row) == set(COLUMNS)
        assert row["stops"] > 300, name
        assert row["within 3 mm"] == 1.0, name
        assert row["bow on string"] >= 0.95, name
        assert row["penetr. frames (>5 mm)"] == 0, name
        assert row["limit viol."] == 0, name
        assert row["R-arm bone std (mm)"] < 0.1, name


def test_an_unreadable_score_is_left_out_with_its_reason(tmp_path):
    from test_scores import tiny_score_xml

    bad, good = tmp_path / "broken.musicxml", tmp_path / "tiny.musicxml"
    bad.write_text("<score-partwise><part id='P1'>")
    good.write_text(tiny_score_xml())
    skipped: list[str] = []
    rows = unseen_rows([bad, good], variants=VARIANTS[:1], skipped=skipped)
    assert list(rows) == [f"tiny: {VARIANTS[0].name}"]
    assert rows[f"tiny: {VARIANTS[0].name}"]["within 3 mm"] == 1.0
    assert len(skipped) == 1 and "broken.musicxml" in skipped[0]
    skipped.clear()
    assert unseen_rows([good], variants=VARIANTS[:1], max_seconds=1e-4, skipped=skipped) == {}
    assert skipped == ["tiny.musicxml: no note starts in the first 0.0001 s"]


def test_a_whole_work_and_a_second_file_of_one_piece_are_not_played_again(tmp_path):
    """The full dataset's layout: a whole work's score beside its movements', and a
    movement's score under another stem (as info.csv's ``score_filename`` names it)."""
    from types import SimpleNamespace

    from violinist.unseen_scores import score_piece

    scores = tmp_path / "scores" / "bwv9001"
    scores.mkdir(parents=True)
    for name in ("bwv9001.mxl", "bwv9001_mov1.mxl", "bwv9001_mov2_10.mxl", "bwv9001_mov2.mxl",
                 "bwv9001_mov3_00.mxl", "sonata.mxl"):
        (scores / name).write_text("")
    found = unseen_scores(tmp_path, [SimpleNamespace(piece="bwv9001_mov1")])
    assert [p.name for p in found] == ["bwv9001_mov2.mxl", "bwv9001_mov3_00.mxl", "sonata.mxl"]
    assert score_piece("x/BWV9001_mov2_10.mxl") == "bwv9001_mov2"
    assert score_piece("bwv9001.mxl") is None and score_piece("sonata.mxl") == "sonata"
