"""Model cards of the shipped checkpoints, and the held-out evaluation of a PathRL checkpoint.

A card has the usual sections (model details, intended use, training procedure with the exact
command, evaluation on the test seeds with intervals, limitations and known failure modes)
and is rendered from two files beside the checkpoint:

* its **metadata**, which the planner itself reads (PathRL: ``<name>.json``, the env config,
  observation/action layout and training command; velocity policies: ``env_config.json``,
  the env config, layout and the run's own record of seed, env steps, gradient steps and wall
  time), and
* its **card record** (PathRL: ``<name>.card.json``; velocity policies: ``card.json``): what
  the run recorded that the planner does not need (training state when shipped, promotions,
  periodic evaluations, the resolved training config) and the held-out evaluations, plus the
  card's prose (summary, how the checkpoint was chosen, limitations).

The card record is separate so that re-rendering a card never changes the files the
checkpoint's hash covers (``checkpoint_hash``: weights and metadata), which key every stored
evaluation episode.

::

    python -m navkit.learned.model_card --render all        # every shipped card
    python -m navkit.learned.model_card --render pathrl_default
    python -m navkit.learned.model_card CHECKPOINT --families static16 static24 dyn4x4 \\
        --episodes 200 [--first-seed 200] [--out results.json]
    python -m navkit.learned.model_card CHECKPOINT --results results.json --ship NAME \\
        --run-dir RUN --command "navkit train pathrl ..."

The evaluation runs the ``pathrl`` planner with its own follower through
:func:`navkit.sim.run_episode` on scenario seeds ``first_seed .. first_seed + episodes - 1``
of each family (training uses seeds >= 10 000, periodic evaluation during training 5 000 -
5 999, so the test seeds 0-199 are held out) and reports the paper's metrics from
:func:`navkit.metrics.episode_metrics`.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
from typing import Any

#: The paper's SUCC (Table I) on static16 and 4 obstacles + 4 pedestrians, per planner id.
PAPER_SUCC = {
    "pathrl": {"static16": 0.985, "dyn4x4": 0.889},
    "ppo": {"static16": 0.979, "dyn4x4": 0.850},
    "sac": {"static16": 0.972, "dyn4x4": 0.889},
    "psd": {"static16": 0.975, "dyn4x4": 0.911},
}

Z95 = 1.959963984540054
"""Two-sided 95 % standard normal quantile (Wilson intervals)."""


def wilson(p: float, n: float) -> tuple[float, float]:
    """Wilson score 95 % interval of a success rate ``p`` over ``n`` trials."""
    if n <= 0 or not math.isfinite(p):
        return (math.nan, math.nan)
    z2 = Z95 * Z95
    centre = (p + z2 / (2 * n)) / (1 + z2 / n)
    half = Z95 * math.sqrt(p * (1 - p) / n + z2 / (4 * n * n)) / (1 + z2 / n)
    return (max(0.0, centre - half), min(1.0, centre + half))


# -- evaluation ----------------------------------------------------------------------------


def evaluate(
    checkpoint: str,
    families: list[str],
    episodes: int,
    first_seed: int = 0,
    speed: float = 0.0,
    options: dict[str, str] | None = None,
) -> dict[str, dict[str, float]]:
    """Per family: SUCC, CUR, LEN, TIME, delta_theta, collision, timeout, latency (the card's
    keys; CUR and delta_theta average over all episodes, ``CUR_succ`` and
    ``delta_theta_succ`` over successful ones, see :func:`navkit.heldout.summarise`).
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
    """Markdown table of :func:`evaluate`'s results (PathRL keys) or of
    :func:`navkit.learned.velocity_planners` results (velocity keys): SUCC with its Wilson
    95 % interval, the outcome rates, and the path metrics over successful and over all
    episodes."""
    head = (
        "| family | episodes | SUCC | SUCC 95 % interval | collision | timeout "
        "| CUR [1/m], successful | delta-theta [rad], successful | LEN [m] | TIME [s] "
        "| CUR [1/m], all | delta-theta [rad], all |\n"
        "|---|---|---|---|---|---|---|---|---|---|---|---|\n"
    )
    latency = any("latency_ms" in r for r in results.values())
    if latency:
        head = head.replace(" |\n|---", " | latency [ms] |\n|---|---", 1)
    rows = []
    for fam, r in results.items():
        n = float(r.get("episodes", 0))
        succ = float(r["SUCC"])
        lo, hi = wilson(succ, n)
        rows.append(
            f"| {fam} | {n:.0f} | {_fmt(succ)} | [{_fmt(lo)}, {_fmt(hi)}] | "
            f"{_fmt(_pick(r, 'collision', 'COLL'))} | {_fmt(_pick(r, 'timeout', 'TIMEOUT'))} | "
            f"{_fmt(_succ_metric(r, 'CUR'))} | {_fmt(_succ_metric(r, 'DTHETA'), 4)} | "
            f"{_fmt(r.get('LEN'), 2)} | {_fmt(r.get('TIME'), 2)} | "
            f"{_fmt(_all_metric(r, 'CUR'))} | {_fmt(_all_metric(r, 'DTHETA'), 4)} |"
            + (f" {_fmt(r.get('latency_ms'), 2)} |" if latency else "")
        )
    return head + "\n".join(rows) + "\n"


