"""Run the harness's episodes as Ray tasks on a Ray cluster (``--executor ray``).

:class:`RayExecutor` implements the harness's :class:`~navkit.evaluation.harness.Executor`
protocol. The driver (the process that owns the episode store) connects to a Ray cluster
(``address="auto"``: the cluster in ``RAY_ADDRESS`` or the one ``ray start`` left on this
machine; ``"HOST:6379"``: that head node; ``None``: a throw-away single-machine cluster for
tests and benchmarks) and

1. ships the episode runner (planner specs and options live in the run keys) and the bytes
   of every file the run names, checkpoints given as planner options and scenario YAML files
   that exist on the driver, to the object store **once** (``ray.put``); a worker writes
   them to a content-addressed cache folder on its node and runs with those paths, so
   worker nodes need the same navkit install but not the driver's files;
2. groups episodes into tasks: a task holds consecutive manifest episodes whose estimated
   cost (median wall time of that planner's recent episodes) adds up to about
   ``target_task_s`` (2 s), at most ``max_task_episodes`` and at most the remaining work
   divided by ``tasks_per_cpu`` x cluster CPUs so the tail of the run stays balanced; a
   planner with no finished episode yet gets one-episode tasks until it has one. Ray's
   cost per task is a few ms (``benchmarks/bench_ray.py``), so 2 s tasks keep scheduling
   overhead well under 1 % while a lost task wastes at most ~2 s of one CPU;
3. runs every task as a Ray *streaming generator* that yields each episode's
   :class:`~navkit.evaluation.store.EpisodeResult` the moment it finishes (the same
   :func:`~navkit.evaluation.harness.execute` call, hence the same records, as the local
   executor); the driver writes each one to the store as it arrives;
4. keeps ``tasks_per_cpu`` tasks per cluster CPU in flight (one running, one queued, so a
   worker never waits for the driver), re-reading the cluster size every 10 s so nodes
   that join or leave change the parallelism.

Lost work: Ray's own task retries are off (``max_retries=0``) because a retried generator
would replay episodes already stored. When a task dies with its worker or node
(:class:`ray.exceptions.WorkerCrashedError`, ``NodeDiedError``, ``OutOfMemoryError``, a lost
result object, ...), the episodes it had already yielded are stored and the rest are
requeued. Episodes of one task run in order, so the first unreturned episode is the one that
was running: it is retried alone, in a task of its own, up to ``max_retries`` times and then
stored with outcome ``error`` and :data:`~navkit.evaluation.harness.WORKER_DIED` (as the
local executor does for an episode that kills its worker twice); the others are requeued
without penalty. Each result is recorded at most once (the driver tracks delivered keys, and
the store's primary key would refuse a second copy); a driver restarted after a crash
resumes through the harness, which skips every stored episode.

A task that raises inside Ray rather than in an episode (navkit missing or a different
version on a node, a runtime environment that cannot be set up) stops the run with
:class:`RayExecutorError`: that is a broken cluster, not a result to store.
"""

from __future__ import annotations

import hashlib
import logging
import math
import os
import statistics
import tempfile
import time
from collections import deque
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from navkit.evaluation.harness import (
    WORKER_DIED,
    EpisodeRunner,
    HarnessSummary,
    LocalExecutor,
    PlannerRun,
    RecordFn,
    execute,
)
from navkit.evaluation.store import ERROR_OUTCOME, EpisodeResult, RobotResult, RunKey

from navkit import ray_local
from navkit.config import ConfigError, NavkitError
from navkit.ray_local import init_local_ray

EXECUTORS = ("local", "ray")
"""Values of ``--executor``."""

LOCAL_ADDRESS = "local"
"""``--address local``: start a throw-away Ray cluster on this machine for this run only."""

_THREAD_ENV = {
    "OMP_NUM_THREADS": "1",
    "MKL_NUM_THREADS": "1",
    "OPENBLAS_NUM_THREADS": "1",
    "NUMEXPR_NUM_THREADS": "1",
}
"""One BLAS/OpenMP thread per task process, set in the task as the local executor's worker
initializer does (Ray itself sets ``OMP_NUM_THREADS=1`` for one-CPU tasks). Not passed as a
task ``runtime_env``: a runtime environment of its own makes Ray start fresh worker processes
instead of reusing its prestarted ones (3.2 s instead of 8.4 s for the first 60 episodes
here)."""

_CPU_REFRESH_S = 10.0
"""Seconds between re-reads of the cluster's CPU count."""

_WAIT_S = 1.0
"""Longest ``ray.wait`` before the driver looks at the cluster again [s]."""

