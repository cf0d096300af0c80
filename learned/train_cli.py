"""``navkit train pathrl|sac|ppo|psd``: the command line of :mod:`navkit.learned.trainer`.

``--seeds 0,1,2`` trains one run per seed into ``<out>/seed<k>/``, one after another or as
Ray tasks (``--executor ray``; :mod:`navkit.learned.train_seeds`). torch and
stable-baselines3 are imported only when training starts; the output folder, the seed list
and the config are checked first (one line naming the problem, exit 2).
"""

from __future__ import annotations

import argparse
import shlex
from typing import Any

from navkit.learned.train_seeds import EXECUTORS

from navkit.cli import nonnegative_int, positive_int
from navkit.config import ConfigError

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
    p.add_argument(
        "--seeds",
        default=None,
        metavar="LIST",
        help="train one run per seed (e.g. 0,1,2) into <out>/seed<k>/; a rerun skips the "
        "finished seeds and resumes the others (not with --seed)",
    )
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
    p.add_argument(
        "--executor",
        default="local",
        choices=EXECUTORS,
        help="with --seeds: one seed after another here (local, default) or one Ray task per "
        "seed on a Ray cluster (ray; see docs/ray.md)",
    )
    p.add_argument(
        "--address",
        default=None,
        help="with --executor ray: 'auto' (default: RAY_ADDRESS or the cluster `ray start` "
        "runs on this machine), HOST:6379, or 'local' for a private one",
    )
    p.add_argument(
        "--num-cpus",
        type=positive_int,
        default=None,
        help="with --executor ray: CPUs each seed's task reserves (default: what the config's "
        "runs use: n_envs subprocess workers, torch_threads, update_threads)",
    )
    p.set_defaults(func=run_train)
    return p


def command_line(args: argparse.Namespace, seed: int | None = None, out: Any = None) -> str:
    """The ``navkit train`` command that ``args`` came from (recorded with the model); with
    ``seed`` and ``out``, the single-seed command that makes one seed folder of ``--seeds``."""
    words = ["navkit", "train", str(args.algo)]
    for flag, value in (
        ("--config", args.config),
        ("--seed", args.seed if seed is None else seed),
        ("--steps", args.steps),
        ("--init-from", args.init_from),
        ("--out", args.out if out is None else out),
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
    if args.seeds is not None:
        return run_seed_list(args, out)
    for flag, given in (
        ("--executor", args.executor != "local"),
        ("--address", args.address is not None),
        ("--num-cpus", args.num_cpus is not None),
    ):
        if given:
            raise ConfigError(f"{flag}: only used with --seeds")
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


def run_seed_list(args: argparse.Namespace, out: str) -> int:
    """``--seeds``: every seed's run (exit 1 if one failed)."""
    from navkit.learned.train_seeds import parse_seeds, run_seeds

    if args.seed is not None:
        raise ConfigError("--seed and --seeds: give one of them")
    seeds = parse_seeds(args.seeds)
    results = run_seeds(
        args.algo,
        args.config,
        out,
        seeds,
        lambda k, folder: command_line(args, seed=k, out=folder),
        steps=args.steps,
        init_from=args.init_from,
        resume=not args.no_resume,
        progress=not args.no_progress,
        executor=args.executor,
        address=args.address,
        num_cpus=args.num_cpus,
    )
    return 0 if all(r.status != "failed" for r in results) else 1