def _pick(r: dict[str, Any], *keys: str) -> Any:
    for k in keys:
        if k in r:
            return r[k]
    return None


def _succ_metric(r: dict[str, Any], what: str) -> Any:
    """CUR / delta-theta over successful episodes: PathRL keys ``CUR_succ`` /
    ``delta_theta_succ``, velocity keys ``CUR`` / ``DTHETA``."""
    if "SUCC" in r and "COLL" in r:  # velocity results
        return r.get("CUR" if what == "CUR" else "DTHETA")
    return r.get("CUR_succ" if what == "CUR" else "delta_theta_succ")


def _all_metric(r: dict[str, Any], what: str) -> Any:
    if "SUCC" in r and "COLL" in r:
        return r.get("CUR_all" if what == "CUR" else "DTHETA_all")
    return r.get("CUR" if what == "CUR" else "delta_theta")


def _fmt(x: Any, nd: int = 3) -> str:
    if x is None:
        return "n/a"
    if isinstance(x, int | float):
        v = float(x)
        return "n/a" if not math.isfinite(v) else f"{v:.{nd}f}"
    return str(x)


# -- rendering -----------------------------------------------------------------------------


def _layout_line(layout: dict[str, Any]) -> str:
    """Observation and action shapes from either metadata layout (PathRL's
    ``{"observation": {...}, "action": [...]}`` or the velocity policies' flat one)."""
    obs = layout.get("observation")
    if obs is None:
        obs = {k: v for k, v in layout.items() if k in ("costmap", "goal", "pedestrian_map")}
        obs = {k: v for k, v in obs.items() if isinstance(v, list)}
    parts = [f"`{k}` {tuple(v)}" for k, v in obs.items()]
    return f"observation {', '.join(parts) or 'n/a'}; action {tuple(layout.get('action', ()))}"


def _periodic_table(evals: list[dict[str, Any]]) -> list[str]:
    """Periodic held-out evaluations during training, one row per evaluation and the
    success / collision (/ time-out, where recorded) of each family in columns."""
    fams = list(dict.fromkeys(f for e in evals for f in e.get("results", {})))
    if not fams:
        return []
    stages = any(e.get("stage", "-") != "-" for e in evals)
    timeouts = any("timeout" in r for e in evals for r in e.get("results", {}).values())
    what = "success / collision" + (" / time-out" if timeouts else "")
    head = "| env steps | " + ("stage | " if stages else "")
    head += " | ".join(f"{f} {what}" for f in fams) + " |"
    lines = [head, "|---|" + ("---|" if stages else "") + "|".join("---" for _ in fams) + "|"]
    for e in evals:
        cells = []
        for f in fams:
            r = e.get("results", {}).get(f)
            if r is None:
                cells.append("-")
                continue
            vals = [r.get("success"), r.get("collision")] + ([r.get("timeout")] if timeouts else [])
            cells.append(" / ".join(_fmt(v, 2) for v in vals))
        row = f"| {int(e['env_steps']):,} | " + (f"{e.get('stage', '-')} | " if stages else "")
        lines.append(row + " | ".join(cells) + " |")
    return lines


def _evaluation_section(card: dict[str, Any], planner: str) -> list[str]:
    out: list[str] = []
    for block in card.get("evaluations", []):
        out += [f"### {block['title']}", ""]
        if block.get("command"):
            out += ["```bash", block["command"], "```", ""]
        if block.get("description"):
            out += [block["description"], ""]
        out += [table(block["results"]).rstrip("\n"), ""]
    main = next(iter(card.get("evaluations", [])), None)
    paper = PAPER_SUCC.get(planner, {})
    if main is not None and paper:
        at = card.get("paper_note", "")
        out += [f"Paper (Table I) vs this model, SUCC{at}:", ""]
        for fam, p in paper.items():
            ours = main["results"].get(fam, {}).get("SUCC")
            out.append(f"- {fam}: paper {p:.3f}, ours {_fmt(ours)}")
        out.append("")
    if card.get("evaluation_notes"):
        out += [card["evaluation_notes"].strip(), ""]
    return out