_SHIP_LIMIT_BYTES = 2 << 30
"""Refuse to ship more than 2 GiB of files through the object store."""


class RayExecutorError(NavkitError):
    """The Ray executor cannot run: ray not installed, no cluster at the address, or a
    cluster that cannot run navkit's tasks."""


def import_ray() -> Any:
    """``import ray``, or a :class:`RayExecutorError` saying how to install it."""
    try:
        import ray
    except ImportError:
        raise RayExecutorError(
            "--executor ray needs the optional dependency ray: pip install 'navkit[ray]'"
        ) from None
    return ray


# -- files shipped through the object store --------------------------------------------------


@dataclass(frozen=True)
class ShippedPath:
    """A file or folder the run names on the driver, carried to the workers by value."""

    source: str
    """The path exactly as it appears in the planner spec or scenario name."""
    digest: str
    """SHA-256 over the relative names and bytes of its files (the cache folder's name)."""
    is_dir: bool
    files: tuple[tuple[str, bytes], ...]
    """``(relative path, bytes)``; a single file has one entry named by its base name."""

    @property
    def size(self) -> int:
        return sum(len(b) for _, b in self.files)


def _read_path(source: str) -> ShippedPath:
    p = Path(source)
    if p.is_dir():
        files = tuple(
            (f.relative_to(p).as_posix(), f.read_bytes())
            for f in sorted(p.rglob("*"))
            if f.is_file()
        )
        is_dir = True
    else:
        files = ((p.name, p.read_bytes()),)
        is_dir = False
    h = hashlib.sha256()
    for rel, data in files:
        h.update(rel.encode() + b"\0" + len(data).to_bytes(8, "little") + data)
    return ShippedPath(source, h.hexdigest()[:32], is_dir, files)


def _spec_paths(spec: str) -> list[str]:
    """Option values of a planner/follower spec that name an existing file or folder."""
    from navkit.registry import parse_spec

    _, opts = parse_spec(spec)
    return [v for v in opts.values() if v and os.path.exists(v)]


def _scenario_path(name: str) -> str | None:
    from navkit.scenarios import VARIANT_SEP

    base = name.partition(VARIANT_SEP)[0]
    return base if os.path.exists(base) else None


def collect_shipped(keys: Sequence[RunKey]) -> dict[str, ShippedPath]:
    """Every file or folder named by the planner/follower options or scenario names of
    ``keys`` that exists on this machine, read into memory (keyed by the name as written).

    Raises :class:`RayExecutorError` if they add up to more than 2 GiB."""
    names: dict[str, None] = {}
    for spec in dict.fromkeys(s for k in keys for s in (k.planner, k.follower)):
        if spec != "none":
            names.update(dict.fromkeys(_spec_paths(spec)))
    for scen in dict.fromkeys(k.scenario for k in keys):
        p = _scenario_path(scen)
        if p is not None:
            names[p] = None
    shipped = {n: _read_path(n) for n in names}
    total = sum(s.size for s in shipped.values())
    if total > _SHIP_LIMIT_BYTES:
        raise RayExecutorError(
            f"the files this run names add up to {total / 2**20:.0f} MiB, more than the "
            f"{_SHIP_LIMIT_BYTES >> 20} MiB the Ray executor ships: " + ", ".join(sorted(shipped))
        )
    return shipped


def materialize(shipped: Mapping[str, ShippedPath], root: Path | None = None) -> dict[str, str]:
    """Write each shipped path to ``root/<digest>/<name>`` (default: the system temp folder
    ``navkit-ray-files``) unless it is already there, and map each source to it.

    Writes go to a private folder renamed into place, so concurrent tasks on one node never
    see a half-written file."""
    base = root or Path(tempfile.gettempdir()) / "navkit-ray-files"
    out: dict[str, str] = {}
    for source, sp in shipped.items():
        name = Path(source).name or "data"
        final = base / sp.digest
        if not final.exists():
            base.mkdir(parents=True, exist_ok=True)
            tmp = Path(tempfile.mkdtemp(prefix=f".{sp.digest}.", dir=base))
            for rel, data in sp.files:
                dest = tmp / name / rel if sp.is_dir else tmp / name
                dest.parent.mkdir(parents=True, exist_ok=True)
                dest.write_bytes(data)
            try:
                os.rename(tmp, final)
            except OSError:  # another task won the race; its copy is identical
                import shutil

                shutil.rmtree(tmp, ignore_errors=True)
        out[source] = str(final / name)
    return out


