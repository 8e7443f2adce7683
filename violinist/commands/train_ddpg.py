"""``violinist train ddpg``: train the bowing-arm tracker (DDPG, or TD3 with ``--td3``) on the
ground-truth skeletons of dataset folders, evaluating on held-out pieces; writes the policy, its
manifest (JSON beside it) and the learning curve (PNG beside it)."""

from __future__ import annotations

import argparse
from pathlib import Path

import violinist.assets

HELP = "train the DDPG bowing-arm policy on dataset motion (held-out pieces for evaluation)"
DEFAULT_OUT = violinist.assets.DDPG_CHECKPOINT
DEFAULT_STEPS = 60_000
MANIFEST_VERSION = 1
SYNTHETIC_FRAMES = 600
"""Frames per synthetic sequence (``--synthetic``)."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from violinist.models.datasets import DEFAULT_BACH_VIOLIN

    parser.add_argument("--data", type=Path, action="append", default=[],
                        help="dataset folder with ground-truth motion (repeatable)")
    parser.add_argument("--bach", type=Path, nargs="?", const=DEFAULT_BACH_VIOLIN, default=None,
                        metavar="DIR",
                        help="also train on the performer playing the Bach Violin Dataset's "
                             f"aligned notes (default {DEFAULT_BACH_VIOLIN}); one piece in five is "
                             "held out for evaluation")
    parser.add_argument("--styles", type=int, default=2,
                        help="performer styles (playing habits, shipped body) per recording")
    parser.add_argument("--synthetic", type=int, default=0, metavar="N",
                        help="also train on N synthetic bowing sequences of the body's own arm "
                             "(and hold out a quarter of them when no dataset is given)")
    parser.add_argument("--steps", type=int, default=DEFAULT_STEPS,
                        help=f"environment steps (default {DEFAULT_STEPS})")
    parser.add_argument("--td3", action="store_true", help="TD3 instead of DDPG")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--action-mode", choices=("absolute", "increment", "residual"), default="absolute")
    parser.add_argument("--episode-frames", type=int, default=None,
                        help="frames per training episode (default: ArmEnvConfig's)")
    parser.add_argument("--max-minutes", type=float, default=None,
                        help="stop at the first evaluation after this much training time")
    parser.add_argument("--eval-piece", action="append", default=[], metavar="P",
                        help="hold out this piece for evaluation (repeatable; default one "
                             "piece in five, chosen by --seed); use A2B's held-out piece so "
                             "the refiner comparison runs on motion neither model saw")
    parser.add_argument("--eval-every", type=int, default=None,
                        help="environment steps between evaluations (default 5000)")
    parser.add_argument("-o", "--out", type=Path, default=DEFAULT_OUT,
                        help=f"policy file (default: the shipped policy, assets/checkpoints/"
                             f"{DEFAULT_OUT.name} in the package); .json and .png beside it")
    parser.add_argument("--no-progress", action="store_true")


def _split(items, seed: int, eval_pieces: list[str]):
    """Split by piece: the named pieces held out, else one in five chosen by ``seed``."""
    from violinist.models.datasets import split_by_fraction, split_by_piece
    from violinist.models.errors import DatasetError

    if not eval_pieces:
        return split_by_fraction(items, val_fraction=0.2, test_fraction=0.0, seed=seed)
    missing = set(eval_pieces) - {item.piece for item in items}
    if missing:
        raise DatasetError(f"--eval-piece names no piece of the data: {', '.join(sorted(missing))}")
    return split_by_piece(items, val_pieces=eval_pieces)


def _dataset_motion(folders: list[Path], seed: int, eval_pieces: list[str]):
    """(train skeletons, held-out skeletons, description) from dataset folders, split by piece."""
    from violinist.models.datasets import load_dataset

    entries = [e for folder in folders for e in load_dataset(folder)]
    split = _split(entries, seed, eval_pieces)
    train = [e.load_motion().joints for e in split.train]
    held = [e.load_motion().joints for e in split.val]
    pieces = split.pieces()
    return train, held, {"folders": [str(f) for f in folders],
                         "train_pieces": sorted(pieces["train"]),
                         "eval_pieces": sorted(pieces["val"])}


def write_policy_files(agent, out: Path, manifest: dict, history) -> None:
    """The policy ``out``, its manifest (``.json`` beside it; ``manifest`` plus the learning
    curve's ``history`` rows) and its learning curve (``.png``), written into a staging folder
    and moved in together: all three land, or none of them. Prints what was written and the
    manifest's metrics."""
    import json

    from violinist.export import write_text_atomic
    from violinist.models.io import staging_folder
    from violinist.policies.train import save_learning_curve, save_policy

    manifest = {**manifest, "history": [{"step": r.step, "mean_return": r.mean_return,
                                         **r.info_means} for r in history]}
    with staging_folder(out.parent) as stage:
        staged = stage / out.name
        save_policy(agent, staged, manifest)
        write_text_atomic(staged.with_suffix(".json"), json.dumps(manifest, indent=2) + "\n")
        save_learning_curve(history, staged.with_suffix(".png"))
    print(f"wrote {out} ({out.with_suffix('.json').name}, {out.with_suffix('.png').name})")
    metrics = manifest["metrics"]
    for key in sorted(metrics):
        print(f"  {key}: {metrics[key]:.4g}")


def _performer_motion(root: Path, styles: int, seed: int, eval_pieces: list[str]):
    """(train, held-out, description): :func:`violinist.sim.performer.perform_in_styles` of every
    aligned recording under ``root``, split by piece."""
    from violinist.models.datasets import bach_clean_summary, bach_left_out, load_bach_violin
    from violinist.sim.performer import perform_in_styles

    recordings = load_bach_violin(root)
    print(f"{root}, {bach_clean_summary(recordings, bach_left_out(root))}")
    split = _split(perform_in_styles(recordings, styles, seed), seed, eval_pieces)
    pieces = split.pieces()
    return ([p.joints for p in split.train], [p.joints for p in split.val],
            {"performer": {"bach_violin": str(root), "styles_per_recording": styles,
                           "train_pieces": sorted(pieces["train"]),
                           "eval_pieces": sorted(pieces["val"])}})


def run(args: argparse.Namespace) -> int:
    import copy
    import shlex
    import sys
    import time
    from dataclasses import asdict, replace

    import torch

    from violinist.models.errors import DatasetError
    from violinist.policies.ddpg import DDPGConfig
    from violinist.policies.ik_baseline import IKRefiner
    from violinist.policies.rollout import refine_right_arm
    from violinist.policies.train import train_ddpg
    from violinist.sim.arm_env import BowingArmEnv
    from violinist.sim.arm_task import ArmEnvConfig, synthetic_targets

    torch.set_num_threads(1)
    if args.steps <= 0:
        raise DatasetError("--steps must be positive")
    train, held, data = [], [], {}
    if args.data:
        train, held, data = _dataset_motion(args.data, args.seed, args.eval_piece)
    if args.bach is not None:
        more_train, more_held, more = _performer_motion(args.bach, args.styles, args.seed,
                                                        args.eval_piece)
        train, held = train + more_train, held + more_held
        data.update(more)
    if args.synthetic > 0:
        synth = synthetic_targets(args.synthetic, SYNTHETIC_FRAMES, seed=args.seed)
        if held:
            train += synth
        else:
            n_held = max(1, args.synthetic // 4)
            train, held = synth[n_held:], synth[:n_held]
            if not train:
                raise DatasetError("--synthetic needs at least 2 sequences without --data")
        data["synthetic_sequences"] = args.synthetic
        data["synthetic_frames"] = SYNTHETIC_FRAMES
    if not train or not held:
        raise DatasetError("no motion to train on: give --data DIR (and/or --synthetic N)")

    env_config = ArmEnvConfig(action_mode=args.action_mode)
    if args.episode_frames is not None:
        env_config = replace(env_config, episode_frames=args.episode_frames)
    shortest = min(len(j) for j in held)
    eval_config = replace(env_config, episode_frames=min(env_config.episode_frames, shortest - 1))
    config = DDPGConfig(td3=args.td3, seed=args.seed, normalize_obs=True)

    started = time.perf_counter()

    best: dict = {}

    def keep_best_and_check_time(record, agent) -> bool:
        # DDPG's evaluation return can fall again late in training: keep the best actor.
        if not best or record.mean_return > best["record"].mean_return:
            best.update(record=record, state=copy.deepcopy(agent.state_dict()))
        return (args.max_minutes is not None
                and time.perf_counter() - started > 60.0 * args.max_minutes)

    agent, history = train_ddpg(
        lambda: BowingArmEnv(train, config=env_config),
        config, total_steps=args.steps,
        eval_env_fn=lambda: BowingArmEnv(held, config=eval_config),
        **({} if args.eval_every is None else {"eval_every": args.eval_every}),
        progress=not args.no_progress, callback=keep_best_and_check_time)
    train_s = time.perf_counter() - started
    agent.load_state_dict(best["state"])

    # Whole held-out sequences, through the same rollout the pipeline uses: DDPG vs IK.
    from violinist.policies.rollout import PolicyRefiner

    policy = PolicyRefiner(agent, env_config)
    metrics: dict[str, float] = {}
    for name, refiner, cfg in (("td3" if args.td3 else "ddpg", policy, env_config),
                               ("ik", IKRefiner(), ArmEnvConfig())):
        results = [refine_right_arm(j, refiner, config=cfg) for j in held]
        metrics[f"{name}_wrist_error_cm"] = float(sum(r.mean_wrist_error_cm for r in results)
                                                  / len(results))
        metrics[f"{name}_elbow_error_cm"] = float(sum(r.mean_elbow_error_cm for r in results)
                                                  / len(results))
    chosen = best["record"]
    metrics["selected_step"] = chosen.step
    metrics["eval_wrist_error_cm"] = chosen.info_means.get("wrist_error_cm", float("nan"))
    metrics["eval_elbow_error_cm"] = chosen.info_means.get("elbow_error_cm", float("nan"))
    metrics["train_seconds"] = train_s
    metrics["env_steps"] = history[-1].step
    metrics["env_steps_per_s"] = history[-1].step / train_s

    manifest = {
        "version": MANIFEST_VERSION,
        "data": data,
        "command": "violinist " + " ".join(shlex.quote(a) for a in sys.argv[1:]),
        "metrics": metrics,
        "seed": args.seed,
        "steps": history[-1].step,
        "algorithm": "td3" if args.td3 else "ddpg",
        "env_config": asdict(env_config),
    }
    write_policy_files(agent, args.out, manifest, history)
    return 0
