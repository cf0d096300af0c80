"""Model card of a velocity baseline checkpoint (``ppo``, ``sac``, ``psd``).

``python -m navkit.learned.velocity_card ALGO RUN_DIR --eval EVAL.json [--notes NOTES.md]
[--command "navkit train ..."] [--install [--name NAME]]`` writes ``RUN_DIR/MODEL_CARD.md``
from what the run recorded itself (``env_config.json``: seed, env steps, gradient steps, wall
time, final curriculum state; ``events.jsonl``: promotions and periodic held-out
evaluations; the resolved ``config.yaml``) and from a held-out evaluation written by
``python -m navkit.learned.velocity_planners ALGO --checkpoint RUN_DIR --out EVAL.json``.
``--install`` copies ``model.zip``, ``env_config.json`` and the card into
``learned/checkpoints/ALGO/``, where the planner of that id loads it by default (with
``--name NAME``: into ``learned/checkpoints/ALGO_NAME/``, the planner option
``checkpoint=NAME``). Nothing is typed in by hand except the free-text ``--notes`` (what the
numbers mean, what went wrong).
"""

from __future__ import annotations

import argparse
import json
import math
import shutil
from pathlib import Path
from typing import Any

from navkit.learned.velocity_planners import CHECKPOINT_ROOT

#: The paper's SUCC of each baseline (Table I): static 16 and 4 obstacles + 4 pedestrians.
PAPER_SUCC = {
    "ppo": {"static16": 0.979, "dyn4x4": 0.850},
    "sac": {"static16": 0.972, "dyn4x4": 0.889},
    "psd": {"static16": 0.975, "dyn4x4": 0.911},
}
TITLES = {
    "ppo": "PPO velocity baseline (Chen et al. 2020 style)",
    "sac": "SAC velocity baseline (Haarnoja et al. 2018)",
    "psd": "PSD velocity baseline (Yao et al. 2021 style: PPO with a pedestrian map)",
}


def _fmt(x: Any, nd: int = 3) -> str:
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "-"
    return f"{x:.{nd}f}" if isinstance(x, float) else str(x)


def _curriculum_line(cur: dict[str, Any]) -> str:
    recent = list(cur.get("recent", []))
    rate = f"{sum(recent) / len(recent):.2f}" if recent else "-"
    return (
        f"- Curriculum at the end: stage index {cur.get('stage_index', '?')}, "
        f"{cur.get('episodes_in_stage', '?')} episodes in that stage, rolling training "
        f"success {rate} over its last {len(recent)} episodes (stochastic policy)."
    )


def _events(run: Path) -> list[dict[str, Any]]:
    p = run / "events.jsonl"
    if not p.exists():
        return []
    return [json.loads(line) for line in p.read_text().splitlines() if line.strip()]


