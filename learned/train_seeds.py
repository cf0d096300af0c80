"""Several seeds of one training config: ``navkit train ALGO --config C --seeds 0,1,2``.

Each seed is one whole ``navkit train`` (the config's chain and its own run, every run
seeded with that seed) in a folder of its own, ``<out>/seed<k>/``, with the layout of a
single run (:mod:`navkit.learned.trainer`). Its model folders (``final/``, ``best/``,
``checkpoint/``, each ``model.zip`` + ``metadata.json``) are written by the trainer as the
run goes, so a seed's final model is on disk the moment that seed finishes, whatever the
other seeds are doing. Each ``metadata.json`` records the single-seed command that makes
that folder from scratch (``navkit train ALGO --config C --seed k --out <out>/seed<k>``: the
same trainer call).

Executors:

* ``local`` (default): the seeds one after another in this process;
* ``ray``: one Ray task per seed on a Ray cluster (``--address``: ``auto``, ``HOST:6379`` or
  ``local`` for a private one), each task reserving the CPUs its run uses (:func:`cores_needed`, or
  ``--num-cpus``), so a node runs as many seeds at once as its CPUs hold. The tasks write
  into ``--out`` directly: every node must see that folder at the same path (one machine,
  or a shared file system); a task on a node that does not see it fails with a message
  saying so (a token file the driver writes, :data:`TOKEN_FILE`, is the test). A task whose
  worker or node dies is retried by Ray once (:data:`RAY_RETRIES`), resuming from the
  seed's last checkpoint.

Resume: started again with the same command, a seed whose ``final/metadata.json`` holds the
config the command asks for (same ``config_hash``, :func:`is_finished`) is skipped; any other
seed runs, and the trainer resumes it from its ``checkpoint/``. ``--no-resume`` runs every
seed from scratch.

At the end (and after every seed, so a killed command leaves it too) ``<out>/seeds.json``
holds one record per seed (:class:`SeedResult`: status, whether it resumed, the wall time
this command spent on it [s], the training's own env steps and wall time from its final
metadata), and a summary table is printed.
"""

from __future__ import annotations

import dataclasses
import json
import os
import secrets
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

from navkit import ray_local
from navkit.config import ConfigError, NavkitError
from navkit.ray_local import init_local_ray

SEEDS_FILE = "seeds.json"
"""The summary of a ``--seeds`` command, in ``--out``."""
TOKEN_FILE = ".seeds-token"
"""Written by the driver into ``--out``; a Ray task that reads another value (or none) runs
on a node that does not see the driver's folder."""
RAY_RETRIES = 1
"""Ray reruns of a seed whose worker process or node died (the rerun resumes from the
seed's checkpoint)."""
EXECUTORS = ("local", "ray")
LOCAL_ADDRESS = "local"
"""``--address local``: a private Ray cluster on this machine for this command only."""

Status = Literal["finished", "skipped", "failed"]


def parse_seeds(text: str) -> tuple[int, ...]:
    """``"0,1,2"`` -> ``(0, 1, 2)``; a malformed list, a negative or repeated seed is a
    :class:`ConfigError` naming ``--seeds``."""
    items = [s.strip() for s in text.split(",")]
    if not text.strip() or any(not s for s in items):
        raise ConfigError(f"--seeds {text!r}: expected a comma-separated list such as 0,1,2")
    seeds: list[int] = []
    for s in items:
        try:
            k = int(s)
        except ValueError:
            raise ConfigError(f"--seeds {text!r}: {s!r} is not an integer") from None
        if k < 0:
            raise ConfigError(f"--seeds {text!r}: seeds must be >= 0, got {k}")
        if k in seeds:
            raise ConfigError(f"--seeds {text!r}: seed {k} appears twice")
        seeds.append(k)
    return tuple(seeds)


def seed_folder(out: str | Path, seed: int) -> Path:
    """The run folder of ``seed`` under ``out``."""
    return Path(out) / f"seed{seed}"


def own_config(
    algo: str, config: str | None, seed: int, steps: int | None, init_from: str | None
) -> Any:
    """The resolved config of the run that writes ``<seed folder>/final`` (the config's own
    run, with ``--seed`` and ``--steps`` applied as :func:`navkit.learned.trainer.train`
    applies them); a bad config or ``--steps`` on a chain is a :class:`ConfigError`."""
    from navkit.learned.trainer import resolved_plan

    return resolved_plan(algo, config, seed, steps, init_from)[-1].config


def cores_needed(algo: str, config: str | None) -> int:
    """CPUs one seed's training keeps busy, the largest over the runs of its chain: one per
    environment worker process (``vec: subproc``; the learner waits while they step) or one
    for in-process environments, and at least ``torch_threads`` and ``update_threads``."""
    from navkit.learned.trainer import load_plan

    need = 1
    for lk in load_plan(config, algo):
        r = lk.config.run
        need = max(need, r.n_envs if r.vec == "subproc" else 1, r.torch_threads, r.update_threads)
    return need