def render(meta: dict[str, Any], card: dict[str, Any]) -> str:
    """The card (Markdown) from a checkpoint's metadata and its card record."""
    planner = card["planner"]
    spec = card.get("spec", planner)
    lines = [f"# {card['title']}", ""]
    if card.get("summary"):
        lines += [card["summary"].strip(), ""]
    lines += ["## Model details", ""]
    lines += [f"- Planner spec: `{spec}` (`navkit run --planner {spec} ...`)."]
    lines += [f"- {d}" for d in card.get("details", [])]
    if meta.get("layout"):
        lines.append(f"- Inputs and outputs: {_layout_line(meta['layout'])}.")
    if card.get("files"):
        lines.append(f"- Files: {card['files']}")
    lines += ["", "## Intended use", "", card.get("intended_use", INTENDED_USE).strip(), ""]
    lines += ["## Training procedure", ""]
    tr = card.get("training", {})
    if tr.get("command"):
        lines += ["```bash", tr["command"], "```", ""]
    lines += [f"- {b}" for b in tr.get("facts", [])]
    promos = tr.get("promotions")
    if promos is not None:
        if promos:
            lines.append("- Curriculum promotions:")
            lines += [f"  - {p}" for p in promos]
        else:
            lines.append("- Curriculum: no promotion (the run stayed in its first stage).")
    if tr.get("selection"):
        lines += ["", "**How this checkpoint was chosen.** " + tr["selection"].strip()]
    if tr.get("notes"):
        lines += ["", tr["notes"].strip()]
    evals = tr.get("periodic_evaluations", [])
    if evals:
        lines += [
            "",
            f"Periodic held-out evaluation during training ({tr.get('periodic_note', '')}"
            "deterministic actions):",
            "",
            *_periodic_table(evals),
        ]
    lines += ["", "## Evaluation", ""]
    lines += _evaluation_section(card, planner)
    lines += ["## Limitations and known failure modes", ""]
    lims = card.get("limitations", [])
    lines += [f"- {x}" for x in lims] if lims else ["- None recorded beyond the numbers above."]
    lines.append("")
    cfg = tr.get("config_yaml")
    if cfg:
        lines += ["## Training configuration (resolved)", "", "```yaml", cfg.rstrip(), "```", ""]
    return "\n".join(lines)


INTENDED_USE = (
    "Research and comparison in navkit's simulator: the scenario families and scene files of "
    "`navkit.scenarios`, the robot of `navkit.robot` (0.3 m x 0.2 m footprint, 0.2 m "
    "wheelbase) and the sensors of `navkit.sensing` (180° laser, 84 x 84 costmap). It was "
    "trained and evaluated only there, on one training seed; it is not validated for a real "
    "robot, other sensors, other robot geometry or speeds far from its training speed."
)


# -- PathRL cards --------------------------------------------------------------------------


def card_record_path(checkpoint: Path) -> Path:
    """The card record beside a PathRL checkpoint ``<name>.zip``: ``<name>.card.json``."""
    return checkpoint.with_suffix(".card.json")


def render_pathrl(name: str, checkpoint_dir: Path | None = None) -> Path:
    """Render ``<name>.md`` from ``<name>.json`` and ``<name>.card.json``."""
    from navkit.learned.pathrl_planner import CHECKPOINT_DIR

    d = checkpoint_dir or CHECKPOINT_DIR
    meta = json.loads((d / f"{name}.json").read_text())
    card = json.loads(card_record_path(d / f"{name}.zip").read_text())
    out = d / f"{name}.md"
    out.write_text(render(meta, card))
    return out


def render_all() -> list[Path]:
    """Re-render every shipped card (PathRL and velocity) from its records."""
    from navkit.learned.pathrl_planner import CHECKPOINT_DIR
    from navkit.learned.velocity_card import render_folder

    done = [render_pathrl(p.name[: -len(".card.json")]) for p in CHECKPOINT_DIR.glob("*.card.json")]
    done += [render_folder(p.parent) for p in sorted(CHECKPOINT_DIR.glob("*/card.json"))]
    return sorted(done)


