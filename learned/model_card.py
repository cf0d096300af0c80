"""Model cards of the learned models (PathRL, PPO, SAC, PSD): one renderer, one evaluation.

A card has the usual sections (model details, intended use, training procedure with the
command that makes the model, evaluation on the test seeds with intervals, limitations and
known failure modes) and is rendered from two files of the model folder
(:mod:`navkit.learned.model_store`):

* ``metadata.json``, which the planner itself reads (algorithm, env config, layout) and which
  records how the weights were made (command, config hash, seed, env steps, wall time, git
  commit), and
* ``card.json``, the card record: the command that makes the model from scratch, what the run
  recorded that the planner does not need (curriculum promotions, periodic evaluations, the
  resolved training config), the held-out evaluations and the card's prose.

The card record is separate so that re-rendering a card never changes the files the model's
hash covers (weights and metadata), which key every stored evaluation episode.

The held-out evaluation (:func:`navkit.learned.heldout.evaluate`) runs through the
evaluation harness on the test seeds of the seed plan and aggregates as the report's tables
do: SUCC with its Wilson interval, CUR, LEN, TIME and delta-theta over successful episodes.

::

    python -m navkit.learned.model_card render all            # every shipped card
    python -m navkit.learned.model_card render pathrl/default
    python -m navkit.learned.model_card evaluate pathrl/sensor-frames \\
        --families static16 static24 dyn4x4 --episodes 200 [--workers 2] [--out results.json]
    python -m navkit.learned.model_card ship RUN/final --name pathrl/my-model \\
        --results results.json --command "navkit train pathrl --config my-model" [--notes N.md]
"""

from __future__ import annotations

import argparse
import json
import math
import shutil
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from navkit.learned.model_store import (
    ALGORITHMS,
    CARD_FILE,
    CARD_RECORD_FILE,
    DEFAULT_NAME,
    METADATA_FILE,
    STORE_ROOT,
    WEIGHTS_FILE,
    CheckpointError,
    ModelMetadata,
    model_folder,
    read_json_object,
    read_metadata,
    shipped_models,
)

from navkit.config import ConfigError

TITLES = {
    "pathrl": "PathRL policy",
    "ppo": "PPO velocity baseline (Chen et al. 2020 style)",
    "sac": "SAC velocity baseline (Haarnoja et al. 2018)",
    "psd": "PSD velocity baseline (Yao et al. 2021 style: PPO with a pedestrian map)",
}
PAPER_FAMILIES = ("static16", "dyn4x4")
"""The families whose paper SUCC (Table I) a card puts beside its own."""

INTENDED_USE = (
    "Research and comparison in navkit's simulator: the scenario families and scene files of "
    "`navkit.scenarios`, the robot of `navkit.robot` (0.3 m x 0.2 m footprint, 0.2 m "
    "wheelbase) and the sensors of `navkit.sensing` (180° laser, 84 x 84 costmap). It was "
    "trained and evaluated only there, on one training seed; it is not validated for a real "
    "robot, other sensors, other robot geometry or speeds far from its training speed."
)

EVAL_DESCRIPTION = (
    "Through the evaluation harness (`navkit.evaluation.harness`, the runner of `navkit "
    "compare` and `make reports`): the planner with its own follower, deterministic actions, "
    "the first N test seeds of the seed plan (`navkit.seeds`, seeds 0..N-1) of each family, "
    "each robot of a multi-robot scene one episode. Aggregated as the report's tables "
    "(`navkit.evaluation.tables`): SUCC with its Wilson 95 % interval; CUR, LEN, TIME and "
    "delta-theta are means over the successful episodes, the collision rate over all, with "
    "bootstrap 95 % intervals where the card holds the episodes' values."
)


def planner_spec(name: str) -> str:
    """The planner spec of shipped model ``<algorithm>/<name>`` (``pathrl/default`` is
    ``pathrl``, ``pathrl/sensor-frames`` is ``pathrl:checkpoint=sensor-frames``)."""
    algo, _, short = name.partition("/")
    return algo if short == DEFAULT_NAME else f"{algo}:checkpoint={short}"