def _rewrite_spec(spec: str, mapping: Mapping[str, str]) -> str:
    from navkit.registry import parse_spec

    pid, opts = parse_spec(spec)
    if not any(v in mapping for v in opts.values()):
        return spec
    return pid + ":" + ",".join(f"{k}={mapping.get(v, v)}" for k, v in opts.items())


def rewrite_key(key: RunKey, mapping: Mapping[str, str]) -> RunKey:
    """``key`` with every shipped path in its planner/follower options and scenario name
    replaced by the worker's local copy."""
    from navkit.scenarios import VARIANT_SEP

    if not mapping:
        return key
    base, sep, rest = key.scenario.partition(VARIANT_SEP)
    return RunKey(
        _rewrite_spec(key.planner, mapping),
        key.follower if key.follower == "none" else _rewrite_spec(key.follower, mapping),
        mapping.get(base, base) + sep + rest,
        key.seed,
        key.episode,
    )


# -- the task ---------------------------------------------------------------------------------


def run_task(
    runner: EpisodeRunner, shipped: Mapping[str, ShippedPath], keys: Sequence[RunKey]
) -> Iterator[EpisodeResult]:
    """Body of one Ray task: run ``keys`` in order, yielding each episode's result as soon
    as it finishes (with the driver's key, whatever local paths the worker used)."""
    for var, val in _THREAD_ENV.items():
        os.environ[var] = val
    mapping = materialize(shipped) if shipped else {}
    for key in keys:
        res = execute(runner, rewrite_key(key, mapping))
        res.key = key
        yield res


# -- the executor -----------------------------------------------------------------------------


@dataclass
class _Item:
    key: RunKey
    run: PlannerRun
    crashes: int = 0


@dataclass
class _Task:
    items: list[_Item]
    delivered: int = 0


def _failed_result(runner: EpisodeRunner, key: RunKey, error: str) -> EpisodeResult:
    """The record of an episode that never finished (same shape as the local executor's)."""
    try:
        n = max(1, int(runner.robot_count(key)))
    except Exception:
        n = 1
    robots = [RobotResult(i, ERROR_OUTCOME, False, {}, error=error) for i in range(n)]
    return EpisodeResult(key, robots, 0.0, error=error)


def check_reachable(address: str, timeout_s: float = 5.0) -> None:
    """:func:`navkit.ray_local.check_reachable` raising :class:`RayExecutorError`."""
    ray_local.check_reachable(address, timeout_s, RayExecutorError)


@dataclass(frozen=True)
class RayExecutor:
    """Episodes as Ray tasks on a Ray cluster (see the module docstring).

    ``address``: ``"auto"`` (default: ``RAY_ADDRESS`` or the cluster ``ray start`` runs on
    this machine), ``"HOST:PORT"`` of a head node, ``"ray://HOST:10001"`` (Ray Client), or
    ``None`` to start a private single-machine cluster with ``workers`` CPUs for this run.
    If this process is already connected (``ray.init`` was called), that connection is used
    and left open; a connection the executor made is closed when the run ends unless
    ``keep_connected`` (then the next run reuses it and the job's warm worker processes, and
    Ray closes it when the process exits).
    """

    address: str | None = "auto"
    target_task_s: float = 2.0
    """Wall time [s] of episodes grouped into one task."""
    max_task_episodes: int = 64
    max_retries: int = 3
    """Reruns of an episode whose worker or node died while running it."""
    tasks_per_cpu: int = 2
    max_cpus: int | None = None
    """At most this many tasks run at once (default: every CPU of the cluster)."""
    ship_files: bool = True
    """Ship files named by planner options and scenario names (see :func:`collect_shipped`)."""
    keep_connected: bool = False
    """Leave a connection this executor made open after ``run`` (command-line use: the
    experiments of ``make reports`` then share one Ray job and its warm workers)."""
    init_kwargs: Mapping[str, Any] = field(default_factory=dict, hash=False)
    """Extra :func:`ray.init` arguments (e.g. ``_temp_dir``, ``runtime_env``)."""

    def __post_init__(self) -> None:
        if not (self.target_task_s > 0 and math.isfinite(self.target_task_s)):
            raise ConfigError(f"target_task_s: must be > 0, got {self.target_task_s}")
        for name in ("max_task_episodes", "tasks_per_cpu"):
            if getattr(self, name) < 1:
                raise ConfigError(f"{name}: must be >= 1, got {getattr(self, name)}")
        if self.max_retries < 0:
            raise ConfigError(f"max_retries: must be >= 0, got {self.max_retries}")
        if self.max_cpus is not None and self.max_cpus < 1:
            raise ConfigError(f"max_cpus: must be >= 1, got {self.max_cpus}")
        if self.address is not None and not self.address.strip():
            raise ConfigError("address: empty; use 'auto', HOST:PORT or 'local'")

    # -- connection ------------------------------------------------------------------------
    def connect(self, workers: int) -> bool:
        """Connect to (or start) the cluster; True if this call made the connection."""
        ray = import_ray()
        if ray.is_initialized():
            return False
        kwargs: dict[str, Any] = {"logging_level": logging.WARNING, **self.init_kwargs}
        if self.address is None:
            init_local_ray(kwargs.pop("num_cpus", max(1, workers)), **kwargs)
            return True
        check_reachable(self.address)
        try:
            ray.init(address=self.address, **kwargs)
        except ConnectionError as e:
            raise RayExecutorError(
                f"--address {self.address}: no Ray cluster to connect to ({e}); start one "
                "with `ray start --head` (see docs/ray.md) or use --address local"
            ) from None
        return True

    def cluster_cpus(self) -> int:
        """Tasks that may run at once: the cluster's CPUs, capped by ``max_cpus``."""
        ray = import_ray()
        n = int(ray.cluster_resources().get("CPU", 0))
        if n < 1:
            raise RayExecutorError("the Ray cluster has no CPUs to run episodes on")
        return n if self.max_cpus is None else min(n, self.max_cpus)

    # -- Executor protocol -----------------------------------------------------------------
    def run(
        self,
        todo: list[tuple[RunKey, PlannerRun]],
        runner: EpisodeRunner,
        record: RecordFn,
        summary: HarnessSummary,
        workers: int,
    ) -> None:
        """Run every ``todo`` episode on the cluster, calling ``record`` as each finishes."""
        ray = import_ray()
        owns = self.connect(workers)
        try:
            _Driver(self, ray, runner, record, summary).run(todo)
        finally:
            if owns and not self.keep_connected:
                ray.shutdown()


