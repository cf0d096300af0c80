"""Command line: ``navkit list | run | compare | train | check``.

One error boundary for every sub-command (:func:`guarded`):

* errors a user can cause (an unknown id, bad YAML, an invalid option, an unwritable output
  path, a broken checkpoint) print one line, ``navkit: error: ...``, and exit with status 2;
* inputs and output paths are checked before the first episode runs, so a typo never costs a
  finished episode;
* an unexpected failure (a bug) prints one short line naming the exception and the log file
  that holds its traceback, and exits with status 1;
* output piped into a program that stops reading (``navkit list | head``) ends quietly.
"""

from __future__ import annotations

import argparse
import datetime
import os
import sys
import tempfile
import traceback
from collections.abc import Callable, Sequence
from pathlib import Path

from navkit.config import NavkitError

PLOT_SUFFIXES = (".png", ".pdf", ".svg", ".jpg", ".jpeg", ".webp", ".tif", ".tiff", ".eps", ".ps")
"""Image types ``--plot`` writes (matplotlib's Agg backend; pgf needs LaTeX and is left out)."""

GIF_SUFFIXES = (".gif",)
"""``--gif`` writes an animated GIF (matplotlib's Pillow writer)."""

EXIT_USAGE = 2
"""Exit status of an error the user can fix (bad input, unwritable output)."""

EXIT_INTERNAL = 1
"""Exit status of an unexpected failure; its traceback goes to a log file."""

EXIT_PIPE = 128 + 13
"""Exit status when the reader of our output went away (as a process killed by SIGPIPE)."""