def is_finished(folder: Path, cfg: Any) -> bool:
    """``folder/final`` holds a model trained with exactly ``cfg`` (its ``config_hash``)."""
    from navkit.learned.model_store import content_hash

    meta = folder / "final" / "metadata.json"
    if not meta.is_file():
        return False
    try:
        recorded = json.loads(meta.read_text()).get("config_hash")
    except (OSError, ValueError):
        return False
    return bool(recorded == content_hash(cfg.to_mapping()))


# -- one seed ---------------------------------------------------------------------------------


@dataclass(frozen=True)
class SeedJob:
    """Everything one seed's training needs (shipped to a Ray task by value)."""

    algo: str
    config: str | None
    """Bundled config name, or an absolute path to a YAML file."""
    seed: int
    out: str
    """The seed's run folder (absolute)."""
    command: str
    """The single-seed command recorded in the seed's model metadata."""
    steps: int | None = None
    init_from: str | None = None
    resume: bool = True
    progress: bool = False
    token: str | None = None
    """With the Ray executor: the contents of ``TOKEN_FILE`` in the seed folder's parent."""


@dataclass
class SeedResult:
    """What became of one seed."""

    seed: int
    status: Status
    folder: str
    resumed: bool = False
    """The run went on from a checkpoint of an earlier command."""
    wall_s: float = 0.0
    """Wall time this command spent on the seed [s] (0 when skipped)."""
    env_steps: int | None = None
    """Env steps of the seed's final model (its chain counted whole)."""
    train_wall_time_s: float | None = None
    """Training wall time of the seed's final model [s] (its chain whole, resumed segments
    included), from its metadata."""
    host: str = ""
    """The machine (and Ray node) that trained it."""
    error: str | None = None

    @classmethod
    def from_folder(cls, seed: int, folder: Path, status: Status, **kw: Any) -> SeedResult:
        res = cls(seed, status, str(folder), **kw)
        meta = folder / "final" / "metadata.json"
        if status != "failed" and meta.is_file():
            data = json.loads(meta.read_text())
            res.env_steps = data.get("env_steps")
            res.train_wall_time_s = data.get("wall_time_s")
        return res


def run_job(job: SeedJob) -> SeedResult:
    """Train one seed (:func:`navkit.learned.trainer.train`). A :class:`NavkitError` or an
    ``OSError`` of the training (a broken checkpoint, a full disk) is a ``failed`` result
    naming it, and the other seeds go on; any other exception propagates (with the Ray
    executor it fails that seed's task, recorded with the exception's last line)."""
    import socket

    from navkit.learned.trainer import train

    folder = Path(job.out)
    host = socket.gethostname() + _ray_node()
    t0 = time.perf_counter()
    if job.token is not None:
        token = folder.parent / TOKEN_FILE
        if not token.is_file() or token.read_text() != job.token:
            msg = (
                f"--out {folder.parent} is not the driver's folder on node {host}: every node "
                "needs --out at the same path (a shared file system; see docs/ray.md)"
            )
            return SeedResult(job.seed, "failed", job.out, host=host, error=msg)
    resumed = job.resume and (folder / "checkpoint" / "state.json").is_file()
    try:
        train(
            job.algo,
            job.config,
            folder,
            seed=job.seed,
            steps=job.steps,
            init_from=job.init_from,
            resume=job.resume,
            progress=job.progress,
            command=job.command,
        )
    except (NavkitError, OSError) as e:  # other exceptions are bugs: they propagate
        msg = f"{type(e).__name__}: {e}".strip().splitlines()[0]
        wall = time.perf_counter() - t0
        return SeedResult(job.seed, "failed", job.out, resumed, wall, host=host, error=msg)
    wall = time.perf_counter() - t0
    return SeedResult.from_folder(
        job.seed, folder, "finished", resumed=resumed, wall_s=wall, host=host
    )


def _ray_node() -> str:
    """`` (Ray node <id>)`` inside a Ray task, else ''."""
    import sys

    ray = sys.modules.get("ray")
    if ray is None or not ray.is_initialized():
        return ""
    return f" (Ray node {ray.get_runtime_context().get_node_id()[:8]})"


RunFn = Callable[[SeedJob], SeedResult]


# -- several seeds -----------------------------------------------------------------------------