def paper_succ(algorithm: str) -> dict[str, float]:
    """The paper's SUCC (Table I) of ``algorithm`` on :data:`PAPER_FAMILIES`."""
    from navkit.evaluation import METHODS, PAPER_TABLE1

    label = next((k for k, v in METHODS.items() if v == algorithm), None)
    return {
        f: PAPER_TABLE1[(f, label)]["SUCC"] for f in PAPER_FAMILIES if (f, label) in PAPER_TABLE1
    }


# -- results table -------------------------------------------------------------------------


def _fmt(x: Any, nd: int = 3) -> str:
    if x is None:
        return "n/a"
    if isinstance(x, bool):
        return str(x)
    if isinstance(x, int | float):
        v = float(x)
        return "n/a" if not math.isfinite(v) else f"{v:.{nd}f}"
    return str(x)


def _cell(r: dict[str, Any], key: str, nd: int = 3) -> str:
    """``value [low, high]`` where the record has the interval, else the value."""
    v = r.get(key)
    lo, hi = r.get(f"{key}_low"), r.get(f"{key}_high")
    if lo is None or hi is None:
        return _fmt(v, nd)
    return f"{_fmt(v, nd)} [{_fmt(lo, nd)}, {_fmt(hi, nd)}]"


def results_table(results: dict[str, dict[str, Any]]) -> str:
    """Markdown table of held-out results (:func:`navkit.learned.heldout.evaluate` records)."""
    latency = any(r.get("latency_mean_ms") is not None for r in results.values())
    head = (
        "| family | episodes | SUCC [95 % interval] | collision | CUR [1/m] | LEN [m] "
        "| TIME [s] | delta-theta [rad] |" + (" latency [ms] |" if latency else "") + "\n"
        "|---|---|---|---|---|---|---|---|" + ("---|" if latency else "") + "\n"
    )
    rows = []
    for fam, r in results.items():
        rows.append(
            f"| {fam} | {int(r.get('n', 0))} | {_cell(r, 'succ')} | {_cell(r, 'collision')} | "
            f"{_cell(r, 'cur')} | {_cell(r, 'len', 2)} | {_cell(r, 'time', 2)} | "
            f"{_cell(r, 'dtheta', 4)} |"
            + (f" {_fmt(r.get('latency_mean_ms'), 2)} |" if latency else "")
        )
    return head + "\n".join(rows) + "\n"


# -- rendering -----------------------------------------------------------------------------


def _layout_line(meta: ModelMetadata) -> str:
    parts = [f"`{k}` {tuple(v)}" for k, v in meta.observation_shapes.items()]
    return f"observation {', '.join(parts) or 'n/a'}; action {tuple(meta.action_shape)}"


def model_details(meta: ModelMetadata) -> list[str]:
    """Model-details lines from the metadata (algorithm, action, env settings, follower)."""
    env = meta.env
    if meta.algorithm == "pathrl":
        return [
            f"Algorithm: SAC (`{meta.model_class}`, `navkit.learned.sac`) whose action is three "
            "lateral offsets of a cubic Bézier path's control points (`navkit.learned.bezier`); "
            "each path goes to a follower.",
            f"Action map `{env.get('action_map')}`; frames `{env.get('frames')}`; path speed "
            f"{env.get('speed')} m/s; path extension `{env.get('path_extension', 'straight')}`; "
            f"steering observed: {env.get('observe_steering', False)}.",
            f"Follower: `{meta.follower or env.get('follower')}` (the planner's own; "
            "`--follower` overrides it)."
            + (f" {meta.follower_note}" if meta.follower_note else ""),
        ]
    return [
        f"Algorithm: {TITLES.get(meta.algorithm, meta.algorithm)} (`{meta.model_class}`); "
        "outputs (v, front-wheel angle) every 0.1 s directly (no follower), on "
        "`navkit/Velocity-v0` (`navkit.learned.velocity_env`) with the lean PathRL extractor.",
        f"Maximum speed {float(env.get('max_speed', 0.6)):g} m/s; pedestrian map: "
        f"{bool(env.get('pedestrian_map', False))}.",
    ]


