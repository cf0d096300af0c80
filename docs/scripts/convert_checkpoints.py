"""Convert the shipped checkpoints to model folders (``learned/checkpoints/<algo>/<name>/``).

Reads the two layouts the checkpoints came in (PathRL: ``pathrl_<tag>.zip`` with its metadata
``pathrl_<tag>.json`` and card record ``pathrl_<tag>.card.json``; velocity policies:
``<algo>[_<tag>]/`` with ``model.zip``, ``env_config.json`` and ``card.json``) from ``--source``
and writes, for every model of :data:`MODELS`, ``model.zip`` (copied byte for byte),
``metadata.json`` (:class:`navkit.learned.model_store.ModelMetadata`), ``card.json`` (the card
record with the model's name, the command that makes it from scratch, and the held-out results
in the harness's record form) and ``MODEL_CARD.md`` into ``--dest``. Models not in
:data:`MODELS` are not converted. Run once, from the repository root::

    mkdir -p /tmp/old && git archive 7b0adb6 learned/checkpoints | tar -x -C /tmp/old
    .venv/bin/python docs/scripts/convert_checkpoints.py \\
        --source /tmp/old/learned/checkpoints --dest learned/checkpoints

``tests/test_checkpoint_conversion.py`` checks that every converted policy acts as before.
"""

from __future__ import annotations

import argparse
import json
import re
import shutil
import sys
from pathlib import Path
from typing import Any

# new name -> (source, seed, env steps, wall time [s], gradient steps, from-scratch config,
# the earlier runs of a chain as (command, env steps, wall time [s]))
# Numbers from the checkpoints' own records (velocity: env_config.json; PathRL: the card
# record's training facts); env steps and wall time count the whole chain from scratch.
_RELATIVE = (
    "navkit train pathrl --config relative --seed 0 --out runs/pathrl/relative_s0 "
    "--steps 110000 --no-progress",
    110_000,
    3_446.0,
)
_LA45 = (
    "navkit train pathrl --config relative_la45 --init-from default --steps 200000 "
    "--out runs/pathrl/la45_ft --no-progress",
    200_000,
    1_432.0,
)
MODELS: dict[str, dict[str, Any]] = {
    "pathrl/default": dict(
        source="pathrl_default", steps=287_312, wall=6_726.0, grads=142_155,
        chain=[_RELATIVE, _LA45],
    ),
    "pathrl/second-difference": dict(source="pathrl_sd74k", steps=74_070, wall=1_511.0,
                                     grads=36_034),
    "pathrl/second-difference-final": dict(source="pathrl_sd_final", steps=213_558,
                                           wall=6_062.0, grads=105_778),
    "pathrl/box-map": dict(source="pathrl_box", steps=206_338, wall=10_019.0, grads=102_165),
    "pathrl/steering-relative": dict(source="pathrl_relative110k", steps=110_000, wall=3_446.0,
                                     grads=54_000),
    "pathrl/steering-relative-tuned": dict(source="pathrl_la45_ft", steps=200_000,
                                           wall=4_878.0, grads=98_500, chain=[_RELATIVE]),
    "pathrl/sensor-frames": dict(source="pathrl_sensor_frames", steps=74_070, wall=3_472.0,
                                 grads=36_035),
    "pathrl/no-straight-reward": dict(source="pathrl_no_straight", steps=74_070, wall=3_456.0,
                                      grads=36_035),
    "pathrl/max-speed-0.2": dict(source="pathrl_speed02", steps=74_070, wall=1_354.0,
                                 grads=36_035),
    "ppo/default": dict(source="ppo"),
    "ppo/max-speed-0.2": dict(source="ppo_speed02", chain_of="ppo"),
    "sac/default": dict(source="sac"),
    "sac/max-speed-0.2": dict(source="sac_speed02", chain_of="sac_utd8"),
    "psd/default": dict(source="psd", chain_of="ppo"),
    "psd/max-speed-0.2": dict(source="psd_speed02", chain_of="psd"),
}  # fmt: skip

RENAMES = {
    "sd74k": "pathrl/second-difference",
    "sd_final": "pathrl/second-difference-final",
    "box": "pathrl/box-map",
    "relative110k": "pathrl/steering-relative",
    "la45_ft": "pathrl/steering-relative-tuned",
    "sensor_frames": "pathrl/sensor-frames",
    "no_straight": "pathrl/no-straight-reward",
    "speed02": "max-speed-0.2",
    "default": "pathrl/default",
}
"""Old checkpoint tags -> model names, for the card records' prose (commands as run keep
their words)."""
REMOVED = {"stage1": "not shipped", "utd8": "not shipped"}
"""Old tags of models that no longer ship -> what the prose says instead."""
SENTENCES = {
    "The run's record (`env_config.json`) names its source folder as `learned/checkpoints/sac`; "
    "the source is the model in `learned/checkpoints/sac_utd8`, as the command above says.": (
        "The run's record (`metadata.json`, `training.init_from`) names its source folder as "
        "`learned/checkpoints/sac`, where the SAC without n-step returns (not shipped) was then; "
        "the command above names that model."
    ),
}
"""Whole sentences of the card records that the renaming alone would make wrong."""


