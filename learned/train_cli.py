"""``navkit train pathrl|sac|ppo|psd``: the command line of :mod:`navkit.learned.trainer`.

torch and stable-baselines3 are imported only when training starts; the output folder and
the config are checked first (one line naming the problem, exit 2).
"""

from __future__ import annotations

import argparse
import shlex
from typing import Any

from navkit.cli import nonnegative_int, positive_int

ALGOS = ("pathrl", "sac", "ppo", "psd")


def add_train_parser(subparsers: Any) -> argparse.ArgumentParser:
    p: argparse.ArgumentParser = subparsers.add_parser(
        "train", help="train a policy (pathrl, sac, ppo, psd)"
    )
    p.add_argument("algo", choices=ALGOS)
    p.add_argument(
        "--config",
        default=None,
        help="YAML file or bundled config name (learned/configs/<algo>/<name>.yaml; "
        "default: default)",
    )
    p.add_argument("--seed", type=nonnegative_int, default=None, help="override run.seed")
    p.add_argument("--out", default=None, help="output folder (default runs/<algo>)")
    p.add_argument("--steps", type=positive_int, default=None, help="override run.total_env_steps")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument(
        "--no-resume",
        action="store_true",
        help="start from scratch even if --out holds a checkpoint",
    )
    p.add_argument(
        "--init-from",
        default=None,
        metavar="MODEL",
        help="start from this model's weights instead of the config's chain: a shipped name "
        "(e.g. ppo/default), a model folder, its model.zip or a run folder; psd can start "
        "from ppo (the pedestrian-map inputs enter with zero weights)",
    )
    p.set_defaults(func=run_train)
    return p


def command_line(args: argparse.Namespace) -> str:
    """The ``navkit train`` command that ``args`` came from (recorded with the model)."""
    words = ["navkit", "train", str(args.algo)]
    for flag, value in (
        ("--config", args.config),
        ("--seed", args.seed),
        ("--steps", args.steps),
        ("--init-from", args.init_from),
        ("--out", args.out),
    ):
        if value is not None:
            words += [flag, str(value)]
    if args.no_resume:
        words.append("--no-resume")
    return shlex.join(words)


def run_train(args: argparse.Namespace) -> int:
    from navkit.io import check_output_dir

    out = args.out or f"runs/{args.algo}"
    check_output_dir(out, "--out", create=False)
    from navkit.learned.trainer import load_plan, train

    load_plan(args.config, args.algo)  # a bad config is refused before anything is written
    final = train(
        args.algo,
        args.config,
        out,
        seed=args.seed,
        steps=args.steps,
        init_from=args.init_from,
        resume=not args.no_resume,
        progress=not args.no_progress,
        command=command_line(args),
    )
    print(f"trained {args.algo} -> {final}")
    return 0
