"""Shared test fixtures: the Bach Violin Dataset's folder, synthetic violin tones and a toy
MJCF violinist for rendering."""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, settings

REPO_ROOT = Path(__file__).resolve().parents[1]
# librosa's first call compiles with numba (~15 s): cache the compiled code inside the repo.
os.environ.setdefault("NUMBA_CACHE_DIR", str(REPO_ROOT / ".cache" / "numba"))
os.environ.setdefault("MUJOCO_GL", "egl")

# Hypothesis (tests/test_fuzz.py): derandomized, so every run tries the same examples; the
# default profile keeps the suite fast, HYPOTHESIS_PROFILE=slow (make test-slow) tries 20x more.
FUZZ_PROFILES = {"default": 25, "slow": 500}
"""Examples per cheap fuzzed entry point, by profile (costly ones take a fraction)."""
for _name, _examples in FUZZ_PROFILES.items():
    settings.register_profile(_name, max_examples=_examples, derandomize=True, database=None,
                              deadline=None, print_blob=True,
                              suppress_health_check=[HealthCheck.too_slow,
                                                     HealthCheck.data_too_large])
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "default"))

TONE_SAMPLE_RATE = 44_100
TONE_NOTE_SECONDS = 0.25
"""Each note of the synthetic violin line lasts this long (4 notes a second)."""
TONE_HARMONICS = 6