class _Driver:
    """One run's bookkeeping: queue, tasks in flight, cost estimates."""

    def __init__(
        self,
        ex: RayExecutor,
        ray: Any,
        runner: EpisodeRunner,
        record: RecordFn,
        summary: HarnessSummary,
    ) -> None:
        self.ex, self.ray, self.runner = ex, ray, runner
        self.record_fn, self.summary = record, summary
        self.queue: deque[_Item] = deque()
        self.isolate: set[RunKey] = set()
        self.inflight: dict[Any, _Task] = {}
        self.walls: dict[str, deque[float]] = {}
        self.recorded: set[RunKey] = set()
        self.tasks_submitted = 0

    # -- cost model --------------------------------------------------------------------------
    def _estimate(self, planner: str) -> float | None:
        w = self.walls.get(planner)
        return statistics.median(w) if w else None

    def take_chunk(self, cpus: int) -> list[_Item]:
        """Pop the next task's episodes off the queue (see the module docstring)."""
        first = self.queue.popleft()
        chunk = [first]
        est = self._estimate(first.run.planner)
        if first.key in self.isolate or est is None:
            return chunk
        cap = min(
            self.ex.max_task_episodes,
            max(1, math.ceil((len(self.queue) + 1) / (cpus * self.ex.tasks_per_cpu))),
        )
        total, limit = est, self.ex.target_task_s * (1 + 1e-9)  # 20 x 0.1 s fits 2 s
        while self.queue and len(chunk) < cap:
            nxt = self.queue[0]
            e = self._estimate(nxt.run.planner)
            if nxt.key in self.isolate or e is None or total + e > limit:
                break
            chunk.append(self.queue.popleft())
            total += e
        return chunk

    # -- results -----------------------------------------------------------------------------
    def _record(self, res: EpisodeResult, item: _Item) -> None:
        if item.key in self.recorded:  # cannot happen: a result is taken once per slot
            raise RayExecutorError(f"episode {item.key} returned twice")
        self.recorded.add(item.key)
        self.isolate.discard(item.key)
        self.record_fn(res, item.run)
        if res.error is None:
            self.walls.setdefault(item.run.planner, deque(maxlen=32)).append(res.wall_s)

    def _lost(self, task: _Task, err: BaseException) -> None:
        """A task died: requeue its unreturned episodes; the running one is the suspect."""
        self.summary.worker_crashes += 1
        rest = task.items[task.delivered :]
        if not rest:
            return
        suspect, others = rest[0], rest[1:]
        for it in reversed(others):
            self.queue.appendleft(it)
        suspect.crashes += 1
        if suspect.crashes > self.ex.max_retries:
            msg = f"{WORKER_DIED}; ran {suspect.crashes} times on Ray, last: {err}"
            self._record(_failed_result(self.runner, suspect.key, msg), suspect)
        else:
            self.isolate.add(suspect.key)
            self.queue.appendleft(suspect)

    def _drain(self, gen: Any) -> None:
        """Take every result ``gen`` has ready (at least one: ``ray.wait`` said so)."""
        ray = self.ray
        task = self.inflight[gen]
        while True:
            try:
                ref = next(gen)
            except StopIteration:
                del self.inflight[gen]
                if task.delivered < len(task.items):
                    self._lost(task, RuntimeError("the task ended before its last episode"))
                return
            try:
                res = ray.get(ref)
            except (
                ray.exceptions.RayTaskError,
                ray.exceptions.RuntimeEnvSetupError,
                ray.exceptions.TaskUnschedulableError,
            ) as e:
                raise RayExecutorError(
                    f"a Ray task failed outside any episode (is the same navkit installed on "
                    f"every node?): {e}"
                ) from None
            except ray.exceptions.RayError as e:
                del self.inflight[gen]
                self._lost(task, e)
                return
            item = task.items[task.delivered]
            if res.key != item.key:
                raise RayExecutorError(f"task returned {res.key} where {item.key} was due")
            task.delivered += 1
            self._record(res, item)
            if task.delivered == len(task.items):
                del self.inflight[gen]
                return
            more, _ = ray.wait([gen], num_returns=1, timeout=0)
            if not more:
                return

    # -- main loop ---------------------------------------------------------------------------
    def run(self, todo: Sequence[tuple[RunKey, PlannerRun]]) -> None:
        ray = self.ray
        self.queue.extend(_Item(k, r) for k, r in todo)
        shipped = collect_shipped([k for k, _ in todo]) if self.ex.ship_files else {}
        runner_ref = ray.put(self.runner)
        shipped_ref = ray.put(shipped)
        remote = ray.remote(run_task).options(
            num_cpus=1,
            max_retries=0,
            retry_exceptions=False,
            num_returns="streaming",
        )
        cpus, t_cpus = self.ex.cluster_cpus(), time.monotonic()
        try:
            while self.queue or self.inflight:
                if time.monotonic() - t_cpus > _CPU_REFRESH_S:
                    cpus, t_cpus = self.ex.cluster_cpus(), time.monotonic()
                while self.queue and len(self.inflight) < cpus * self.ex.tasks_per_cpu:
                    chunk = self.take_chunk(cpus)
                    gen = remote.remote(runner_ref, shipped_ref, [it.key for it in chunk])
                    self.inflight[gen] = _Task(chunk)
                    self.tasks_submitted += 1
                if not self.inflight:
                    continue
                ready, _ = ray.wait(list(self.inflight), num_returns=1, timeout=_WAIT_S)
                for gen in ready:
                    if gen in self.inflight:
                        self._drain(gen)
        finally:
            for gen in self.inflight:
                try:
                    ray.cancel(gen, force=True)
                except Exception:  # already finished or its node is gone
                    pass