def provenance_facts(meta: ModelMetadata) -> list[str]:
    """What ``metadata.json`` records of how the weights were made."""
    wall = meta.wall_time_s
    facts = [f"The command that made these weights: `{meta.command}`."] if meta.command else []
    facts.append(
        f"Seed {meta.seed}; {_int(meta.env_steps)} env steps"
        + (" (options: one per path)" if meta.algorithm == "pathrl" else "")
        + (f"; {wall:,.0f} s ({wall / 60:.0f} min) of training" if wall is not None else "")
        + (f"; git commit `{meta.git_commit[:12]}`" if meta.git_commit else "")
        + (f"; config hash `{meta.config_hash}`" if meta.config_hash else "")
        + "."
    )
    tr = meta.training
    chain = tr.get("chain", [])
    if tr.get("gradient_steps") is not None:
        last = " (the last run's counter)" if chain else ""
        facts.append(f"Gradient steps{last}: {_int(tr['gradient_steps'])}.")
    if chain:
        earlier = [
            f"  - `{seg.get('command') or seg.get('run')}`: "
            f"{_int(seg.get('env_steps'))} env steps, "
            f"{float(seg.get('wall_time_s') or math.nan):,.0f} s"
            for seg in chain
        ]
        facts.append(
            "A chain of runs, each started from the one before (`--init-from`); the env steps "
            "and wall time above count all of them. The earlier runs:\n" + "\n".join(earlier)
        )
    return facts


def _int(x: Any) -> str:
    return "?" if x is None else f"{int(x):,}"


def _periodic_table(evals: list[dict[str, Any]]) -> list[str]:
    """Periodic evaluations during training, one row per evaluation and the success /
    collision (/ time-out, where recorded) of each family in columns."""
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


def _evaluation_section(card: dict[str, Any], algorithm: str) -> list[str]:
    out: list[str] = []
    for block in card.get("evaluations", []):
        out += [f"### {block['title']}", ""]
        if block.get("command"):
            out += ["```bash", block["command"], "```", ""]
        out += [block.get("description") or EVAL_DESCRIPTION, ""]
        out += [results_table(block["results"]).rstrip("\n"), ""]
    main = next(iter(card.get("evaluations", [])), None)
    paper = paper_succ(algorithm)
    if main is not None and paper:
        out += [f"Paper (Table I) vs this model, SUCC{card.get('paper_note', '')}:", ""]
        for fam, p in paper.items():
            ours = main["results"].get(fam, {}).get("succ")
            out.append(f"- {fam}: paper {p:.3f}, ours {_fmt(ours)}")
        out.append("")
    if card.get("evaluation_notes"):
        out += [card["evaluation_notes"].strip(), ""]
    return out


def render(name: str, meta: ModelMetadata, card: dict[str, Any]) -> str:
    """The card (Markdown) of model ``name`` from its metadata and its card record."""
    spec = planner_spec(name)
    lines = [f"# `{name}`: {card.get('title') or TITLES.get(meta.algorithm, meta.algorithm)}", ""]
    if card.get("summary"):
        lines += [card["summary"].strip(), ""]
    lines += ["## Model details", ""]
    lines += [f"- Planner spec: `{spec}` (`navkit run --planner {spec} ...`)."]
    lines += [f"- {d}" for d in model_details(meta)]
    lines.append(f"- Inputs and outputs: {_layout_line(meta)}.")
    lines.append(
        f"- Files: `{WEIGHTS_FILE}` (stable-baselines3 weights), `{METADATA_FILE}` (what the "
        "planner reads: algorithm, env config, observation and action layout; and how the "
        f"weights were made), `{CARD_RECORD_FILE}` (this card's record)."
    )
    lines += ["", "## Intended use", "", card.get("intended_use", INTENDED_USE).strip(), ""]
    lines += ["## Training procedure", ""]
    tr = card.get("training", {})
    if tr.get("command"):
        lines += ["The command that makes this model from scratch:", ""]
        lines += ["```bash", tr["command"], "```", ""]
    if tr.get("provenance_note"):
        lines += [tr["provenance_note"].strip(), ""]
    lines += [f"- {b}" for b in provenance_facts(meta) + list(tr.get("facts", []))]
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
            f"Periodic evaluation during training ({tr.get('periodic_note', '')}"
            "deterministic actions):",
            "",
            *_periodic_table(evals),
        ]
    lines += ["", "## Evaluation", ""]
    lines += _evaluation_section(card, meta.algorithm)
    lines += ["## Limitations and known failure modes", ""]
    lims = card.get("limitations", [])
    lines += [f"- {x}" for x in lims] if lims else ["- None recorded beyond the numbers above."]
    lines.append("")
    cfg = tr.get("config_yaml")
    if cfg:
        lines += ["## Training configuration (resolved)", "", "```yaml", cfg.rstrip(), "```", ""]
    return "\n".join(lines)