def violin_line(seconds: float, sample_rate: int = TONE_SAMPLE_RATE, seed: int = 0) -> np.ndarray:
    """A violin-like line: notes of 0.25 s (G3-E6), 6 harmonics, 20 ms attacks, a little bow
    noise, peak about 0.5 -> (n,) float32. The same seed gives the same signal."""
    rng = np.random.default_rng(seed)
    n = int(round(seconds * sample_rate))
    per_note = max(1, int(round(TONE_NOTE_SECONDS * sample_rate)))
    pitches = rng.integers(55, 89, size=n // per_note + 1)
    freq = np.repeat(440.0 * 2.0 ** ((pitches - 69) / 12.0), per_note)[:n]
    phase = np.cumsum(2 * np.pi * freq / sample_rate)
    tone = sum(np.sin(k * phase) / k for k in range(1, TONE_HARMONICS + 1))
    attack = np.minimum(1.0, (np.arange(n) % per_note) / (0.02 * sample_rate))
    signal = 0.25 * attack * tone + 0.005 * rng.standard_normal(n)
    return signal.astype(np.float32)


@pytest.fixture
def make_tone() -> Callable[..., np.ndarray]:
    """``make_tone(seconds, sample_rate=44100, seed=0)`` -> a synthetic violin line (n,)."""
    return violin_line


@pytest.fixture
def violin_tone(tmp_path: Path) -> Path:
    """A 2-second synthetic violin line written as a 44.1 kHz mono 16-bit wav."""
    import soundfile as sf

    path = tmp_path / "violin_tone.wav"
    sf.write(path, violin_line(2.0), TONE_SAMPLE_RATE, subtype="PCM_16")
    return path


def midi_file_notes(path: Path) -> list[tuple[float, float, int, int]]:
    """(onset s, offset s, pitch, velocity) of every note of a MIDI file, paired by mido alone,
    in the order the notes end; fails when a note is never switched off."""
    import mido

    now, sounding, found = 0.0, {}, []
    for message in mido.MidiFile(path):
        now += message.time
        if message.type == "note_on" and message.velocity > 0:
            sounding[message.note] = (now, message.velocity)
        elif message.type in ("note_on", "note_off"):
            onset, velocity = sounding.pop(message.note)
            found.append((onset, now, message.note, velocity))
    assert not sounding, f"notes never switched off: {sorted(sounding)}"
    return found


@pytest.fixture
def one_torch_thread():
    """Small networks run fastest, and most repeatably, on one thread of a shared machine."""
    import torch

    previous = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(previous)


@pytest.fixture(scope="session")
def bach_dir() -> Path:
    """The Bach Violin Dataset at ../shared/data/bach-violin, or skip when it is absent."""
    from violinist.models.datasets import DEFAULT_BACH_VIOLIN

    if not (DEFAULT_BACH_VIOLIN / "info.csv").is_file():
        pytest.skip(f"Bach Violin Dataset not found at {DEFAULT_BACH_VIOLIN} "
                    "(expected ../shared/data/bach-violin beside the repository)")
    return DEFAULT_BACH_VIOLIN


BACH_INFO_HEADER = ("filename,collection,violinist,violinist_name,work,title,mov,movement,"
                    "source_filename,start,end,length,repeat1,repeat2,score_filename,"
                    "baroque_tuning\n")


@pytest.fixture
def two_movements(tmp_path) -> tuple[Path, np.ndarray]:
    """A Bach Violin Dataset layout whose one 10-s file (``audio/cat/cat.wav``, 44.1 kHz)
    holds two movements: ``cat_bwv1001_mov1`` from 0 to 4 s (A4 tones) and
    ``cat_bwv1001_mov2`` from 5 to 10 s (E5 tones), each aligned from its own start (notes at
    0.5-1.5 and 1.5-3.0 s after it: A4, B4 and E5, F#5) -> (root, the file's samples)."""
    import soundfile as sf

    sr = TONE_SAMPLE_RATE
    root = tmp_path / "bach"
    rows = [f"cat_bwv1001_mov{m},cat,cat,Cat C,BWV1001,Sonata No. 1,{m},M{m},cat.wav,{a},{b},"
            "0:00:04,0,0,x,0\n" for m, a, b in ((1, "0:00:00", "0:00:04"),
                                               (2, "0:00:05", "0:00:10"))]
    for sub in ("audio", "notes", "alignments"):
        (root / sub / "cat").mkdir(parents=True)
    (root / "info.csv").write_text(BACH_INFO_HEADER + "".join(rows))
    t = np.arange(10 * sr) / sr
    audio = np.where(t < 4.5, 0.2 * np.sin(2 * np.pi * 440.0 * t),
                     0.2 * np.sin(2 * np.pi * 659.3 * t)).astype(np.float32)
    sf.write(root / "audio/cat/cat.wav", audio, sr)
    for m, pitch in ((1, 69), (2, 76)):
        (root / f"notes/cat/cat_bwv1001_mov{m}.csv").write_text(
            f"onset,offset,pitch,velocity\n0,12,{pitch},64\n12,24,{pitch + 2},64\n")
        (root / f"alignments/cat/cat_bwv1001_mov{m}.csv").write_text(
            "start,end\n0.5,1.5\n1.5,3.0\n")
    return root, sf.read(root / "audio/cat/cat.wav", dtype="float32")[0]


# A few capsules named like the MJCF violinist (each geom's name starts with its part) and
# coloured the same way, by materials: the clothes dark, the "figure_<part>" materials red, blue
# and green, so that only the figure preset makes the arms red or blue; "r_closeup"/"l_closeup"
# look straight at the right/left upper arm from 0.35 m.
TOY_MJCF = """
<mujoco model="toy violinist">
  <compiler angle="radian" autolimits="true"/>
  <asset>
    <material name="clothes" rgba="0.13 0.13 0.17 1" specular="0.3"/>
    <material name="skin" rgba="0.87 0.68 0.56 1"/>
    <material name="figure_torso" rgba="0.22 0.66 0.30 1"/>
    <material name="figure_left_arm" rgba="0.20 0.40 0.88 1"/>
    <material name="figure_right_arm" rgba="0.88 0.16 0.14 1"/>
  </asset>
  <worldbody>
    <light name="key" pos="0 -1 4" dir="0 0.25 -1" castshadow="true"/>
    <geom name="floor" type="plane" size="3 3 0.1" rgba="0.8 0.8 0.8 1"/>
    <camera name="front" pos="0 -3.2 1.1" xyaxes="1 0 0 0 0 1"/>
    <camera name="side" pos="3.2 0 1.1" xyaxes="0 1 0 0 0 1"/>
    <camera name="r_closeup" pos="-0.42 -0.35 1.6" xyaxes="1 0 0 0 0 1"/>
    <camera name="l_closeup" pos="0.42 -0.35 1.6" xyaxes="1 0 0 0 0 1"/>
    <body name="pelvis" pos="0 0 1.0">
      <geom name="torso_hips" type="capsule" fromto="-0.12 0 0 0.12 0 0" size="0.1"
            material="clothes"/>
      <geom name="torso_right_leg" type="capsule" fromto="-0.1 0 0 -0.1 0 -0.95" size="0.06"/>
      <geom name="torso_left_leg" type="capsule" fromto="0.1 0 0 0.1 0 -0.95" size="0.06"/>
      <geom name="torso_thorax" type="capsule" fromto="0 0 0.05 0 0 0.55" size="0.14"
            material="clothes"/>
      <geom name="torso_head" type="sphere" pos="0 0 0.8" size="0.11" material="skin"/>
      <body name="r_arm" pos="-0.25 0 0.6">
        <joint name="r_shoulder" type="hinge" axis="0 1 0" range="-1.5 1.5"/>
        <geom name="right_arm_upper" type="capsule" fromto="0 0 0 -0.35 0 0" size="0.05"
              material="clothes"/>
        <geom name="right_arm_hand" type="sphere" pos="-0.38 0 0" size="0.04" material="skin"/>
        <geom name="bow_stick" type="capsule" fromto="-0.38 0 0 -0.38 -0.55 0.1" size="0.01"/>
        <geom name="bow_hair" type="box" pos="-0.38 -0.27 0.03" size="0.004 0.25 0.004"/>
      </body>
      <body name="l_arm" pos="0.25 0 0.6">
        <joint name="l_shoulder" type="hinge" axis="0 1 0" range="-1.5 1.5"/>
        <geom name="left_arm_upper" type="capsule" fromto="0 0 0 0.35 0 0" size="0.05"
              material="clothes"/>
      </body>
      <geom name="violin_body" type="box" pos="0.12 -0.25 0.62" size="0.1 0.03 0.17"/>
      <geom name="string_A" type="capsule" fromto="0.12 -0.285 0.47 0.12 -0.285 0.77"
            size="0.003"/>
    </body>
  </worldbody>
</mujoco>
"""


@pytest.fixture(scope="session")
def toy():
    """The toy violinist of :data:`TOY_MJCF`, compiled."""
    import violinist.sim  # noqa: F401  (sets MUJOCO_GL before mujoco is imported)
    import mujoco

    return mujoco.MjModel.from_xml_string(TOY_MJCF)


def filled_buffer(obs_dim: int, action_dim: int, n: int, seed: int = 0):
    """A DDPG ReplayBuffer of ``n`` random transitions (seeded)."""
    from violinist.policies.ddpg import ReplayBuffer

    rng = np.random.default_rng(seed)
    buffer = ReplayBuffer(obs_dim, action_dim, n, seed=seed)
    for _ in range(n):
        buffer.add(rng.normal(size=obs_dim), rng.uniform(-1, 1, action_dim), rng.normal(),
                   rng.normal(size=obs_dim), rng.random() < 0.1, rng.random() < 0.1)
    return buffer


def agent_with_history(normalize_obs: bool = True):
    """A small TD3 DDPGAgent (3-D observations, 2-D actions) after 5 seeded updates."""
    from violinist.policies.ddpg import DDPGAgent, DDPGConfig, seed_everything

    seed_everything(4)
    agent = DDPGAgent(3, [-1.0, 0.0], [1.0, 2.0],
                      DDPGConfig(hidden_sizes=(16,), td3=True, normalize_obs=normalize_obs))
    buffer = filled_buffer(3, 2, 32)
    agent.observe(buffer.obs * 3 + 1)
    for _ in range(5):
        agent.update(buffer.sample(8))
    return agent


@pytest.fixture(scope="module")
def body_motion():
    """A body trajectory with a swaying torso and a bowing arm: (violinist, qpos, skeleton)."""
    from violinist.sim.arm_task import synthetic_targets
    from violinist.sim.body import Violinist
    from violinist.sim.ik import retarget_skeleton

    body = Violinist()
    skeleton = synthetic_targets(1, 90, seed=11, violinist=body)[0]
    # Rebuild the qpos the synthetic skeleton came from by retargeting the body to it.
    qpos = retarget_skeleton(body, skeleton)
    return body, qpos, body.skeleton_sequence(qpos)



# The bowing-arm environment of tests/test_arm_env.py and tests/test_arm_task.py: two synthetic
# skeleton sequences of 120 frames, episodes of 40 frames.
@pytest.fixture(scope="module")
def targets() -> list[np.ndarray]:
    from violinist.sim.arm_task import synthetic_targets

    return synthetic_targets(2, 120, seed=3)


@pytest.fixture(scope="module")
def env(targets):
    from violinist.sim.arm_env import BowingArmEnv
    from violinist.sim.arm_task import ArmEnvConfig

    return BowingArmEnv(targets, config=ArmEnvConfig(episode_frames=40))


def arm_env_rollout(env, seed, steps, actions):
    """Reset ``env`` with ``seed`` and take ``steps`` of ``actions`` -> (observations
    (steps + 1, obs_dim), the reset's info)."""
    obs, info = env.reset(seed=seed)
    out = [obs]
    for k in range(steps):
        obs, *_ = env.step(actions[k])
        out.append(obs)
    return np.array(out), info


# The animate pipeline's inputs of tests/test_pipeline.py and tests/test_animate_command.py,
# made once a session.
@pytest.fixture(scope="session")
def toy_a2b(tmp_path_factory):
    """A tiny untrained A2B whose outputs stay within ~1 cm of the body's home pose."""
    from violinist.models.a2b import A2BConfig, A2BModel, make_manifest, save_checkpoint
    from violinist.models.skeleton import Normalizer, root_centre
    from violinist.sim.body import Violinist

    body = Violinist()
    home = body.skeleton(body.home_qpos())[None]
    config = A2BConfig(hidden=8, n_pca=4, delay=2)
    model = A2BModel.untrained(config, seed=0)
    flat = root_centre(home).reshape(-1)
    model = A2BModel(net=model.net, config=config, feature_stats=model.feature_stats,
                     normalizer=Normalizer(mean=flat, std=np.full(45, 0.01, np.float32)),
                     pca=model.pca, root=home[0, 0])
    path = tmp_path_factory.mktemp("ckpt") / "toy_a2b.pt"
    save_checkpoint(model, path, make_manifest(data="toy", command="test"))
    return path


@pytest.fixture(scope="session")
def short_wav(tmp_path_factory):
    """Two seconds of the built-in three-note excerpt, synthesized (seed 0), as a wav."""
    from violinist.models.excerpts import builtin_excerpt
    from violinist.sim.synth import synthesize, write_wav

    notes = builtin_excerpt("three_notes")
    path = tmp_path_factory.mktemp("audio") / "three.wav"
    return write_wav(path, synthesize(notes, seed=0)[: 44_100 * 2])


NOTES_SECONDS = 4.0


@pytest.fixture(scope="session")
def played(tmp_path_factory):
    """Four seconds of the built-in BWV 1004 excerpt, synthesized, and its notes played by
    the notes source with the shipped DDPG policy (no transcription: the notes are given)."""
    from violinist.models.excerpts import builtin_excerpt
    from violinist.pipeline import AnimateOptions, Pipeline
    from violinist.sim.synth import synthesize, write_wav

    notes = [n for n in builtin_excerpt("bwv1004") if n.onset < NOTES_SECONDS]
    audio = synthesize(notes, seed=0)[: int(44_100 * NOTES_SECONDS)]
    wav = write_wav(tmp_path_factory.mktemp("notes") / "bwv1004.wav", audio)
    pipeline = Pipeline(AnimateOptions(motion="notes", progress=False))
    return notes, wav, pipeline, pipeline.analyse(wav, notes=notes)