def _int_at_least(low: int, what: str) -> Callable[[str], int]:
    def parse(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
        if v < low:
            raise argparse.ArgumentTypeError(f"must be >= {low}, got {v}")
        return v

    parse.__name__ = what
    parse.__doc__ = f"argparse type: an integer >= {low} ({what})."
    return parse


nonnegative_int = _int_at_least(0, "seeds")
"""argparse type: an integer >= 0 (seeds)."""

positive_int = _int_at_least(1, "step counts, episode counts, periods")
"""argparse type: an integer >= 1 (step counts, episode counts, periods)."""


def _cmd_list(args: argparse.Namespace) -> int:
    from navkit.registry import config_fields, follower_entries, planner_class, planner_entries
    from navkit.scenarios import FAMILIES, MAP_FAMILIES

    print("planners (use as ID or ID:key=value,...):")
    for e in planner_entries():
        print(f"  {e.id:<14} {e.summary()}")
        if args.options:
            try:
                for name, default, tp in config_fields(planner_class(e.id)):
                    print(f"      {name} = {default!r}  ({tp})")
            except ImportError as exc:
                print(f"      (not importable: {exc})")
    print("followers:")
    for e in follower_entries():
        print(f"  {e.id:<14} {e.summary()}")
    print("scenario families (or a path to a scenario YAML file):")
    for name, desc in {**FAMILIES, **MAP_FAMILIES}.items():
        print(f"  {name:<14} {desc}")
    if not args.options:
        print("(navkit list --options shows each planner's options and defaults)")
    return 0


def _cmd_run(args: argparse.Namespace) -> int:
    from navkit.io import check_output_file
    from navkit.metrics import episode_metrics
    from navkit.registry import follower_spec_for, make_follower, make_planner
    from navkit.scenarios import resolve_scenario
    from navkit.sim import run_episode

    # every input and output is checked before the episode runs
    plot = check_output_file(args.plot, "--plot", PLOT_SUFFIXES) if args.plot else None
    gif = check_output_file(args.gif, "--gif", GIF_SUFFIXES) if args.gif else None
    if args.bag:
        from navkit.ros.bag import check_bag

        bag = check_bag(args.bag)
    else:
        bag = None
    outputs = [p.resolve() for p in (plot, gif, bag) if p is not None]
    if len(set(outputs)) < len(outputs):
        raise NavkitError("--plot, --gif and --bag must name different files")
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
        route=args.route,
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
        + (f"  route {args.route}" if args.route else "")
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
    if plot is not None:
        from navkit.render import plot_episodes

        plot_episodes(scenario, episodes, plot)
        print(f"plot written to {plot}")
    if gif is not None:
        from navkit.render import animate_episodes

        animate_episodes(scenario, episodes, gif, every=args.gif_every)
        print(f"animation written to {gif}")
    if bag is not None:
        from navkit.ros.bag import record_episode

        record_episode(scenario, episodes, bag)
        print(f"bag written to {bag}")
    return 0


def _one_line(exc: BaseException) -> str:
    text = str(exc).strip()
    first = text.splitlines()[0] if text else ""
    return f"{type(exc).__name__}: {first}" if first else type(exc).__name__


def _cmd_check(args: argparse.Namespace) -> int:
    from navkit.check import check_follower, check_planner
    from navkit.registry import UnknownIdError, follower_ids, parse_spec, planner_ids

    if args.planner == "all":
        todo = [("planner", p) for p in planner_ids()] + [("follower", f) for f in follower_ids()]
    else:
        pid, _ = parse_spec(args.planner)
        if pid in planner_ids():
            todo = [("planner", args.planner)]
        elif pid in follower_ids():
            todo = [("follower", args.planner)]
        else:
            raise UnknownIdError(
                f"unknown planner or follower {pid!r}; planners are {planner_ids()}, "
                f"followers are {follower_ids()}"
            )
    failed = []
    for kind, spec in todo:
        try:
            (check_planner if kind == "planner" else check_follower)(spec)
        except Exception as exc:  # each failure is reported and counted, the rest still run
            failed.append(spec)
            reason = str(exc) if isinstance(exc, NavkitError) else _one_line(exc)
            print(f"{kind} {spec}: FAILED: {reason.strip().splitlines()[0]}")
        else:
            print(f"{kind} {spec}: ok")
    if len(todo) > 1:
        print(
            f"{len(todo) - len(failed)} of {len(todo)} passed"
            + (f"; failed: {', '.join(failed)}" if failed else "")
        )
    return 1 if failed else 0


SUBCOMMANDS: dict[str, tuple[str, str, str]] = {
    "compare": (
        "navkit.evaluation.compare_cli",
        "add_compare_parser",
        "compare planners on the same episodes; print the paper's table",
    ),
    "train": (
        "navkit.learned.train_cli",
        "add_train_parser",
        "train a policy (pathrl, sac, ppo, psd)",
    ),
    "ros": (
        "navkit.ros.cli",
        "add_ros_parser",
        "run a planner as a ROS 2 node (scan, odom, goal in; commands, path out)",
    ),
}
"""Sub-commands that live in other modules and packages of the distribution: name ->
(module, hook that adds the sub-command's parser, its one-line help). The core's own modules
never import these packages; this entry point reaches them only by the module names here,
imported when their sub-command runs (``navkit list`` imports neither pandas nor torch)."""


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """navkit's argument parser. ``command`` None: every sub-command's full parser (the
    documentation's command-line reference); a name: only that sub-command's module of
    :data:`SUBCOMMANDS` is imported, the others are listed with their one-line help."""
    import importlib
    import importlib.util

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
    p.add_argument("--seed", type=nonnegative_int, default=0, help="scene and planner seed (>= 0)")
    p.add_argument("--plot", help=f"write a picture of the episode ({', '.join(PLOT_SUFFIXES)})")
    p.add_argument("--gif", help="write an animated GIF of the episode (.gif)")
    p.add_argument(
        "--bag", help="write the episode as a ROS 2 bag (.mcap; needs the navkit[record] extra)"
    )
    p.add_argument(
        "--gif-every", type=positive_int, default=2, help="draw every N-th step in the GIF"
    )
    p.add_argument(
        "--continue-after-collision",
        action="store_true",
        help="count collisions and go on (as the long-route experiment)",
    )
    p.add_argument(
        "--route",
        choices=("auto", "none"),
        default=None,
        help="global route: auto (planners get sub-goals on it), none (the goal itself); "
        "default: the scenario's route setting",
    )
    p.set_defaults(func=_cmd_run)

    p = sub.add_parser(
        "check",
        help="run the contract checker on a planner or follower, or on 'all' of them",
    )
    p.add_argument("planner", help="planner or follower spec, or 'all'")
    p.set_defaults(func=_cmd_check)

    for name, (module, hook, help_) in SUBCOMMANDS.items():
        # Whether that part of the distribution is installed is asked of the module's package,
        # which imports only the package's parent (never pandas or torch).
        if importlib.util.find_spec(module.rpartition(".")[0]) is None:
            continue
        if command is None or command == name:
            # a module that exists but fails to import raises: never swallowed
            getattr(importlib.import_module(module), hook)(sub)
        else:
            sub.add_parser(name, help=help_)
    return parser


def invoked_command(argv: Sequence[str] | None) -> str | None:
    """The sub-command named on the command line (its first positional word), or None."""
    args = sys.argv[1:] if argv is None else list(argv)
    return next((a for a in args if not a.startswith("-")), None)


def log_dir() -> Path:
    """Folder of the tracebacks of unexpected failures: ``$NAVKIT_LOG_DIR``, else
    ``<system temp folder>/navkit-logs``."""
    return Path(os.environ.get("NAVKIT_LOG_DIR") or Path(tempfile.gettempdir()) / "navkit-logs")


def _write_log(prog: str, argv: Sequence[str] | None, exc: BaseException) -> Path | None:
    try:
        d = log_dir()
        d.mkdir(parents=True, exist_ok=True)
        stamp = datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
        fd, name = tempfile.mkstemp(prefix=f"{prog}-{stamp}-", suffix=".log", dir=d)
        with os.fdopen(fd, "w") as f:
            f.write(f"{prog} {' '.join(sys.argv[1:] if argv is None else argv)}\n\n")
            f.write("".join(traceback.format_exception(exc)))
        return Path(name)
    except OSError:
        return None


def _quiet_pipe() -> None:
    """The reader went away: send what is left of stdout nowhere, so the interpreter's final
    flush cannot raise again."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError):
        pass


def guarded(prog: str, func: Callable[[], int | None], argv: Sequence[str] | None = None) -> int:
    """Run ``func`` inside navkit's error boundary and return the exit status.

    :class:`~navkit.config.NavkitError` -> its message on one line, status 2; an ``OSError``
    (a full disk, a file removed while in use) -> its message on one line, status 2, with the
    traceback logged; a closed pipe -> quiet, status 141; ``KeyboardInterrupt`` -> 130; any
    other exception -> one line naming it and the log file with its traceback, status 1.
    Also used by ``python -m navkit.evaluation.reports`` and other entry points.
    """
    try:
        status = int(func() or 0)
        sys.stdout.flush()
        return status
    except BrokenPipeError:
        _quiet_pipe()
        return EXIT_PIPE
    except NavkitError as e:
        print(f"{prog}: error: {e}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print(f"{prog}: interrupted", file=sys.stderr)
        return 130
    except OSError as e:
        log = _write_log(prog, argv, e)
        where = f" (details in {log})" if log else ""
        print(f"{prog}: error: {_one_line(e)}{where}", file=sys.stderr)
        return EXIT_USAGE
    except Exception as e:
        log = _write_log(prog, argv, e)
        where = f"; the traceback is in {log}" if log else ""
        print(f"{prog}: internal error: {_one_line(e)}{where} (please report it)", file=sys.stderr)
        return EXIT_INTERNAL


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser(invoked_command(argv) or "")
    args = parser.parse_args(argv)
    return guarded("navkit", lambda: args.func(args), argv)


if __name__ == "__main__":
    sys.exit(main())
