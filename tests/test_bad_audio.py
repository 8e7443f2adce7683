"""Audio that is not music, or not audio: non-finite samples, a DC offset, clipping, and files
that are something else. Each refusal is one line; the decoders' own notes stay quiet."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import soundfile as sf

from conftest import REPO_ROOT, violin_line
from violinist.models.errors import AudioError
from violinist.models.features import (DC_OFFSET_LIMIT, SAMPLE_RATE, compute_features,
                                       describe_file, load_audio)


def _cli(*argv: str, verbose: bool = False) -> subprocess.CompletedProcess:
    env = dict(os.environ, OMP_NUM_THREADS="1", PYTHONPATH=str(REPO_ROOT))
    env.pop("VIOLINIST_VERBOSE", None)
    args = [sys.executable, "-m", "violinist", *(["--verbose"] if verbose else []), *argv]
    return subprocess.run(args, capture_output=True, text=True, cwd=REPO_ROOT, env=env,
                          timeout=300)


def _float_wav(path: Path, samples: np.ndarray) -> Path:
    sf.write(path, samples.astype(np.float32), SAMPLE_RATE, subtype="FLOAT")
    return path


@pytest.mark.parametrize("value", [np.nan, np.inf, -np.inf])
def test_a_file_of_non_finite_samples_is_refused(tmp_path, value):
    path = _float_wav(tmp_path / "bad.wav", np.full(2 * SAMPLE_RATE, value))
    with pytest.raises(AudioError, match="NaN or inf samples: not a playable recording"):
        load_audio(path)


def test_all_nan_wav_is_refused_by_animate_in_one_line(tmp_path):
    path = _float_wav(tmp_path / "nan.wav", np.full(SAMPLE_RATE, np.nan))
    out = tmp_path / "out"
    out.mkdir()
    proc = _cli("animate", str(path), "--export", str(out / "take.npz"), "--no-refine")
    assert proc.returncode == 1
    assert proc.stderr.splitlines() == [
        f"violinist: error: {path} holds NaN or inf samples: not a playable recording"]
    assert list(out.iterdir()) == []


def test_a_constant_level_is_silence(tmp_path):
    """A DC offset of 1.0 and nothing else (full scale, every sample): no sound to play."""
    with pytest.raises(AudioError, match=r"constant level \(a DC offset of \+1\).*silence"):
        compute_features(np.ones(2 * SAMPLE_RATE, np.float32))
    path = tmp_path / "dc.wav"
    sf.write(path, np.ones(2 * SAMPLE_RATE, np.float32), SAMPLE_RATE, subtype="PCM_16")
    with pytest.raises(AudioError, match="constant level"):
        compute_features(load_audio(path))


def test_music_on_a_dc_offset_plays_as_the_music_alone():
    music = violin_line(2.0)
    plain, offset = compute_features(music), compute_features(music + np.float32(0.5))
    # Equal but for float32 rounding of the shifted samples (felt in the quietest bands).
    np.testing.assert_allclose(offset[:, 13], plain[:, 13], atol=1e-3)  # log RMS
    for column in range(28):
        assert np.corrcoef(offset[:, column], plain[:, column])[0, 1] > 0.99, column
    small = music + np.float32(DC_OFFSET_LIMIT / 2)  # below the limit: used as decoded
    assert not np.allclose(compute_features(small), compute_features(music), atol=1e-6)


def test_music_clipped_at_full_scale_throughout_still_plays(tmp_path):
    """Clipping for the whole file (a 40x too loud recording, every sample at +-1 but the
    zero crossings) keeps the pitches and strokes: it is played, with finite features."""
    clipped = np.clip(40.0 * violin_line(2.0), -1.0, 1.0)
    assert np.mean(np.abs(clipped) == 1.0) > 0.8
    path = tmp_path / "clipped.wav"
    sf.write(path, clipped, SAMPLE_RATE, subtype="PCM_16")
    features = compute_features(load_audio(path))
    assert features.shape == (60, 28) and np.all(np.isfinite(features))


def test_a_text_file_named_mp3_is_one_line_naming_what_it_is(tmp_path):
    path = tmp_path / "notes.mp3"
    path.write_text("this is not audio\n" * 20)
    out = tmp_path / "out"
    out.mkdir()
    proc = _cli("animate", str(path), "--export", str(out / "take.npz"), "--no-refine")
    assert proc.returncode == 1
    assert proc.stderr.splitlines() == [
        f"violinist: error: {path} is not a readable audio file: it is a text file of "
        "360 bytes"]
    assert list(out.iterdir()) == []


def test_verbose_lets_the_decoders_speak(tmp_path):
    path = tmp_path / "notes.mp3"
    path.write_text("this is not audio\n" * 20)
    proc = _cli("animate", str(path), "--export", str(tmp_path / "take.npz"), "--no-refine",
                verbose=True)
    assert proc.returncode == 1
    lines = proc.stderr.splitlines()
    assert lines[-1].startswith(f"violinist: error: {path} is not a readable audio file")
    assert len(lines) > 1  # the decoders' own notes came through


def test_describe_file_from_size_and_magic(tmp_path):
    cases = {
        "empty.wav": b"",
        "text.mp3": "une note de musique\n".encode() * 3,
        "noise.wav": bytes(range(256)) * 2,
        "song.flac": b"fLaC" + bytes(96),
        "score.mxl": b"PK\x03\x04" + bytes(20),
        "tune.mid": b"MThd" + bytes(10),
    }
    for name, data in cases.items():
        (tmp_path / name).write_bytes(data)
    assert describe_file(tmp_path / "empty.wav") == "empty"
    assert describe_file(tmp_path / "text.mp3") == "a text file of 60 bytes"
    assert describe_file(tmp_path / "noise.wav") == "512 bytes of unrecognised data"
    assert describe_file(tmp_path / "song.flac") == "a FLAC file of 100 bytes"
    assert describe_file(tmp_path / "score.mxl") == "a zip archive of 24 bytes"
    assert describe_file(tmp_path / "tune.mid") == "a MIDI file of 14 bytes"


@pytest.mark.parametrize("name, data", [("noise.wav", bytes(range(256)) * 8),
                                        ("tune.flac", b"fLaC" + bytes(2000)),
                                        ("song.mid", b"MThd\x00\x00\x00\x06" + bytes(64))])
def test_unreadable_audio_says_what_the_file_is(tmp_path, name, data):
    path = tmp_path / name
    path.write_bytes(data)
    with pytest.raises(AudioError) as caught:
        load_audio(path)
    message = str(caught.value)
    assert "\n" not in message and describe_file(path) in message


def test_verbose_is_accepted_before_and_after_the_subcommand():
    from violinist.cli import build_parser

    parser = build_parser()
    assert parser.parse_args(["animate", "x.wav"]).verbose is False
    assert parser.parse_args(["--verbose", "animate", "x.wav"]).verbose is True
    assert parser.parse_args(["animate", "x.wav", "--verbose"]).verbose is True
    assert parser.parse_args(["train", "a2b", "-v"]).verbose is True


def test_probe_opens_audio_cheaply_and_refuses_what_load_audio_refuses(tmp_path):
    from violinist.models.features import probe_audio

    good = tmp_path / "tone.wav"
    sf.write(good, 0.1 * np.sin(np.linspace(0, 2000, SAMPLE_RATE)), SAMPLE_RATE)
    probe_audio(good)  # opens: no error
    noise = tmp_path / "noise.mp3"
    noise.write_bytes(np.random.default_rng(0).integers(0, 256, 5000, np.uint8).tobytes())
    text = tmp_path / "notes.wav"
    text.write_text("onset,offset,pitch\n")
    empty = tmp_path / "empty.wav"
    empty.write_bytes(b"")
    for path in (noise, text, empty, tmp_path / "absent.wav", tmp_path):
        with pytest.raises(AudioError) as probed:
            probe_audio(path)
        with pytest.raises(AudioError) as loaded:
            load_audio(path)
        assert str(probed.value) == str(loaded.value)  # the same one line