def render_card(
    algo: str, run: Path, evaluation: dict[str, dict[str, float]], notes: str, command: str
) -> str:
    """The card as Markdown (see module docstring)."""
    rec = json.loads((run / "env_config.json").read_text())
    cfg_text = (run / "config.yaml").read_text() if (run / "config.yaml").exists() else ""
    wall = float(rec.get("wall_s", math.nan))
    steps = int(rec.get("env_steps", 0))
    grads = int(rec.get("gradient_steps", 0))
    lines = [
        f"# {TITLES.get(algo, algo)} (navkit planner `{algo}`)"
        + (
            ""
            if float(rec.get("env", {}).get("max_speed", 0.6)) == 0.6
            else f", trained at {float(rec['env']['max_speed']):g} m/s"
        ),
        "",
        "Outputs (v, front-wheel angle) every 0.1 s on `navkit/Velocity-v0` "
        "(learned/velocity_env.py), with the lean PathRL extractor. Files: `model.zip` "
        "(stable-baselines3), `env_config.json` (env config, observation/action layout the "
        "planner checks, and the run's own record). Card written by "
        "`python -m navkit.learned.velocity_card` from the run's records.",
        "",
        "## Training",
        f"- Command: `{command}`" if command else "- Command: see `config.yaml` below.",
        f"- Seed {rec.get('seed')}; model class {rec.get('model_class')}.",
        f"- Env steps {steps:,}; gradient steps {grads:,}; wall time {wall:,.0f} s "
        f"({wall / 60:.0f} min) on the shared 2-core CPU machine (no GPU), other training "
        "runs on the same cores.",
        f"- Throughput over the whole run: {steps / wall:.0f} env steps/s and "
        f"{grads / wall:.1f} gradient steps/s (collection, updates, evaluation and "
        f"checkpointing included); last segment {rec.get('segment_env_steps_per_s')} env "
        "steps/s.",
        _curriculum_line(rec.get("curriculum", {})),
    ]
    src = rec.get("init_from")
    if src:
        src_wall = float(src.get("source_wall_s") or 0.0)
        src_steps = int(src.get("source_env_steps") or 0)
        total_wall = wall + src_wall
        lines.append(
            f"- Started from the {src.get('source_algo')} checkpoint `{src.get('source')}` "
            f"(`--init-from`: {src_steps:,} env steps, "
            f"{int(src.get('source_gradient_steps') or 0):,} gradient steps, {src_wall:,.0f} s "
            "of its own training). The figures above count this run only; in all "
            f"{steps + src_steps:,} env steps and {total_wall:,.0f} s ({total_wall / 60:.0f} min) "
            "of training."
        )
    evs = _events(run)
    promos = [e for e in evs if "promotion" in e]
    if promos:
        lines.append("- Promotions:")
        for e in promos:
            p = e["promotion"]
            lines.append(
                f"  - {p['from']} -> {p['to']} at {p['env_steps']:,} env steps "
                f"({e.get('wall_s', 0):.0f} s), rolling success {p.get('success_rate')}"
            )
    evals = [e for e in evs if "eval" in e]
    if evals:
        lines += [
            "- Periodic held-out evaluation during training (success / collision / time-out):",
        ]
        for e in evals:
            parts = [
                f"{f} {_fmt(r['success'], 2)}/{_fmt(r['collision'], 2)}/{_fmt(r['timeout'], 2)}"
                for f, r in e["eval"].items()
            ]
            lines.append(f"  - {e['env_steps']:,} steps: " + ", ".join(parts))
    lines += [
        "",
        "## Evaluation (held out)",
        f"`python -m navkit.learned.velocity_planners {algo} --checkpoint <this folder> "
        "--episodes N`: run_episode with the planner (deterministic actions), scenario seeds "
        "0..N-1 of each family (training uses seeds >= 10,000), the scenario's 60 s limit. "
        "SUCC = success rate; CUR, LEN, TIME, delta-theta are means over successful "
        "episodes (navkit.metrics convention); the 'all' columns average over all episodes.",
        "",
        "| family | episodes | SUCC | collision | timeout | CUR [1/m] | LEN [m] | TIME [s] | "
        "delta-theta [rad] | CUR (all) | delta-theta (all) | latency [ms] |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for fam, r in evaluation.items():
        lines.append(
            f"| {fam} | {int(r['episodes'])} | {_fmt(r['SUCC'])} | {_fmt(r['COLL'])} | "
            f"{_fmt(r['TIMEOUT'])} | {_fmt(r['CUR'])} | {_fmt(r['LEN'], 2)} | "
            f"{_fmt(r['TIME'], 2)} | {_fmt(r['DTHETA'], 4)} | {_fmt(r['CUR_all'])} | "
            f"{_fmt(r['DTHETA_all'], 4)} | {_fmt(r['latency_ms'], 2)} |"
        )
    paper = PAPER_SUCC.get(algo, {})
    if paper:
        v_max = float(rec.get("env", {}).get("max_speed", 0.6))
        at = "" if v_max == 0.6 else f" (the paper's at 0.6 m/s, this model's at {v_max:g} m/s)"
        lines += ["", f"Paper (Table I) vs this model, SUCC{at}:"]
        for fam, p in paper.items():
            ours = evaluation.get(fam, {}).get("SUCC")
            lines.append(f"- {fam}: paper {p:.3f}, ours {_fmt(ours)}")
    if notes.strip():
        lines += ["", "## Notes", "", notes.strip()]
    if cfg_text:
        lines += ["", "## Resolved config (`config.yaml`)", "", "```yaml", cfg_text.rstrip(), "```"]
    return "\n".join(lines) + "\n"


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
    card = render_card(a.algo, a.run, json.loads(a.eval.read_text()), notes, a.command)
    (a.run / "MODEL_CARD.md").write_text(card)
    print(f"wrote {a.run / 'MODEL_CARD.md'}")
    if a.install:
        dst = CHECKPOINT_ROOT / (f"{a.algo}_{a.name}" if a.name else a.algo)
        dst.mkdir(parents=True, exist_ok=True)
        for name in ("model.zip", "env_config.json", "MODEL_CARD.md"):
            shutil.copyfile(a.run / name, dst / name)
        print(f"installed into {dst}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
