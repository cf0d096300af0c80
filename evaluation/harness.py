"""Run an episode manifest over several planners in parallel worker processes, resumably.

Work unit: one :class:`~navkit.evaluation.store.RunKey` (planner, follower, scenario, seed,
episode). The parent process

1. skips every key already in the store with the same content identity and no error
   (resume; :func:`plan_work`); a key stored with another identity (an edited scene file,
   another planner configuration or checkpoint, changed code) or as an error is rerun and
   its old rows are replaced, and the summary says why (``reruns``),
2. hands the rest to a :class:`concurrent.futures.ProcessPoolExecutor` (``forkserver``
   start method where available, else ``spawn``; never ``fork``, which is unsafe with
   torch's and OpenMP's threads), keeping exactly ``workers`` episodes in flight so the
   episodes a crash interrupts are known,
3. appends each finished episode to the store in its own transaction as it arrives, and
4. shows a tqdm bar (episodes done of the total, rate, time left, failures).

Failures: an exception anywhere in an episode (planner construction, scenario, simulation,
metrics) is caught in the worker; the episode is stored with outcome ``error`` and its
traceback, and the run goes on (``run_episode`` itself already turns a planner that raises
mid-episode into a ``planner_error`` outcome). A worker process that *dies* (segfault,
``os._exit``, out of memory) breaks the pool: the episodes then in flight are re-run one at a
time in a fresh single-worker pool, so the innocent ones complete and the one that kills
its worker again is stored as failed with "worker process died"; the pool is then rebuilt
and the run goes on.

The work itself is an injected :class:`EpisodeRunner` (a picklable object with ``run(key)``
and ``robot_count(key)``); :class:`CoreRunner` runs navkit's simulator. Workers are fed
module-level callables only, so this module is safe under ``spawn`` and ``forkserver``.
"""

from __future__ import annotations

import math
import multiprocessing
import os
import sys
import time
import traceback
from collections import deque
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
from navkit.evaluation.manifest import Manifest
from navkit.evaluation.provenance import Provenance
from navkit.evaluation.store import (
    ERROR_OUTCOME,
    EpisodeIdentity,
    EpisodeResult,
    EpisodeStore,
    RobotResult,
    RunKey,
    StoredEpisode,
)

from navkit.config import ConfigError

WORKER_DIED = "worker process died while running this episode (segfault, os._exit or OOM)"

_THREAD_ENV = ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS", "NUMEXPR_NUM_THREADS")


RecordFn = Callable[[EpisodeResult, "PlannerRun"], None]


class Executor(Protocol):
    """Where episodes run. :class:`LocalExecutor` (worker processes) is the default; other
    executors (e.g. a Ray cluster) implement the same method."""

    def run(
        self,
        todo: list[tuple[RunKey, PlannerRun]],
        runner: EpisodeRunner,
        record: RecordFn,
        summary: HarnessSummary,
        workers: int,
    ) -> None:
        """Run every ``todo`` episode and call ``record(result, run)`` (in this process,
        which owns the store) as each one finishes; count crashes in ``summary``."""
        ...


class EpisodeRunner(Protocol):
    """Runs one episode in a worker process. Must be picklable (a module-level class)."""

    def run(self, key: RunKey) -> list[RobotResult]:
        """Run ``key`` and return one result per robot of the scenario."""
        ...

    def robot_count(self, key: RunKey) -> int:
        """Number of robots of ``key``'s scenario (rows to store if ``run`` raised)."""
        ...


