"""violinist.models.music: the constants agree with what other parts say independently (the MJCF's
strings, note names, the feature hop)."""

from __future__ import annotations

import numpy as np

from violinist.models.excerpts import pitch_from_name
from violinist.models.features import num_frames
from violinist.models.music import (FPS, HOP, NUM_STRINGS, OPEN_PITCHES, SAMPLE_RATE, STRINGS,
                                    VIOLIN_HIGHEST, VIOLIN_LOWEST)


def test_open_pitches_are_the_named_open_strings_a_fifth_apart():
    octaves = (3, 4, 4, 5)  # G3 D4 A4 E5
    assert [pitch_from_name(f"{s}{o}") for s, o in zip(STRINGS, octaves)] == list(OPEN_PITCHES)
    assert np.all(np.diff(OPEN_PITCHES) == 7) and NUM_STRINGS == len(OPEN_PITCHES)
    assert VIOLIN_LOWEST == pitch_from_name("G3") and VIOLIN_HIGHEST == pitch_from_name("G7")


def test_the_mjcf_strings_are_these_lowest_first():
    from violinist.sim.body import load_model

    model = load_model(scene=False)
    radii = [float(model.geom(f"string_{s}").size[0]) for s in STRINGS]
    assert radii == sorted(radii, reverse=True)  # the G string is the thickest


def test_one_frame_per_hop_at_thirty_frames_a_second():
    assert HOP * FPS == SAMPLE_RATE and FPS == 30.0
    assert num_frames(3 * 60 * SAMPLE_RATE) == 5_400


def test_tuning_semitones_from_the_a():
    import pytest

    from violinist.models.errors import AudioError
    from violinist.models.music import BAROQUE_A4_HZ, CONCERT_A4_HZ, tuning_semitones

    assert tuning_semitones(CONCERT_A4_HZ) == 0 and tuning_semitones(BAROQUE_A4_HZ) == 1
    assert tuning_semitones(392.0) == 2 and tuning_semitones(466.2) == -1
    assert tuning_semitones(432.0) == 0  # less than half a semitone: read as concert pitch
    for bad in (200.0, 600.0, float("nan")):
        with pytest.raises(AudioError, match="A4 must be 300-500 Hz"):
            tuning_semitones(bad)
