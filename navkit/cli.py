"""Command line: ``navkit list | run | compare | train | check``.

Errors a user can cause (unknown id, bad YAML, invalid option) print one line,
``navkit: error: ...``, and exit with status 2; they never print a traceback.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from navkit.config import NavkitError


def _cmd_list(args: argparse.Namespace) -> int:
    from navkit.registry import follower_entries, planner_entries
    from navkit.scenarios import FAMILIES

    print("planners (use as ID or ID:key=value,...):")
    for e in planner_entries():
        print(f"  {e.id:<14} {e.description}")
        if args.options:
            from navkit.registry import config_fields, planner_class

            try:
                for name, default, tp in config_fields(planner_class(e.id)):
                    print(f"      {name} = {default!r}  ({tp})")
            except ImportError as exc:
                print(f"      (not importable: {exc})")
    print("followers:")
    for e in follower_entries():
        print(f"  {e.id:<14} {e.description}")
    print("scenario families (or a path to a scenario YAML file):")
    for name, desc in FAMILIES.items():
        print(f"  {name:<14} {desc}")
    if not args.options:
        print("(navkit list --options shows each planner's options and defaults)")
    return 0


def _cmd_run(args: argparse.Namespace) -> int:
    from navkit.metrics import episode_metrics
    from navkit.registry import follower_spec_for, make_follower, make_planner
    from navkit.scenarios import resolve_scenario
    from navkit.sim import run_episode

    scenario = resolve_scenario(args.scenario, args.seed)
    planner = make_planner(args.planner)
    fspec = follower_spec_for(planner, args.follower)
    follower = None if fspec == "none" else make_follower(fspec)
    if args.follower is not None and planner.kind == "command":
        print(
            f"note: {args.planner} outputs commands directly; --follower is ignored",
            file=sys.stderr,
        )
    episodes = run_episode(
        scenario,
        planner,
        follower,
        seed=args.seed,
        planner_id=args.planner,
        follower_id=None if follower is None else fspec,
        stop_on_collision=not args.continue_after_collision,
    )
    cols = [
        "outcome",
        "length",
        "time",
        "curvature",
        "delta_theta",
        "n_collisions",
        "min_clearance",
        "latency_mean",
        "latency_p95",
    ]
    print(
        f"scenario {scenario.name}  planner {args.planner}"
        + (f"  follower {fspec}" if follower else "")
        + f"  seed {args.seed}"
    )
    print("robot " + " ".join(f"{c:>13}" for c in cols))
    for ep in episodes:
        m = episode_metrics(ep)
        cells = []
        for c in cols:
            v = m[c]
            cells.append(f"{v:>13}" if isinstance(v, str | int) else f"{v:>13.4f}")
        print(f"{ep.robot_index:>5} " + " ".join(cells))
        if ep.error:
            print(f"      error: {ep.error.strip().splitlines()[-1]}")
    if args.plot:
        from navkit.render import plot_episodes

        plot_episodes(scenario, episodes, args.plot)
        print(f"plot written to {args.plot}")
    if args.gif:
        from navkit.render import animate_episodes

        animate_episodes(scenario, episodes, args.gif, every=args.gif_every)
        print(f"animation written to {args.gif}")
    return 0


def _cmd_check(args: argparse.Namespace) -> int:
    from navkit.check import check_planner
    from navkit.registry import planner_ids

    ids = planner_ids() if args.planner == "all" else [args.planner]
    for pid in ids:
        check_planner(pid)
        print(f"{pid}: ok")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="navkit", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("list", help="list planners, followers and scenario families")
    p.add_argument("--options", action="store_true", help="show planner options (imports)")
    p.set_defaults(func=_cmd_list)

    p = sub.add_parser("run", help="run one episode and print its metrics")
    p.add_argument("--planner", required=True, help="planner id, optionally ID:key=value,...")
    p.add_argument(
        "--follower",
        default=None,
        help="follower spec of path planners (default: the planner's own, else pure_pursuit)",
    )
    p.add_argument("--scenario", required=True, help="scenario family or YAML file")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--plot", help="write a PNG of the episode")
    p.add_argument("--gif", help="write an animated GIF of the episode")
    p.add_argument("--gif-every", type=int, default=2, help="draw every N-th step in the GIF")
    p.add_argument(
        "--continue-after-collision",
        action="store_true",
        help="count collisions and go on (as the long-route experiment)",
    )
    p.set_defaults(func=_cmd_run)

    p = sub.add_parser("check", help="run the planner contract checker")
    p.add_argument("planner", help="planner id or 'all'")
    p.set_defaults(func=_cmd_check)

    # Sub-commands that live in other packages of the distribution. A module that exists
    # but fails to import raises: import errors are never swallowed.
    import importlib
    import importlib.util

    for module, hook in (
        ("navkit.evaluation.compare_cli", "add_compare_parser"),
        ("navkit.train_cli", "add_train_parser"),
    ):
        if importlib.util.find_spec(module) is not None:
            getattr(importlib.import_module(module), hook)(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except NavkitError as e:
        print(f"navkit: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("navkit: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