@dataclass(frozen=True)
class CoreRunner:
    """Runs an episode with navkit's core: ``make_scenario`` -> ``make_planner`` /
    ``make_follower`` -> ``run_episode`` -> ``episode_metrics`` per robot.

    A fresh planner and follower are built for every episode, so no state (warm starts,
    random generators) leaks between episodes and a result does not depend on which worker
    ran which episodes before it. ``follower == "none"`` (command planners) passes no
    follower.
    """

    stop_on_collision: bool = True

    preload: tuple[str, ...] = ("navkit.sim", "navkit.metrics", "navkit.registry")
    """Modules the forkserver imports once, so each worker starts with them loaded."""

    def _scenario(self, key: RunKey) -> Any:
        from navkit.scenarios import resolve_scenario

        return resolve_scenario(key.scenario, key.seed)

    def run(self, key: RunKey) -> list[RobotResult]:
        from navkit.metrics import episode_metrics
        from navkit.registry import make_follower, make_planner
        from navkit.sim import run_episode

        scenario = self._scenario(key)
        planner = make_planner(key.planner)
        follower = None if key.follower == "none" else make_follower(key.follower)
        episodes = run_episode(
            scenario,
            planner,
            follower,
            key.seed,
            stop_on_collision=self.stop_on_collision,
            planner_id=key.planner,
            follower_id=None if follower is None else key.follower,
            record_scene=False,
        )
        out = []
        for ep in episodes:
            m = dict(episode_metrics(ep))
            out.append(
                RobotResult(
                    robot=int(ep.robot_index),
                    outcome=ep.outcome.value,
                    success=bool(ep.success),
                    metrics=m,
                    latencies=np.asarray(ep.plan_latencies, dtype=np.float32),
                    error=ep.error,
                )
            )
        return out

    def robot_count(self, key: RunKey) -> int:
        return len(self._scenario(key).robots)


@dataclass(frozen=True)
class PlannerRun:
    """One planner of a comparison: canonical spec, follower id and provenance."""

    planner: str
    follower: str
    provenance: Provenance


@dataclass
class HarnessSummary:
    """What :func:`run_harness` did."""

    total: int
    """Episodes in manifest x planners."""
    skipped: int
    """Already in the store (resumed)."""
    ran: int
    failed: int
    """Of ``ran``: episodes with an error recorded (the episode raised, its worker died, or
    the planner raised or gave a non-finite command inside ``run_episode``)."""
    wall_s: float
    worker_crashes: int = 0
    interrupted: bool = False
    episode_wall_s: dict[str, list[float]] = field(default_factory=dict)
    """Planner -> wall time [s] of each episode it ran (for episodes/s per worker)."""
    reruns: dict[str, int] = field(default_factory=dict)
    """Why stored episodes were run again -> how many (e.g. ``"scene file a.yaml changed"``)."""
    workers_used: int = 0
    """Worker processes started by the local executor (0: in this process or none needed)."""