# -- command-line glue --------------------------------------------------------------------------


def add_executor_options(parser: Any) -> None:
    """Add ``--executor local|ray`` and ``--address`` to an argparse parser."""
    parser.add_argument(
        "--executor",
        default="local",
        choices=EXECUTORS,
        help="where episodes run: local worker processes (default) or a Ray cluster",
    )
    parser.add_argument(
        "--address",
        default=None,
        help="with --executor ray: the cluster, 'auto' (default: RAY_ADDRESS or the cluster "
        "`ray start` runs on this machine), HOST:6379, or 'local' for a private one",
    )


def make_executor(
    kind: str, address: str | None = None, workers: int | None = None
) -> LocalExecutor | RayExecutor:
    """The executor of ``--executor kind --address address``. With ``ray``, ``workers``
    (an explicit ``--workers``) caps the tasks running at once, and the connection stays
    open for the process's later runs; ``--address`` is refused with the local executor."""
    if kind == "local":
        if address is not None:
            raise ConfigError("--address: only used with --executor ray")
        return LocalExecutor()
    if kind == "ray":
        if workers == 0:
            raise ConfigError(
                "--workers 0 runs episodes in this process; it cannot be combined with "
                "--executor ray (leave --workers out to use every CPU of the cluster)"
            )
        import_ray()
        addr: str | None = address or "auto"
        if addr == LOCAL_ADDRESS:
            addr = None
        return RayExecutor(address=addr, max_cpus=workers if workers else None, keep_connected=True)
    raise ConfigError(f"--executor: unknown executor {kind!r}; known executors are {EXECUTORS}")
