"""Held-out evaluation of a PathRL checkpoint and its model card.

``python -m navkit.learned.model_card CHECKPOINT --families static16 static24 dyn4x4
--episodes 200 [--out results.json]`` runs the ``pathrl`` planner with pure pursuit through
:func:`navkit.sim.run_episode` on scenario seeds ``0 .. episodes-1`` of each family (training
only ever uses seeds >= 10 000, periodic evaluation during training 5 000-5 999, so these are
held out) and reports the paper's metrics from :func:`navkit.metrics.episode_metrics`:
SUCC (success rate), CUR [1/m] and delta-theta [rad] (means over all robots' episodes),
LEN [m] and TIME [s] (means over successful episodes), plus the collision and time-out
rates and the planning latency.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def evaluate(
    checkpoint: str,
    families: list[str],
    episodes: int,
    first_seed: int = 0,
    speed: float = 0.0,
    options: dict[str, str] | None = None,
) -> dict[str, dict[str, float]]:
    """Per family: SUCC, CUR, LEN, TIME, delta_theta, collision, timeout, latency (the card's
    keys; CUR and delta_theta average over all episodes, see :func:`navkit.heldout.summarise`).
    ``options``: further ``pathrl`` planner options (e.g. ``{"shield": "true"}``)."""
    from navkit.learned.pathrl_planner import PathRLPlanner

    from navkit import heldout

    planner = PathRLPlanner(checkpoint=checkpoint, speed=speed, **(options or {}))
    res = heldout.evaluate(planner, families, episodes, first_seed, planner_id="pathrl")
    return {
        fam: {
            "episodes": r["episodes"],
            "SUCC": r["SUCC"],
            "CUR": r["CUR_all"],
            "LEN": r["LEN"],
            "TIME": r["TIME"],
            "delta_theta": r["DTHETA_all"],
            "CUR_succ": r["CUR"],
            "delta_theta_succ": r["DTHETA"],
            "collision": r["COLL"],
            "timeout": r["TIMEOUT"],
            "latency_mean_ms": r["latency_ms"],
            "wall_s": r["wall_s"],
        }
        for fam, r in res.items()
    }


def table(results: dict[str, dict[str, float]]) -> str:
    """Markdown table of :func:`evaluate`'s results (CUR and delta-theta over all episodes,
    and over successful ones as the reports and the paper's tables average them)."""
    head = (
        "| family | episodes | SUCC | CUR [1/m] | LEN [m] | TIME [s] | delta-theta [rad] "
        "| collision | timeout | CUR, successful | delta-theta, successful |\n"
        "|---|---|---|---|---|---|---|---|---|---|---|\n"
    )

    def opt(r: dict[str, float], key: str, fmt: str) -> str:
        return format(r[key], fmt) if key in r else "n/a"

    rows = [
        f"| {f} | {r['episodes']:.0f} | {r['SUCC']:.3f} | {r['CUR']:.3f} | {r['LEN']:.2f} | "
        f"{r['TIME']:.2f} | {r['delta_theta']:.4f} | {r['collision']:.3f} | {r['timeout']:.3f} | "
        f"{opt(r, 'CUR_succ', '.3f')} | {opt(r, 'delta_theta_succ', '.4f')} |"
        for f, r in results.items()
    ]
    return head + "\n".join(rows) + "\n"