def model_name(folder: Path) -> str:
    """``<algorithm>/<name>`` of a model folder (its last two path parts)."""
    return f"{folder.parent.name}/{folder.name}"


def render_folder(folder: Path) -> Path:
    """Re-render ``folder/MODEL_CARD.md`` from ``metadata.json`` and ``card.json``."""
    name = model_name(folder)
    meta = read_metadata(folder, name)
    card = read_json_object(folder / CARD_RECORD_FILE, name, "card record")
    out = folder / CARD_FILE
    out.write_text(render(name, meta, card))
    return out


def render_all(root: Path | None = None) -> list[Path]:
    """Re-render every card under ``root`` (default: the shipped models)."""
    base = root or STORE_ROOT
    return [render_folder(base / n) for n in shipped_models(base)]


# -- shipping --------------------------------------------------------------------------------


def ship(
    source: Path,
    name: str,
    results: dict[str, dict[str, Any]],
    command: str,
    *,
    summary: str = "",
    evaluation_command: str = "",
    root: Path | None = None,
) -> Path:
    """Install the model folder ``source`` (``model.zip`` + ``metadata.json``, as
    ``navkit train`` writes it) as ``name`` with a card record holding ``command`` (the one
    that makes it from scratch), the held-out ``results`` and ``summary``; render the card."""
    meta = read_metadata(source, name)
    if meta.algorithm != name.partition("/")[0]:
        raise CheckpointError(
            f"ship: {source} holds a {meta.algorithm!r} model, not one for {name!r}"
        )
    dst = model_folder(name, root)
    dst.mkdir(parents=True, exist_ok=True)
    for f in (WEIGHTS_FILE, METADATA_FILE):
        shutil.copyfile(source / f, dst / f)
    card = {
        "title": TITLES.get(meta.algorithm, meta.algorithm),
        "summary": summary,
        "training": {"command": command},
        "evaluations": [
            {
                "title": "Test seeds",
                "command": evaluation_command
                or f"python -m navkit.learned.model_card evaluate {name} --families "
                + " ".join(results)
                + f" --episodes {max((int(r.get('n', 0)) for r in results.values()), default=0)}",
                "results": results,
            }
        ],
    }
    (dst / CARD_RECORD_FILE).write_text(json.dumps(card, indent=1) + "\n")
    render_folder(dst)
    return dst


def record_evaluation(
    name: str,
    title: str,
    results: dict[str, dict[str, Any]],
    command: str,
    root: Path | None = None,
) -> Path:
    """Put held-out ``results`` of shipped model ``name`` into its card record as the block
    ``title`` (the card's main evaluation when it is new; families already in a block of that
    title are replaced, ``command`` added to the block's commands) and re-render the card."""
    folder = (root or STORE_ROOT) / name
    path = folder / CARD_RECORD_FILE
    card = read_json_object(path, name, "card record")
    blocks: list[dict[str, Any]] = card.setdefault("evaluations", [])
    block = next((b for b in blocks if b.get("title") == title), None)
    if block is None:
        block = {"title": title, "command": command, "results": {}}
        blocks.insert(0, block)
    elif command not in (block.get("command") or "").splitlines():
        block["command"] = "\n".join(filter(None, [block.get("command"), command]))
    block["results"] = {**block.get("results", {}), **results}
    block.pop("description", None)  # the harness's (EVAL_DESCRIPTION)
    path.write_text(json.dumps(card, indent=1) + "\n")
    return render_folder(folder)


# -- command line ----------------------------------------------------------------------------


def _known(root: Path | None = None) -> list[str]:
    return shipped_models(root)


