"""``navkit train pathrl|ppo|sac|psd``: the training entry point.

PathRL (SAC over Bézier paths) trains with :func:`navkit.learned.train.train`; the velocity
baselines with :func:`navkit.learned.velocity_train.train`. Both resume from the checkpoint
in ``--out`` when one exists, write TensorBoard logs there and evaluate on held-out seeds.
torch and stable-baselines3 are imported only when training actually starts.
"""

from __future__ import annotations

import argparse
from typing import Any

from navkit.cli import nonnegative_int, positive_int

ALGOS = ("pathrl", "ppo", "sac", "psd")


def add_train_parser(subparsers: Any) -> argparse.ArgumentParser:
    p: argparse.ArgumentParser = subparsers.add_parser(
        "train", help="train a policy (pathrl, ppo, sac, psd)"
    )
    p.add_argument("algo", choices=ALGOS)
    p.add_argument(
        "--config",
        default=None,
        help="YAML file or bundled config name (e.g. quick, sensor_frames, no_straight, speed_0.2)",
    )
    p.add_argument("--seed", type=nonnegative_int, default=0, help="training seed (>= 0)")
    p.add_argument("--out", default=None, help="output folder (default runs/<algo>)")
    p.add_argument(
        "--steps", type=positive_int, default=None, help="override the total env steps (>= 1)"
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument(
        "--no-resume",
        action="store_true",
        help="start from scratch even if --out holds a checkpoint",
    )
    p.add_argument(
        "--init-from",
        default=None,
        metavar="RUN_DIR",
        help="pathrl: fine-tune from another PathRL run's checkpoint, or from a model .zip or "
        "shipped name (weights only: a fresh replay buffer and curriculum); ppo/psd: start from a "
        "PPO/PSD checkpoint folder's policy (PPO -> PSD adds the pedestrian-map inputs with zero "
        "weights); only when --out has no checkpoint yet",
    )
    p.set_defaults(func=run_train)
    return p


def run_train(args: argparse.Namespace) -> int:
    from navkit.io import check_output_dir

    # the output folder is checked before torch is imported or a config is read; the
    # trainer makes it once every other input has been accepted
    args.out = str(check_output_dir(args.out or f"runs/{args.algo}", "--out", create=False))
    if args.algo != "pathrl":
        from navkit.learned.velocity_train import run_velocity_train

        # --init-from for sac is refused by velocity_train.check_init_source, before --out
        # is touched
        return run_velocity_train(args)
    import dataclasses

    from navkit.learned.train import load_config, train

    cfg = load_config(args.config)
    if args.steps is not None:
        cfg = dataclasses.replace(cfg, run=dataclasses.replace(cfg.run, total_env_steps=args.steps))
    if args.no_progress:
        cfg = dataclasses.replace(cfg, run=dataclasses.replace(cfg.run, progress_bar=False))
    path = train(
        cfg,
        seed=args.seed,
        out_dir=args.out,
        resume=not args.no_resume,
        init_from=args.init_from,
    )
    print(f"trained pathrl -> {path}")
    return 0
