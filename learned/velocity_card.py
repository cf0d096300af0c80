"""Model card of a velocity baseline checkpoint (``ppo``, ``sac``, ``psd``).

``python -m navkit.learned.velocity_card ALGO RUN_DIR --eval EVAL.json [--notes NOTES.md]
[--command "navkit train ..."] [--install [--name NAME]]`` writes ``RUN_DIR/MODEL_CARD.md``
from what the run recorded itself (``env_config.json``: seed, env steps, gradient steps, wall
time, final curriculum state; ``events.jsonl``: promotions and periodic held-out
evaluations; the resolved ``config.yaml``) and from a held-out evaluation written by
``python -m navkit.learned.velocity_planners ALGO --checkpoint RUN_DIR --out EVAL.json``,
through ``RUN_DIR/card.json`` (the card record, see :mod:`navkit.learned.model_card`).
``--install`` copies ``model.zip``, ``env_config.json``, the card record and the card into
``learned/checkpoints/ALGO/``, where the planner of that id loads it by default (with
``--name NAME``: into ``learned/checkpoints/ALGO_NAME/``, the planner option
``checkpoint=NAME``). Nothing is typed in by hand except the free-text ``--notes`` (the
card's summary: what the model is and what went wrong). A shipped card is re-rendered from
its folder with ``python -m navkit.learned.model_card --render all``.
"""

from __future__ import annotations

import argparse
import json
import math
import shutil
from pathlib import Path
from typing import Any

from navkit.learned.model_card import PAPER_SUCC as _PAPER
from navkit.learned.velocity_planners import CHECKPOINT_ROOT

#: The paper's SUCC of each baseline (Table I): static 16 and 4 obstacles + 4 pedestrians.
PAPER_SUCC = {k: v for k, v in _PAPER.items() if k != "pathrl"}
TITLES = {
    "ppo": "PPO velocity baseline (Chen et al. 2020 style)",
    "sac": "SAC velocity baseline (Haarnoja et al. 2018)",
    "psd": "PSD velocity baseline (Yao et al. 2021 style: PPO with a pedestrian map)",
}


def _fmt(x: Any, nd: int = 3) -> str:
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "-"
    return f"{x:.{nd}f}" if isinstance(x, float) else str(x)


def _events(run: Path) -> list[dict[str, Any]]:
    p = run / "events.jsonl"
    if not p.exists():
        return []
    return [json.loads(line) for line in p.read_text().splitlines() if line.strip()]


def training_facts(rec: dict[str, Any]) -> list[str]:
    """The training-procedure lines a velocity checkpoint's own record
    (``env_config.json``) supports: seed, budget, throughput, curriculum state, source."""
    wall = float(rec.get("wall_s", math.nan))
    steps = int(rec.get("env_steps", 0))
    grads = int(rec.get("gradient_steps", 0))
    cur = rec.get("curriculum", {})
    recent = list(cur.get("recent", []))
    rate = f"{sum(recent) / len(recent):.2f}" if recent else "-"
    lines = [
        f"Seed {rec.get('seed')}; model class {rec.get('model_class')}.",
        f"Env steps {steps:,}; gradient steps {grads:,}; wall time {wall:,.0f} s "
        f"({wall / 60:.0f} min) on a 2-core CPU machine (no GPU) shared with other runs.",
        f"Throughput over the whole run: {steps / wall:.0f} env steps/s and "
        f"{grads / wall:.1f} gradient steps/s (collection, updates, evaluation and "
        f"checkpointing included); last segment {rec.get('segment_env_steps_per_s')} env "
        "steps/s.",
        f"Curriculum at the end: stage index {cur.get('stage_index', '?')}, "
        f"{cur.get('episodes_in_stage', '?')} episodes in that stage, rolling training "
        f"success {rate} over its last {len(recent)} episodes (stochastic policy).",
    ]
    src = rec.get("init_from")
    if src:
        src_wall = float(src.get("source_wall_s") or 0.0)
        src_steps = int(src.get("source_env_steps") or 0)
        total_wall = wall + src_wall
        lines.append(
            f"Started from a {src.get('source_algo')} checkpoint (`--init-from`: "
            f"{src_steps:,} env steps, {int(src.get('source_gradient_steps') or 0):,} gradient "
            f"steps, {src_wall:,.0f} s of its own training). The figures above count this run "
            f"only; in all {steps + src_steps:,} env steps and {total_wall:,.0f} s "
            f"({total_wall / 60:.0f} min) of training."
        )
    return lines


def _details(algo: str, rec: dict[str, Any]) -> list[str]:
    env = rec.get("env", {})
    return [
        f"Algorithm: {TITLES.get(algo, algo)}; outputs (v, front-wheel angle) every 0.1 s "
        "directly (no follower), on `navkit/Velocity-v0` (`navkit.learned.velocity_env`) with "
        "the lean PathRL extractor.",
        f"Maximum speed {float(env.get('max_speed', 0.6)):g} m/s; pedestrian map: "
        f"{bool(env.get('pedestrian_map', False))}.",
    ]