def plan_jobs(
    algo: str,
    config: str | None,
    out: str | Path,
    seeds: Sequence[int],
    command_for: Callable[[int, Path], str],
    *,
    steps: int | None = None,
    init_from: str | None = None,
    resume: bool = True,
    progress: bool = False,
) -> tuple[list[SeedJob], list[SeedResult]]:
    """The seeds to train, and the results of those already finished (skipped; none with
    ``resume`` False). Checks the config (and ``--init-from``) first."""
    from navkit.learned.trainer import init_source

    if not seeds:
        raise ConfigError("--seeds: no seed given")
    cfgs = {k: own_config(algo, config, k, steps, init_from) for k in seeds}
    if init_from is not None:
        init_source(init_from, cfgs[seeds[0]])
    if config is not None and Path(config).is_file():
        config = str(Path(config).resolve())  # Ray workers run in another folder
    root = Path(out).resolve()
    jobs: list[SeedJob] = []
    done: list[SeedResult] = []
    for k in seeds:
        folder = seed_folder(root, k)
        if resume and is_finished(folder, cfgs[k]):
            done.append(SeedResult.from_folder(k, folder, "skipped"))
            continue
        jobs.append(
            SeedJob(
                algo,
                config,
                k,
                str(folder),
                command_for(k, seed_folder(out, k)),
                steps=steps,
                init_from=init_from,
                resume=resume,
                progress=progress,
            )
        )
    return jobs, done


def write_summary(
    out: Path, algo: str, config: str | None, results: Sequence[SeedResult], wall_s: float
) -> Path:
    """``out/seeds.json``: the command's wall time so far [s] and one record per seed, in
    seed order (written via a temp file)."""
    path = out / SEEDS_FILE
    data = {
        "algo": algo,
        "config": config,
        "wall_s": round(wall_s, 1),
        "seeds": [dataclasses.asdict(r) for r in sorted(results, key=lambda r: r.seed)],
    }
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(data, indent=1) + "\n")
    os.replace(tmp, path)
    return path


def summary_table(results: Sequence[SeedResult], wall_s: float) -> str:
    """The summary printed at the end: one line per seed, then the command's wall time."""
    lines = [f"{'seed':>6}  {'status':<9} {'wall [s]':>9} {'env steps':>10} {'train [s]':>10}"]
    for r in sorted(results, key=lambda r: r.seed):
        status = r.status + ("*" if r.resumed else "")
        steps = "-" if r.env_steps is None else str(r.env_steps)
        tw = "-" if r.train_wall_time_s is None else f"{r.train_wall_time_s:.1f}"
        line = f"{r.seed:>6}  {status:<9} {r.wall_s:>9.1f} {steps:>10} {tw:>10}"
        lines.append(line + (f"  {r.error}" if r.error else ""))
    n_ok = sum(r.status != "failed" for r in results)
    lines.append(
        f"{n_ok}/{len(results)} seeds finished in {wall_s:.1f} s (* resumed from a "
        "checkpoint; wall: this command; train: the model's whole training)"
    )
    return "\n".join(lines)


def run_seeds(
    algo: str,
    config: str | None,
    out: str | Path,
    seeds: Sequence[int],
    command_for: Callable[[int, Path], str],
    *,
    steps: int | None = None,
    init_from: str | None = None,
    resume: bool = True,
    progress: bool = True,
    executor: str = "local",
    address: str | None = None,
    num_cpus: int | None = None,
    run_fn: RunFn = run_job,
    ray_init: dict[str, Any] | None = None,
) -> list[SeedResult]:
    """Train every seed of ``seeds`` (see the module docstring); returns one result per
    seed. ``run_fn`` trains one seed (tests pass a stub); ``ray_init``: extra ``ray.init``
    arguments when this call starts the connection."""
    if executor not in EXECUTORS:
        raise ConfigError(f"--executor: unknown executor {executor!r}; known: {EXECUTORS}")
    if executor == "local" and (address is not None or num_cpus is not None):
        flag = "--address" if address is not None else "--num-cpus"
        raise ConfigError(f"{flag}: only used with --executor ray")
    if num_cpus is not None and num_cpus < 1:
        raise ConfigError(f"--num-cpus: must be >= 1, got {num_cpus}")
    t0 = time.perf_counter()
    jobs, results = plan_jobs(
        algo,
        config,
        out,
        seeds,
        command_for,
        steps=steps,
        init_from=init_from,
        resume=resume,
        progress=progress and executor == "local",
    )
    root = Path(out).resolve()
    cpus = num_cpus or cores_needed(algo, config)
    ray, owns = _connect(address, cpus, ray_init) if executor == "ray" and jobs else (None, False)
    root.mkdir(parents=True, exist_ok=True)
    for r in results:
        print(f"seed {r.seed}: finished earlier ({r.folder}), skipped", flush=True)

    def record(res: SeedResult) -> None:
        results.append(res)
        write_summary(root, algo, config, results, time.perf_counter() - t0)
        tail = f": {res.error}" if res.error else f" -> {res.folder}/final"
        print(f"seed {res.seed}: {res.status} in {res.wall_s:.1f} s{tail}", flush=True)

    try:
        if ray is None:
            for job in jobs:
                print(f"seed {job.seed}: training into {job.out}", flush=True)
                record(run_fn(job))
        else:
            token = secrets.token_hex(8)
            (root / TOKEN_FILE).write_text(token)
            _run_on_ray(
                ray, [dataclasses.replace(j, token=token) for j in jobs], cpus, run_fn, record
            )
    finally:
        if ray is not None and owns:
            ray.shutdown()
    wall = time.perf_counter() - t0
    write_summary(root, algo, config, results, wall)
    print(summary_table(results, wall), flush=True)
    return sorted(results, key=lambda r: r.seed)