def main(argv: Sequence[str] | None = None) -> int:
    from navkit.learned import heldout

    doc = __doc__ or ""
    p = argparse.ArgumentParser(prog="python -m navkit.learned.model_card", description=doc)
    sub = p.add_subparsers(dest="command", required=True)
    r = sub.add_parser("render", help="re-render shipped cards from their records")
    r.add_argument("names", nargs="+", help="'all' or model names (pathrl/default ...)")
    e = sub.add_parser("evaluate", help="held-out evaluation through the harness")
    e.add_argument("model", help="a shipped model name, or a planner spec (pathrl:shield=true)")
    e.add_argument("--families", nargs="+", default=["static16"])
    e.add_argument("--episodes", type=int, default=200)
    e.add_argument(
        "--first-seed", type=int, default=0, help="offset in the test split (200: seeds 200..)"
    )
    e.add_argument(
        "--split",
        choices=("test", "validation"),
        default="test",
        help="the seed split: test (what cards report) or validation (for choosing models)",
    )
    e.add_argument("--follower", default=None, help="a follower spec (default: the model's own)")
    e.add_argument("--workers", type=int, default=0, help="harness workers (0: this process)")
    e.add_argument("--store", default=None, help="keep the episodes in this store (resumable)")
    e.add_argument("--out", default=None, help="write the results as JSON here")
    e.add_argument(
        "--record",
        metavar="TITLE",
        default=None,
        help="put the results into the shipped model's card as the evaluation block TITLE",
    )
    s = sub.add_parser("ship", help="install a trained model folder with its card")
    s.add_argument("source", type=Path, help="the model folder (model.zip + metadata.json)")
    s.add_argument("--name", required=True, help="<algorithm>/<name>, e.g. pathrl/my-model")
    s.add_argument("--results", required=True, type=Path, help="JSON written by evaluate --out")
    s.add_argument("--command", required=True, help="the command that makes it from scratch")
    s.add_argument("--notes", type=Path, default=None, help="Markdown file: the card's summary")
    s.add_argument(
        "--evaluation-command",
        default="",
        help="the evaluate command that made --results (default: one built from the families "
        "and the largest n, which counts robot-episodes)",
    )
    a = p.parse_args(argv)
    try:
        if a.command == "render":
            if a.names == ["all"]:
                done = render_all()
            else:
                unknown = [n for n in a.names if n not in _known()]
                if unknown:
                    p.error(f"render: no shipped model {unknown}; known: {_known()} or 'all'")
                done = [render_folder(STORE_ROOT / n) for n in a.names]
            for path in done:
                print(f"rendered {model_name(path.parent)}/{path.name}")
            return 0
        if a.command == "evaluate":
            spec = planner_spec(a.model) if a.model in _known() else a.model
            if spec.partition(":")[0] not in ALGORITHMS:
                p.error(f"evaluate: {a.model!r} is neither a shipped model nor a learned planner")
            if a.record and a.split != "test":
                p.error("evaluate --record: a card records test seeds (--split test)")
            if a.record and a.model not in _known():
                p.error(f"evaluate --record: {a.model!r} is not a shipped model")
            t0 = time.perf_counter()
            res = heldout.evaluate(
                spec,
                a.families,
                a.episodes,
                start=a.first_seed,
                follower=a.follower,
                workers=a.workers,
                store=a.store,
                progress=True,
                split=a.split,
            )
            print(results_table(res))
            print(f"{spec}: {time.perf_counter() - t0:.0f} s", file=sys.stderr)
            if a.out:
                Path(a.out).write_text(json.dumps(res, indent=1) + "\n")
            if a.record:
                command = (
                    f"python -m navkit.learned.model_card evaluate {a.model} --families "
                    f"{' '.join(a.families)} --episodes {a.episodes}"
                    + (f" --first-seed {a.first_seed}" if a.first_seed else "")
                    + (f" --follower {a.follower}" if a.follower else "")
                )
                card = record_evaluation(a.model, a.record, res, command)
                print(f"recorded in {model_name(card.parent)}/{card.name}")
            return 0
        for need in (a.results, *([a.notes] if a.notes else [])):
            if not need.is_file():
                p.error(f"ship: no file {need}")
        results = json.loads(a.results.read_text())
        summary = a.notes.read_text() if a.notes else ""
        dst = ship(
            a.source,
            a.name,
            results,
            a.command,
            summary=summary,
            evaluation_command=a.evaluation_command,
        )
        print(f"shipped {dst}")
        return 0
    except ConfigError as exc:
        print(f"navkit: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