def from_scratch_command(name: str) -> str:
    """The one ``navkit train`` command that makes model ``name`` from scratch."""
    algo, _, short = name.partition("/")
    return f"navkit train {algo} --config {short}"


def _rename_text(text: str, algo: str) -> str:
    """Old tags in prose -> model names: ``pathrl_<tag>``, ```<tag>``` and
    ``checkpoint=<tag>``."""

    def spec(m: re.Match[str]) -> str:
        tag = m.group(2)
        if tag in REMOVED:
            return f"{m.group(1)}(not shipped)"
        new = RENAMES.get(tag, tag)
        return f"{m.group(1)}checkpoint={new.rpartition('/')[2]}"

    for before, after in SENTENCES.items():
        text = text.replace(before, after)
    removed = "|".join(REMOVED)
    text = re.sub(rf"\(`[a-z]+:checkpoint=({removed})`\)", "(not shipped)", text)
    text = re.sub(rf"`[a-z]+:checkpoint=({removed})`", "a model that is not shipped", text)
    text = text.replace(
        "`python -m navkit.learned.model_card learned/checkpoints/pathrl_default.zip "
        "--options shield=true`",
        "`python -m navkit.learned.model_card evaluate pathrl:shield=true`",
    )
    text = re.sub(r"`learned/checkpoints/(sac_utd8|pathrl_stage1\.zip)`", "(not shipped)", text)
    text = re.sub(  # a path in prose, not one a record names ("..., where ... was then")
        r"`learned/checkpoints/(ppo|sac|psd)`(?!, where)", r"`learned/checkpoints/\1/default`", text
    )
    text = text.replace("(`env_config.json`)", "(`metadata.json`, `training.init_from`)")
    text = re.sub(r"(\b[a-z]+:)checkpoint=([a-z0-9_]+)", spec, text)

    def tick(m: re.Match[str]) -> str:
        tag = m.group(1)
        if tag in REMOVED:
            return f"{REMOVED[tag]}"
        return f"`{RENAMES[tag] if '/' in RENAMES[tag] else f'{algo}/{RENAMES[tag]}'}`"

    text = re.sub(r"`pathrl_([a-z0-9_]+)`", lambda m: tick(m), text)
    tags = "|".join(re.escape(t) for t in [*RENAMES, *REMOVED] if t != "default")
    return re.sub(rf"`({tags})`", tick, text)


def _walk(obj: Any, algo: str, skip: tuple[str, ...] = ("command", "config_yaml")) -> Any:
    if isinstance(obj, str):
        return _rename_text(obj, algo)
    if isinstance(obj, list):
        return [_walk(v, algo, skip) for v in obj]
    if isinstance(obj, dict):
        return {k: v if k in skip else _walk(v, algo, skip) for k, v in obj.items()}
    return obj


def harness_record(old: dict[str, Any]) -> dict[str, Any]:
    """A held-out result of the checkpoints' own records in the harness's form
    (:func:`navkit.learned.heldout.evaluate`): the metrics over successful episodes (the
    tables' definition), SUCC with its Wilson interval."""
    from navkit.evaluation.stats import wilson_interval

    n = int(old.get("episodes", 0))
    velocity = "COLL" in old
    succ = float(old["SUCC"])
    iv = wilson_interval(round(succ * n), n)
    rec: dict[str, Any] = {
        "n": n,
        "succ": succ,
        "succ_low": iv.low,
        "succ_high": iv.high,
        "collision": old.get("COLL" if velocity else "collision"),
        "cur": old.get("CUR" if velocity else "CUR_succ"),
        "len": old.get("LEN"),
        "time": old.get("TIME"),
        "dtheta": old.get("DTHETA" if velocity else "delta_theta_succ"),
    }
    lat = old.get("latency_ms", old.get("latency_mean_ms"))
    if lat is not None:
        rec["latency_mean_ms"] = lat
    return rec


def _shared(weights: Path) -> str:
    from stable_baselines3.common.save_util import load_from_zip_file

    data, _, _ = load_from_zip_file(weights, device="cpu", load_data=True)
    kw = (data or {}).get("policy_kwargs", {})
    return "SharedEncoderSAC" if kw.get("share_features_extractor", False) else "SAC"