def card_record(
    algo: str,
    run: Path,
    evaluation: dict[str, dict[str, float]],
    notes: str,
    command: str,
) -> dict[str, Any]:
    """The card record (``card.json``) of a velocity run: promotions and periodic
    evaluations from its ``events.jsonl``, its resolved ``config.yaml``, the held-out
    ``evaluation`` and the free-text ``notes`` (the card's summary). The spec is the
    planner id; a shipped named checkpoint's record says ``ALGO:checkpoint=NAME``."""
    rec = json.loads((run / "env_config.json").read_text())
    v_max = float(rec.get("env", {}).get("max_speed", 0.6))
    evs = _events(run)
    promos = [
        f"{e['promotion']['from']} -> {e['promotion']['to']} at "
        f"{e['promotion']['env_steps']:,} env steps ({e.get('wall_s', 0):.0f} s), rolling "
        f"success {e['promotion'].get('success_rate')}"
        for e in evs
        if "promotion" in e
    ]
    periodic = [
        {
            "env_steps": e["env_steps"],
            "stage": e.get("stage", "-"),
            "results": {
                f: {k: r.get(k) for k in ("success", "collision", "timeout")}
                for f, r in e["eval"].items()
            },
        }
        for e in evs
        if "eval" in e
    ]
    cfg_text = (run / "config.yaml").read_text() if (run / "config.yaml").exists() else ""
    return {
        "title": f"{TITLES.get(algo, algo)} (navkit planner `{algo}`)"
        + ("" if v_max == 0.6 else f", trained at {v_max:g} m/s"),
        "planner": algo,
        "spec": algo,
        "summary": notes,
        "training": {
            "command": command,
            "promotions": promos,
            "periodic_evaluations": periodic,
            "periodic_note": PERIODIC_NOTE,
            "config_yaml": cfg_text,
        },
        "evaluations": [
            {
                "title": "Test seeds",
                "command": f"python -m navkit.learned.velocity_planners {algo} --checkpoint "
                "<this folder> --episodes N",
                "description": EVAL_DESCRIPTION,
                "results": evaluation,
            }
        ],
        "paper_note": ""
        if v_max == 0.6
        else f" (the paper's at 0.6 m/s, this model's at {v_max:g} m/s)",
    }


PERIODIC_NOTE = (
    "seeds 0 .. eval_episodes-1 of each family, i.e. the first of the test seeds; these "
    "evaluations were watched during training but chose no checkpoint; "
)
"""How the velocity runs' periodic evaluations were made (:func:`navkit.learned.velocity_train.
evaluate_model` with ``seed0 = 0``)."""

EVAL_DESCRIPTION = (
    "`navkit.sim.run_episode` with the planner (deterministic actions), scenario seeds "
    "0..N-1 of each family (training uses seeds >= 10,000), the scenario's 60 s limit. SUCC "
    "is the success rate with its Wilson 95 % interval; CUR and delta-theta are given over "
    "successful and over all episodes, LEN and TIME over successful ones (the navkit.metrics "
    "convention). The card stores per-family means only, so the means have no intervals."
)


def render_record(rec: dict[str, Any], card: dict[str, Any]) -> str:
    """The card (Markdown) from the checkpoint's ``env_config.json`` and its card record."""
    from navkit.learned.model_card import render

    algo = card["planner"]
    full = dict(card)
    full.setdefault("details", _details(algo, rec))
    full.setdefault(
        "files",
        "`model.zip` (stable-baselines3) and `env_config.json` (env config, observation and "
        "action layout the planner checks, and the run's own record), `card.json` (this "
        "card's record).",
    )
    training = dict(card.get("training", {}))
    training["facts"] = training_facts(rec) + list(training.get("facts", []))
    full["training"] = training
    return render(rec, full)


def render_card(
    algo: str, run: Path, evaluation: dict[str, dict[str, float]], notes: str, command: str
) -> str:
    """The card as Markdown (see module docstring)."""
    rec = json.loads((run / "env_config.json").read_text())
    return render_record(rec, card_record(algo, run, evaluation, notes, command))


def render_folder(folder: Path) -> Path:
    """Re-render ``folder/MODEL_CARD.md`` from ``env_config.json`` and ``card.json``."""
    rec = json.loads((folder / "env_config.json").read_text())
    card = json.loads((folder / "card.json").read_text())
    out = folder / "MODEL_CARD.md"
    out.write_text(render_record(rec, card))
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m navkit.learned.velocity_card")
    p.add_argument("algo", choices=sorted(PAPER_SUCC))
    p.add_argument("run", type=Path, help="the training output folder (model.zip, ...)")
    p.add_argument("--eval", type=Path, required=True, help="velocity_planners --out JSON")
    p.add_argument("--notes", type=Path, default=None)
    p.add_argument("--command", default="")
    p.add_argument("--install", action="store_true", help="copy into learned/checkpoints/")
    p.add_argument(
        "--name",
        default="",
        help="install as the named checkpoint learned/checkpoints/ALGO_NAME/ "
        "(planner option checkpoint=NAME, e.g. speed02); default: the shipped ALGO/",
    )
    a = p.parse_args(argv)
    if a.name and not a.name.replace("_", "").isalnum():
        p.error(f"--name {a.name!r}: letters, digits and '_' only")
    for need in (a.run / "model.zip", a.run / "env_config.json", a.eval):
        if not need.exists():
            p.error(f"missing {need}")
    rec = json.loads((a.run / "env_config.json").read_text())
    if rec.get("algo") != a.algo:
        p.error(f"{a.run} holds a {rec.get('algo')!r} model, not {a.algo!r}")
    notes = a.notes.read_text() if a.notes else ""
    record = card_record(a.algo, a.run, json.loads(a.eval.read_text()), notes, a.command)
    (a.run / "card.json").write_text(json.dumps(record, indent=1) + "\n")
    card = render_record(rec, record)
    (a.run / "MODEL_CARD.md").write_text(card)
    print(f"wrote {a.run / 'MODEL_CARD.md'}")
    if a.install:
        dst = CHECKPOINT_ROOT / (f"{a.algo}_{a.name}" if a.name else a.algo)
        dst.mkdir(parents=True, exist_ok=True)
        for name in ("model.zip", "env_config.json", "card.json", "MODEL_CARD.md"):
            shutil.copyfile(a.run / name, dst / name)
        print(f"installed into {dst}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