def default_workers() -> int:
    """All cores this process may use."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


def default_start_method() -> str:
    return "forkserver" if "forkserver" in multiprocessing.get_all_start_methods() else "spawn"


def _init_worker() -> None:
    """Worker initializer: one thread per worker for BLAS/OpenMP/torch (the pool is the
    parallelism; oversubscribing 2 cores with 2 x N threads only slows everyone)."""
    for var in _THREAD_ENV:
        os.environ[var] = "1"
    if "torch" in sys.modules:
        sys.modules["torch"].set_num_threads(1)


def _failed_result(runner: EpisodeRunner, key: RunKey, error: str, wall_s: float) -> EpisodeResult:
    try:
        n = max(1, int(runner.robot_count(key)))
    except Exception:
        n = 1
    robots = [RobotResult(i, ERROR_OUTCOME, False, {}, error=error) for i in range(n)]
    return EpisodeResult(key, robots, wall_s, error=error)


def execute(runner: EpisodeRunner, key: RunKey) -> EpisodeResult:
    """Run one episode, turning any exception (SystemExit included) into a failed result.

    KeyboardInterrupt propagates (the user stops the run)."""
    t0 = time.perf_counter()
    try:
        if "torch" in sys.modules:
            sys.modules["torch"].set_num_threads(1)
        robots = runner.run(key)
        if not robots:
            raise RuntimeError("the episode produced no robot results")
        return EpisodeResult(key, list(robots), time.perf_counter() - t0)
    except (Exception, SystemExit):
        return _failed_result(runner, key, traceback.format_exc(), time.perf_counter() - t0)


class _Progress:
    """tqdm bar if enabled, else nothing."""

    def __init__(self, enabled: bool, total: int, initial: int, desc: str) -> None:
        self.bar: Any = None
        if enabled:
            from tqdm import tqdm

            self.bar = tqdm(
                total=total,
                initial=initial,
                desc=desc,
                unit="ep",
                dynamic_ncols=True,
                smoothing=0.05,
                file=sys.stderr,
            )

    def update(self, failed: int) -> None:
        if self.bar is not None:
            self.bar.set_postfix(failed=failed, refresh=False)
            self.bar.update(1)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


@dataclass
class WorkPlan:
    """What :func:`plan_work` found: the keys to run, the keys reused, why others rerun."""

    todo: list[tuple[RunKey, PlannerRun]]
    """Keys to run, in manifest order with planners interleaved."""
    done: int
    """Keys whose stored episode is current (same identity, not an error)."""
    identities: dict[RunKey, EpisodeIdentity]
    """The current identity of every key of the manifest x planners."""
    stale: dict[RunKey, str]
    """Keys of ``todo`` that have stored rows (stale or error) -> why they rerun."""

    def reasons(self) -> dict[str, int]:
        out: dict[str, int] = {}
        for why in self.stale.values():
            out[why] = out.get(why, 0) + 1
        return out


def _scene_label(scenario: str) -> str:
    from navkit.evaluation.manifest import scene_source

    src = scene_source(scenario)
    return f"scene file {src} changed" if src is not None else f"scene {scenario} changed"


def rerun_reason(run: PlannerRun, scenario: str, old: StoredEpisode, new: EpisodeIdentity) -> str:
    """Why the stored episode ``old`` is not the current one (``new``), in words."""
    if old.identity is None:
        return "stored before content identity (store schema 1)"
    why = []
    if old.scene_hash != new.scene_hash:
        why.append(_scene_label(scenario))
    if old.config_hash != new.config_hash:
        why.append(f"{run.planner} configuration or checkpoint changed")
    if old.code_hash != new.code_hash:
        why.append(f"navkit code or dependencies running {run.planner} changed")
    if why:
        return "; ".join(why)
    if old.error:
        return "an earlier attempt ended in an error"
    return "stored identity differs"  # pragma: no cover - the parts make the identity


def plan_work(
    manifest: Manifest,
    runs: Sequence[PlannerRun],
    store: EpisodeStore,
    runner: EpisodeRunner | None = None,
) -> WorkPlan:
    """Compare every (manifest entry x planner) key with the store.

    The scene hash comes from ``runner.scene_hash(scenario)`` where the runner has one, else
    :func:`navkit.evaluation.manifest.scene_hash`; config and code hashes from each run's
    provenance. A key is done when its stored identity equals the current one and none of
    its rows is an error."""
    from navkit.evaluation.manifest import scene_hash

    hash_fn: Callable[[str], str] = getattr(runner, "scene_hash", None) or scene_hash
    scene_hashes = {fam: hash_fn(fam) for fam in manifest.scenarios}
    states = {(r.planner, r.follower): store.episode_states(r.planner, r.follower) for r in runs}
    idents = {
        (fam, i): EpisodeIdentity.of(scene_hashes[fam], r.provenance)
        for fam in manifest.scenarios
        for i, r in enumerate(runs)
    }
    wp = WorkPlan([], 0, {}, {})
    for entry in manifest:
        for i, r in enumerate(runs):
            key = RunKey(r.planner, r.follower, entry.scenario, entry.seed, entry.episode)
            ident = idents[(entry.scenario, i)]
            wp.identities[key] = ident
            old = states[(r.planner, r.follower)].get((entry.scenario, entry.seed, entry.episode))
            if old is not None and not old.error and old.identity == ident.identity:
                wp.done += 1
                continue
            wp.todo.append((key, r))
            if old is not None:
                wp.stale[key] = rerun_reason(r, entry.scenario, old, ident)
    return wp


def pending_keys(
    manifest: Manifest, runs: Sequence[PlannerRun], store: EpisodeStore
) -> tuple[list[tuple[RunKey, PlannerRun]], int]:
    """Keys not yet stored as current results, in manifest order with planners interleaved;
    and the count of keys already stored (see :func:`plan_work`)."""
    wp = plan_work(manifest, runs, store)
    return wp.todo, wp.done


def run_harness(
    manifest: Manifest,
    runs: Sequence[PlannerRun],
    store: EpisodeStore,
    runner: EpisodeRunner | None = None,
    *,
    workers: int | None = None,
    progress: bool = True,
    start_method: str | None = None,
    desc: str = "episodes",
    executor: Executor | None = None,
) -> HarnessSummary:
    """Run every missing (manifest entry x planner) episode and store it as it finishes.

    ``workers=None`` uses all cores; ``workers=0`` runs in this process (no pool; for
    debugging and profiling). ``executor`` defaults to :class:`LocalExecutor` with
    ``start_method``. Returns a :class:`HarnessSummary`; on KeyboardInterrupt the
    finished episodes are kept and the summary says ``interrupted``.
    """
    if not runs:
        raise ConfigError("planners: at least one planner is needed")
    keys = [(r.planner, r.follower) for r in runs]
    if len(set(keys)) != len(keys):
        raise ConfigError(f"planners: listed more than once: {keys}")
    runner = runner if runner is not None else CoreRunner()
    n_workers = default_workers() if workers is None else int(workers)
    if n_workers < 0:
        raise ConfigError(f"workers: must be >= 0, got {workers}")
    t0 = time.perf_counter()
    wp = plan_work(manifest, runs, store, runner)
    todo, skipped = wp.todo, wp.done
    summary = HarnessSummary(
        total=len(todo) + skipped, skipped=skipped, ran=0, failed=0, wall_s=0.0
    )
    summary.reruns = wp.reasons()
    bar = _Progress(progress, summary.total, skipped, desc)

    # The episode being recorded: if Ctrl-C lands after the store took it but before the
    # counters did, the summary counts it from the store afterwards (the store is the truth).
    pending: list[tuple[EpisodeResult, PlannerRun]] = []

    def count(res: EpisodeResult, run: PlannerRun) -> None:
        summary.ran += 1
        summary.failed += res.error is not None or any(r.error for r in res.robots)
        summary.episode_wall_s.setdefault(run.planner, []).append(res.wall_s)

    def record(res: EpisodeResult, run: PlannerRun) -> None:
        pending[:] = [(res, run)]
        store.append(res, run.provenance, wp.identities[res.key], replace=res.key in wp.stale)
        count(res, run)
        pending.clear()
        bar.update(summary.failed)

    try:
        if n_workers == 0:
            for key, run in todo:
                record(execute(runner, key), run)
        elif todo:
            ex = executor if executor is not None else LocalExecutor(start_method)
            ex.run(todo, runner, record, summary, n_workers)
    except KeyboardInterrupt:
        summary.interrupted = True
        if pending:
            res, run = pending[0]
            k = res.key
            st = store.episode_states(k.planner, k.follower).get((k.scenario, k.seed, k.episode))
            if st is not None and st.identity == wp.identities[k].identity:
                count(res, run)
    finally:
        bar.close()
        summary.wall_s = time.perf_counter() - t0
    return summary


def _new_pool(n: int, method: str, runner: EpisodeRunner) -> ProcessPoolExecutor:
    return worker_pool(n, method, getattr(runner, "preload", ()))


def worker_pool(n: int, method: str, preload: Sequence[str] = ()) -> ProcessPoolExecutor:
    """``n`` worker processes started by ``method`` (``forkserver`` or ``spawn``), one thread
    each (:func:`_init_worker`); with ``forkserver`` the fork server first imports the
    modules ``preload`` names."""
    ctx = multiprocessing.get_context(method)
    if method == "forkserver" and preload:
        # Takes effect when this process first starts its fork server (later calls are
        # no-ops); the server imports these once and every worker is forked from it.
        ctx.set_forkserver_preload(list(preload))
    return ProcessPoolExecutor(max_workers=n, mp_context=ctx, initializer=_init_worker)


@dataclass(frozen=True)
class LocalExecutor:
    """Worker processes on this machine (``concurrent.futures.ProcessPoolExecutor``)."""

    start_method: str | None = None
    """``forkserver`` (default where available) or ``spawn``; ``fork`` is refused."""

    def run(
        self,
        todo: list[tuple[RunKey, PlannerRun]],
        runner: EpisodeRunner,
        record: RecordFn,
        summary: HarnessSummary,
        workers: int,
    ) -> None:
        method = self.start_method or default_start_method()
        if method == "fork":
            raise ConfigError(
                "start method 'fork' is unsafe with torch/OpenMP threads; "
                "use 'forkserver' or 'spawn'"
            )
        summary.workers_used = max(1, min(workers, len(todo)))
        _run_pool(todo, runner, summary.workers_used, method, record, summary)


def _run_isolated(runner: EpisodeRunner, key: RunKey, method: str) -> EpisodeResult:
    """Run one suspect episode alone in a fresh one-worker pool."""
    t0 = time.perf_counter()
    pool = _new_pool(1, method, runner)
    try:
        return pool.submit(execute, runner, key).result()
    except BrokenProcessPool:
        return _failed_result(runner, key, WORKER_DIED, time.perf_counter() - t0)
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


def _run_pool(
    todo: list[tuple[RunKey, PlannerRun]],
    runner: EpisodeRunner,
    n_workers: int,
    method: str,
    record: RecordFn,
    summary: HarnessSummary,
) -> None:
    queue = deque(todo)
    pool = _new_pool(n_workers, method, runner)
    inflight: dict[Future[EpisodeResult], tuple[RunKey, PlannerRun]] = {}

    def fill() -> bool:
        """Submit queued episodes until ``n_workers`` are in flight; True if the pool broke
        (a worker died since the last completion)."""
        while queue and len(inflight) < n_workers:
            key, run = queue[0]
            try:
                fut = pool.submit(execute, runner, key)
            except BrokenProcessPool:
                return True
            queue.popleft()
            inflight[fut] = (key, run)
        return False

    try:
        while queue or inflight:
            broken: list[tuple[RunKey, PlannerRun]] = []
            broken_on_submit = fill()
            done, _ = wait(inflight, return_when=FIRST_COMPLETED)
            finished: list[tuple[EpisodeResult, PlannerRun]] = []
            for fut in done:
                key, run = inflight.pop(fut)
                try:
                    finished.append((fut.result(), run))
                except BrokenProcessPool:
                    broken.append((key, run))
            if not broken:
                # Refill first: a freed worker starts its next episode while this process
                # writes the finished ones to the store (a commit takes 1-7 ms).
                broken_on_submit = fill() or broken_on_submit
            for res, run in finished:
                record(res, run)
            if broken or broken_on_submit:
                # Every episode in flight dies with the pool; collect them all.
                done_rest, _ = wait(inflight)
                for fut in done_rest:
                    key, run = inflight.pop(fut)
                    try:
                        record(fut.result(), run)
                    except BrokenProcessPool:
                        broken.append((key, run))
                summary.worker_crashes += 1
                pool.shutdown(wait=True, cancel_futures=True)
                for key, run in sorted(broken, key=lambda kr: kr[0]):
                    record(_run_isolated(runner, key, method), run)
                pool = _new_pool(n_workers, method, runner)
    finally:
        for fut in inflight:
            fut.cancel()
        pool.shutdown(wait=not summary.interrupted and not inflight, cancel_futures=True)


def episodes_per_second(summary: HarnessSummary) -> dict[str, float]:
    """Per planner: episodes per second per worker (1 / mean episode wall time)."""
    out = {}
    for planner, walls in summary.episode_wall_s.items():
        m = float(np.mean(walls)) if walls else math.nan
        out[planner] = 1.0 / m if m > 0 else math.nan
    return out