def convert(name: str, spec: dict[str, Any], src: Path, dest: Path) -> Path:
    from navkit.learned.model_store import ModelMetadata, model_folder, write_metadata

    algo = name.partition("/")[0]
    out = model_folder(name, dest)
    out.mkdir(parents=True, exist_ok=True)
    if algo == "pathrl":
        weights = src / f"{spec['source']}.zip"
        old = json.loads((src / f"{spec['source']}.json").read_text())
        card = json.loads((src / f"{spec['source']}.card.json").read_text())
        chain = [
            {"command": c, "env_steps": s, "wall_time_s": w} for c, s, w in spec.get("chain", [])
        ]
        training = {
            "gradient_steps": spec["grads"],
            **({"chain": chain} if chain else {}),
            "checkpoint_eval": old["training"].get("checkpoint_eval", {}),
        }
        meta = ModelMetadata(
            algorithm="pathrl",
            model_class=_shared(weights),
            env=old["env"],
            layout=old["layout"],
            command=old["training"]["command"],
            seed=old["training"].get("seed"),
            env_steps=spec["steps"],
            wall_time_s=spec["wall"],
            follower=old.get("follower", ""),
            follower_note=old.get("follower_note", ""),
            training=training,
        )
    else:
        weights = src / spec["source"] / "model.zip"
        rec = json.loads((src / spec["source"] / "env_config.json").read_text())
        card = json.loads((src / spec["source"] / "card.json").read_text())
        steps, wall = int(rec["env_steps"]), float(rec["wall_s"])
        chain = []
        up = spec.get("chain_of")
        while up is not None:
            prev = json.loads((src / up / "env_config.json").read_text())
            prev_card = json.loads((src / up / "card.json").read_text())
            chain.insert(
                0,
                {
                    "command": prev_card["training"]["command"],
                    "env_steps": int(prev["env_steps"]),
                    "wall_time_s": float(prev["wall_s"]),
                },
            )
            steps += int(prev["env_steps"])
            wall += float(prev["wall_s"])
            up = next((v["chain_of"] for v in MODELS.values() if v["source"] == up and
                       "chain_of" in v), None)  # fmt: skip
        layout = {
            "observation": {k: rec["layout"][k] for k in ("costmap", "goal")},
            "action": rec["layout"]["action"],
        }
        keep = ("gradient_steps", "sb3_n_updates", "segment_env_steps_per_s", "curriculum")
        training = {k: rec[k] for k in keep if k in rec}
        for k in ("init_from", "snapshot_of"):
            if k in rec:
                training[k] = rec[k]
        if chain:
            training["chain"] = chain
        training["run_env_steps"] = int(rec["env_steps"])
        training["run_wall_time_s"] = float(rec["wall_s"])
        meta = ModelMetadata(
            algorithm=algo,
            model_class=rec["model_class"],
            env=rec["env"],
            layout=layout,
            command=card["training"]["command"],
            seed=rec.get("seed"),
            env_steps=steps,
            wall_time_s=wall,
            training=training,
        )
    shutil.copyfile(weights, out / "model.zip")
    write_metadata(out, meta)
    (out / "card.json").write_text(json.dumps(card_record(name, card), indent=1) + "\n")
    return out


def card_record(name: str, old: dict[str, Any]) -> dict[str, Any]:
    """The card record of ``name`` from its old record: renamed prose, the from-scratch
    command, results in the harness's form."""
    algo = name.partition("/")[0]
    card = _walk(old, algo)
    for k in ("planner", "spec", "files", "details"):
        card.pop(k, None)
    card["title"] = "PathRL policy" if algo == "pathrl" else old["title"]
    tr = card.setdefault("training", {})
    tr["command"] = from_scratch_command(name)
    tr["provenance_note"] = (
        "The shipped weights come from the runs recorded below and in `metadata.json` "
        "(command as run, seed, env steps, wall time), not from a run of this command; they "
        "are the same weights (`tests/test_checkpoint_conversion.py`)."
    )
    for block, old_block in zip(card.get("evaluations", []), old["evaluations"], strict=True):
        results = {fam: harness_record(r) for fam, r in block["results"].items()}
        m = re.search(r"--episodes (\d+)", old_block.get("command") or "")
        n = int(m.group(1)) if m else min(int(r["n"]) for r in results.values())
        block["results"] = results
        block["command"] = (
            f"python -m navkit.learned.model_card evaluate {name} --families "
            f"{' '.join(results)} --episodes {n}"
        )
        block.pop("description", None)
    return card


def main(argv: list[str] | None = None) -> int:
    from navkit.learned.model_card import render_folder

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--source", type=Path, required=True, help="the checkpoints to convert")
    ap.add_argument("--dest", type=Path, required=True, help="learned/checkpoints")
    a = ap.parse_args(argv)
    for name, spec in MODELS.items():
        out = convert(name, spec, a.source, a.dest)
        render_folder(out)
        print(f"{spec['source']} -> {name}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