class RayConnectionError(NavkitError):
    """``--executor ray`` cannot start: ray not installed, no cluster at ``--address``, or no
    node large enough for one seed's task."""


def check_reachable(address: str, timeout_s: float = 5.0) -> None:
    """:func:`navkit.ray_local.check_reachable` raising :class:`RayConnectionError`."""
    ray_local.check_reachable(address, timeout_s, RayConnectionError)


def _connect(address: str | None, cpus: int, ray_init: dict[str, Any] | None) -> tuple[Any, bool]:
    """Connect to the cluster of ``--address`` (``auto`` by default; ``local``: a private
    one on this machine; an existing connection of this process is used as it is) and check
    that some node has ``cpus`` CPUs for one seed's task. True with the module if this call
    made the connection."""
    try:
        import ray
    except ImportError:
        raise RayConnectionError(
            "--executor ray needs the optional dependency ray: pip install 'navkit[ray]'"
        ) from None
    owns = not ray.is_initialized()
    if owns:
        import logging

        kwargs: dict[str, Any] = {"logging_level": logging.WARNING, **(ray_init or {})}
        addr = address or "auto"
        if addr == LOCAL_ADDRESS:
            init_local_ray(max(cpus, os.cpu_count() or 1), **kwargs)
        else:
            check_reachable(addr)
            try:
                ray.init(address=addr, **kwargs)
            except ConnectionError as e:
                raise RayConnectionError(
                    f"--address {addr}: no Ray cluster to connect to ({e}); start one with "
                    "`ray start --head` (see docs/ray.md) or use --address local"
                ) from None
    alive = [n for n in ray.nodes() if n.get("Alive")]
    biggest = max((float(n["Resources"].get("CPU", 0)) for n in alive), default=0.0)
    if biggest < cpus:
        if owns:
            ray.shutdown()
        raise RayConnectionError(
            f"--num-cpus: a seed's task needs {cpus} CPUs and the largest node of the Ray "
            f"cluster has {biggest:g}; pass a smaller --num-cpus or add a larger node"
        )
    return ray, owns


def _last_line(text: str) -> str:
    lines = [ln.strip() for ln in text.strip().splitlines() if ln.strip()]
    return lines[-1] if lines else ""


def _run_on_ray(
    ray: Any,
    jobs: Sequence[SeedJob],
    cpus: int,
    run_fn: RunFn,
    record: Callable[[SeedResult], None],
) -> None:
    """One task per seed with ``cpus`` CPUs each; record each result as its task ends."""
    remote = ray.remote(run_fn).options(num_cpus=cpus, max_retries=RAY_RETRIES)
    pending = {remote.remote(job): job for job in jobs}
    for job in jobs:
        print(f"seed {job.seed}: submitted ({cpus} CPUs) -> {job.out}", flush=True)
    try:
        while pending:
            ready, _ = ray.wait(list(pending), num_returns=1)
            for ref in ready:
                job = pending.pop(ref)
                try:
                    res = ray.get(ref)
                except ray.exceptions.RayTaskError as e:  # the training raised
                    msg = f"the task raised: {_last_line(str(e))}"
                    res = SeedResult.from_folder(job.seed, Path(job.out), "failed", error=msg)
                except ray.exceptions.RayError as e:  # worker or node lost, retries spent
                    msg = f"the Ray task was lost: {_last_line(str(e))}"
                    res = SeedResult.from_folder(job.seed, Path(job.out), "failed", error=msg)
                record(res)
    finally:
        for ref in pending:
            try:
                ray.cancel(ref, force=True)
            except Exception:  # already finished or its node is gone
                pass


__all__ = [
    "EXECUTORS",
    "SEEDS_FILE",
    "RayConnectionError",
    "SeedJob",
    "SeedResult",
    "check_reachable",
    "cores_needed",
    "is_finished",
    "own_config",
    "parse_seeds",
    "plan_jobs",
    "run_job",
    "run_seeds",
    "seed_folder",
    "summary_table",
]
