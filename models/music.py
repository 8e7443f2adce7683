"""Music and time-base constants every part shares: the violin's strings and range, the audio
sample rate, the feature hop and the frame rate of every motion (as robopianist keeps
``music/constants.py``)."""

from __future__ import annotations

import math

from violinist.models.errors import AudioError

STRINGS: tuple[str, ...] = ("G", "D", "A", "E")
"""The violin's strings, lowest first; string indices 0-3 everywhere follow this order."""
OPEN_PITCHES: tuple[int, ...] = (55, 62, 69, 76)
"""MIDI pitches of the open strings G3, D4, A4, E5, in :data:`STRINGS` order."""
NUM_STRINGS = len(STRINGS)
VIOLIN_LOWEST = OPEN_PITCHES[0]
"""MIDI pitch of the open G string (G3)."""
VIOLIN_HIGHEST = 103
"""MIDI pitch G7: the top of the playable range on the E string."""
SEMITONES_ON_STRING = VIOLIN_HIGHEST - OPEN_PITCHES[-1]
"""Highest stop above its open pitch on any string (27: the E string up to G7)."""

CONCERT_A4_HZ = 440.0
"""The A the open strings are tuned from, unless a recording says otherwise (Hz)."""
BAROQUE_A4_HZ = 415.0
"""Baroque pitch (Hz): a violin tuned to it sounds each written note about a semitone low (the
Bach Violin Dataset's ``baroque_tuning`` recordings)."""


def tuning_semitones(a4_hz: float) -> int:
    """Semitones from the pitch heard to the pitch fingered on a violin tuned to A4 =
    ``a4_hz`` Hz: ``round(12 log2(440 / a4_hz))`` (+1 at 415 Hz, 0 at 440). A player on a
    low-tuned violin stops the written note; the recording sounds it lower."""
    if not (math.isfinite(a4_hz) and 300.0 <= a4_hz <= 500.0):
        raise AudioError(f"the tuning's A4 must be 300-500 Hz, got {a4_hz:g}")
    return int(round(12.0 * math.log2(CONCERT_A4_HZ / a4_hz)))


SAMPLE_RATE = 44_100
"""Audio samples per second everywhere (decoding, features, synthesis, exports)."""
HOP = 1_470
"""Audio samples per motion frame."""
FPS = SAMPLE_RATE / HOP
"""Motion frames per second: 30.0 (skeletons, performances, rendered video)."""

POSITION_FIRST_FINGER_SEMITONES: tuple[int, ...] = (2, 4, 5, 7, 9, 11, 12, 14, 16, 17, 19, 21,
                                                     23, 24)
"""Semitones above the open string where the first finger stops in positions 1, 2, ..: the
second, third, .. degree of the open string's major scale (first position: B on the A string;
third position: D). In each position the fingers stop the semitones ``b - 1 .. b + 5`` above
the open string (``b`` the entry): finger 1 ``b - 1, b``, 2 ``b + 1, b + 2``, 3 ``b + 3, b + 4``,
4 ``b + 5`` (the first-position chart 1-2, 3-4, 5-6, 7)."""
NUM_FINGERS = 4
"""Stopping fingers of the left hand (1 index .. 4 little; 0 is an open string)."""