def pathrl_details(env: dict[str, Any], follower: str | None = None) -> list[str]:
    """Model-details lines of a PathRL checkpoint from its env config."""
    return [
        "Algorithm: SAC (shared lean encoder, `navkit.learned.sac`) whose action is three "
        "lateral offsets of a cubic Bézier path's control points (`navkit.learned.bezier`); "
        "each path goes to a follower.",
        f"Action map `{env.get('action_map')}`; frames `{env.get('frames')}`; path speed "
        f"{env.get('speed')} m/s; path extension `{env.get('path_extension', 'straight')}`; "
        f"steering observed: {env.get('observe_steering', False)}.",
        f"Follower: `{follower or env.get('follower')}` (the planner's own; "
        "`--follower` overrides it).",
    ]


def ship(
    run_dir: str | Path,
    model: str | Path,
    name: str,
    command: str,
    results: dict[str, dict[str, float]],
    notes: str = "",
) -> Path:
    """Copy ``model`` into ``learned/checkpoints/<name>.zip`` with its metadata JSON, its card
    record ``<name>.card.json`` built from the run folder (config, state, curriculum, periodic
    evaluations) and ``results``, and the card ``<name>.md`` rendered from both."""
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
    meta_p = write_metadata(
        dst,
        env_cfg,
        {"training": {"command": command, "seed": cfg.get("seed"), "checkpoint_eval": best}},
    )
    facts = [
        f"Seed: {cfg.get('seed')}.",
        f"Run length when shipped: {state.get('num_timesteps', '?')} env steps (options), "
        f"{state.get('n_updates', '?')} gradient steps, "
        f"{state.get('wall_time', float('nan')):.0f} s wall time.",
    ]
    if best:
        facts.append(
            f"The run's best model by its periodic held-out evaluation: "
            f"{best.get('env_steps', '?')} env steps, {best.get('wall_time', float('nan')):.0f} s "
            f"of training, stage {best.get('stage', '?')}."
        )
    elif snapshot:
        facts.append(
            "This is a snapshot of the run's checkpoint taken during training; the run went on "
            f"to {run_state.get('num_timesteps', '?')} env steps, "
            f"{run_state.get('wall_time', float('nan')):.0f} s."
        )
    else:
        facts.append("This is the run's checkpoint when it was stopped.")
    card = {
        "title": f"PathRL policy `{name}`",
        "planner": "pathrl",
        "spec": "pathrl" if name == "pathrl_default" else f"pathrl:checkpoint={name[7:]}",
        "summary": notes,
        "details": pathrl_details(json.loads(meta_p.read_text())["env"]),
        "training": {
            "command": command,
            "facts": facts,
            "promotions": [
                f"{p.get('from', '?')} -> {p.get('to', '?')} at {p.get('env_steps', '?')} env steps"
                for p in state.get("promotions", [])
            ],
            "periodic_evaluations": state.get("evals", []),
            "periodic_note": "seeds 5000+, 20 episodes per family, ",
            "config_yaml": yaml.safe_dump(cfg, sort_keys=False),
        },
        "evaluations": [
            {
                "title": "Test seeds 0..N-1",
                "command": f"python -m navkit.learned.model_card {dst.name}",
                "results": results,
            }
        ],
    }
    card_record_path(dst).write_text(json.dumps(card, indent=1) + "\n")
    render_pathrl(name, CHECKPOINT_DIR)
    return dst


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m navkit.learned.model_card", description=__doc__.splitlines()[0]
    )
    p.add_argument("checkpoint", nargs="?")
    p.add_argument("--render", metavar="NAME", help="re-render a shipped card, or 'all'")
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
    p.add_argument("--notes", default=None, help="Markdown file: the card's summary")
    a = p.parse_args(argv)
    if a.render:
        from navkit.learned.pathrl_planner import CHECKPOINT_DIR

        if a.render != "all" and not card_record_path(CHECKPOINT_DIR / f"{a.render}.zip").is_file():
            names = sorted(q.name[: -len(".card.json")] for q in CHECKPOINT_DIR.glob("*.card.json"))
            p.error(f"--render: no card record for {a.render!r}; known: {names} or 'all'")
        done = render_all() if a.render == "all" else [render_pathrl(a.render)]
        for path in done:
            print(f"rendered {path.parent.name}/{path.name}")
        return 0
    if not a.checkpoint:
        p.error("give a CHECKPOINT (or --render NAME)")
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