def ship(
    run_dir: str | Path,
    model: str | Path,
    name: str,
    command: str,
    results: dict[str, dict[str, float]],
    notes: str = "",
) -> Path:
    """Copy ``model`` into ``learned/checkpoints/<name>.zip`` with its metadata JSON and a
    model card ``<name>.md`` built from the run folder (config, state, curriculum, evals)."""
    import shutil

    import yaml
    from navkit.learned.pathrl_env import PathRLEnvConfig
    from navkit.learned.pathrl_planner import CHECKPOINT_DIR, write_metadata

    from navkit.config import from_mapping

    run = Path(run_dir)
    cfg = yaml.safe_load((run / "config.yaml").read_text())
    run_state_p = run / "checkpoint" / "state.json"
    run_state = json.loads(run_state_p.read_text()) if run_state_p.exists() else {}
    snap_p = Path(model).parent / "state.json"  # a snapshot carries its own training state
    snap_state = json.loads(snap_p.read_text()) if snap_p.exists() else {}
    snapshot = bool(snap_state) and snap_state.get("num_timesteps") != run_state.get(
        "num_timesteps"
    )
    state = snap_state if snapshot else run_state
    best_p = Path(model).parent / "eval.json"
    best = json.loads(best_p.read_text()) if best_p.exists() else {}
    dst = CHECKPOINT_DIR / f"{name}.zip"
    CHECKPOINT_DIR.mkdir(exist_ok=True)
    shutil.copyfile(model, dst)
    env_cfg = from_mapping(PathRLEnvConfig, cfg["env"], "env")
    write_metadata(
        dst,
        env_cfg,
        {"training": {"command": command, "seed": cfg.get("seed"), "checkpoint_eval": best}},
    )
    promotions = state.get("promotions", [])
    evals = state.get("evals", [])
    lines = [
        f"# Model card: {name}",
        "",
        "PathRL policy (SAC over cubic Bézier paths, :mod:`navkit.learned`), trained on this "
        "machine (2 shared CPU cores) by the project's own training command.",
        "",
        "## Training",
        "",
        f"- Command: `{command}`",
        f"- Seed: {cfg.get('seed')}",
        (
            f"- Shipped model: `{Path(model)}` (selected by the periodic held-out evaluation: "
            f"{best.get('env_steps', '?')} env steps, {best.get('wall_time', float('nan')):.0f}"
            f" s of training, stage {best.get('stage', '?')}, result {best.get('results', {})})"
            if best
            else (
                f"- Shipped model: `{Path(model)}`, a snapshot of the run's checkpoint taken "
                f"during training (its `state.json` beside it); the run went on to "
                f"{run_state.get('num_timesteps', '?')} env steps, "
                f"{run_state.get('wall_time', float('nan')):.0f} s"
                if snapshot
                else f"- Shipped model: `{Path(model)}` (the run's checkpoint when it was stopped)"
            )
        ),
        f"- Run length when shipped: {state.get('num_timesteps', '?')} env steps (options), "
        f"{state.get('n_updates', '?')} gradient steps, "
        f"{state.get('wall_time', float('nan')):.0f} s wall time",
        f"- Config (resolved): see `{name}.json` (env) and below.",
        "",
        "## Curriculum log",
        "",
        "```",
        json.dumps(promotions, indent=1) if promotions else "no promotion (stayed in stage 1)",
        "```",
        "",
        "## Periodic held-out evaluation during training (seeds 5000+, 20 episodes)",
        "",
        "| env steps | wall [s] | stage | results |",
        "|---|---|---|---|",
        *[
            f"| {e['env_steps']} | {e['wall_time']:.0f} | {e['stage']} | {e['results']} |"
            for e in evals
        ],
        "",
        "## Evaluation (held-out seeds 0..N-1, pathrl planner + its follower "
        f"`{env_cfg.follower}`, navkit.sim.run_episode, navkit.metrics)",
        "",
        table(results),
        "",
        notes,
        "",
        "## Resolved training config",
        "",
        "```yaml",
        yaml.safe_dump(cfg, sort_keys=False).strip(),
        "```",
        "",
    ]
    card = CHECKPOINT_DIR / f"{name}.md"
    card.write_text("\n".join(lines))
    return dst


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("checkpoint")
    p.add_argument("--families", nargs="+", default=["static16"])
    p.add_argument("--episodes", type=int, default=200)
    p.add_argument("--first-seed", type=int, default=0)
    p.add_argument("--speed", type=float, default=0.0)
    p.add_argument(
        "--options",
        default="",
        help="further pathrl planner options, as in a planner spec: shield=true,shield_margin=0.1",
    )
    p.add_argument("--out", default=None)
    p.add_argument(
        "--results",
        default=None,
        help="reuse evaluation results (JSON written by --out, merged in order) instead of "
        "evaluating again; several files separated by commas",
    )
    p.add_argument("--ship", metavar="NAME", default=None, help="install as NAME with a card")
    p.add_argument("--run-dir", default=None, help="the training run folder (with --ship)")
    p.add_argument("--command", default="", help="the training command (with --ship)")
    p.add_argument("--notes", default=None, help="Markdown file appended to the card")
    a = p.parse_args(argv)
    if a.ship and not a.run_dir:
        p.error("--ship needs --run-dir (the training run folder)")
    if a.results:
        res: dict[str, dict[str, float]] = {}
        for f in a.results.split(","):
            if not Path(f).is_file():
                p.error(f"--results: no file {f}")
            res.update(json.loads(Path(f).read_text()))
    else:
        from navkit.registry import parse_spec

        _, options = parse_spec(f"pathrl:{a.options}" if a.options else "pathrl")
        res = evaluate(a.checkpoint, a.families, a.episodes, a.first_seed, a.speed, options)
    print(table(res))
    if a.out:
        Path(a.out).write_text(json.dumps(res, indent=1))
    if a.ship:
        notes = Path(a.notes).read_text() if a.notes else ""
        dst = ship(a.run_dir, a.checkpoint, a.ship, a.command, res, notes)
        print(f"shipped {dst}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
