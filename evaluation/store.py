"""Crash-safe, append-only store of finished episodes (SQLite, WAL, one transaction each).

One row per robot per finished episode (multi-robot scenes give several rows). The rows of
one episode are written in a single transaction the moment the episode finishes, so a run
killed at any instant (SIGKILL included) leaves every finished episode complete on disk and
no partial episode. Durability: WAL journal with ``synchronous=FULL``; an interrupted
transaction is rolled back by SQLite on the next open.

Resume: the primary key ``(planner, follower, scenario, seed, episode, robot)`` makes a
duplicate impossible (an insert of an existing key raises :class:`StoreError`);
:meth:`EpisodeStore.done_episodes` tells the harness which episodes to skip. Only one
process may write a store at a time (an exclusive ``flock`` on ``<store>.lock``); the
harness writes from its parent process only, workers return results.
"""

from __future__ import annotations

import fcntl
import json
import math
import os
import sqlite3
import time
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import TracebackType
from typing import Any

import numpy as np
from navkit.evaluation.provenance import Provenance

from navkit.config import NavkitError

SCHEMA_VERSION = 1

_SCHEMA = """
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS provenance (
    id INTEGER PRIMARY KEY,
    hash TEXT NOT NULL UNIQUE,
    navkit_version TEXT,
    git_commit TEXT,
    git_dirty INTEGER,
    config_hash TEXT NOT NULL,
    checkpoint_hash TEXT,
    data TEXT NOT NULL
);
CREATE TABLE IF NOT EXISTS episodes (
    planner TEXT NOT NULL,
    follower TEXT NOT NULL,
    scenario TEXT NOT NULL,
    seed INTEGER NOT NULL,
    episode INTEGER NOT NULL,
    robot INTEGER NOT NULL,
    outcome TEXT NOT NULL,
    success INTEGER NOT NULL,
    error TEXT,
    metrics TEXT NOT NULL,
    latency_mean REAL,
    latency_p95 REAL,
    n_plans INTEGER NOT NULL,
    latencies BLOB,
    wall_s REAL,
    finished_at REAL NOT NULL,
    provenance_id INTEGER NOT NULL REFERENCES provenance(id),
    PRIMARY KEY (planner, follower, scenario, seed, episode, robot)
);
"""

KEY_COLUMNS = ("planner", "follower", "scenario", "seed", "episode", "robot")
ERROR_OUTCOME = "error"
"""Outcome of a robot whose episode raised (planner crash, worker death)."""


class StoreError(NavkitError):
    """The store is unusable (locked by another run, wrong schema, duplicate record)."""


@dataclass(frozen=True, order=True)
class RunKey:
    """Identifies one episode of one planner: the unit of work and of resume."""

    planner: str
    """Planner spec as given on the command line, canonicalised (``teb:solver=ipopt``)."""
    follower: str
    scenario: str
    seed: int
    episode: int


@dataclass
class RobotResult:
    """The result of one robot in one finished episode."""

    robot: int
    outcome: str
    """E.g. ``success``, ``collision_static``, ``timeout`` or :data:`ERROR_OUTCOME`."""
    success: bool
    metrics: dict[str, float | int | str | bool | None] = field(default_factory=dict)
    latencies: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.float32))
    """Wall time of each planning call of this robot [s]."""
    error: str | None = None


@dataclass
class EpisodeResult:
    """What a worker returns for one :class:`RunKey`."""

    key: RunKey
    robots: list[RobotResult]
    wall_s: float
    error: str | None = None
    """Traceback text if the episode raised; its robots then have outcome ``error``."""


def _latency_stats(lat: np.ndarray) -> tuple[float | None, float | None]:
    if lat.size == 0:
        return None, None
    return float(np.mean(lat)), float(np.percentile(lat, 95))


def _json_safe(v: Any) -> Any:
    if isinstance(v, np.generic):
        v = v.item()
    if isinstance(v, float) and not math.isfinite(v):
        return None if math.isnan(v) else ("inf" if v > 0 else "-inf")
    return v


class EpisodeStore:
    """Append-only SQLite store of :class:`EpisodeResult` rows. Use as a context manager.

    ``readonly=True`` opens without the writer lock (for building tables while a run is in
    progress, or from a committed store).
    """

    def __init__(self, path: str | os.PathLike[str], readonly: bool = False) -> None:
        self.path = Path(path)
        self.readonly = readonly
        self._lock_fd: int | None = None
        self._prov_ids: dict[str, int] = {}
        if readonly:
            if not self.path.exists():
                raise StoreError(f"store {self.path}: no such file")
            self._conn = sqlite3.connect(
                f"file:{self.path}?mode=ro", uri=True, isolation_level=None
            )
        else:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._acquire_lock()
            self._conn = sqlite3.connect(self.path, isolation_level=None)
        try:
            self._conn.execute("PRAGMA busy_timeout=10000")
            if not readonly:
                self._conn.execute("PRAGMA journal_mode=WAL")
                self._conn.execute("PRAGMA synchronous=FULL")
                self._conn.executescript(_SCHEMA)
                self._conn.execute(
                    "INSERT OR IGNORE INTO meta VALUES ('schema_version', ?)",
                    (str(SCHEMA_VERSION),),
                )
            self._check_schema()
        except sqlite3.DatabaseError as e:
            self.close()
            raise StoreError(f"store {self.path}: not a navkit results store ({e})") from None
        except StoreError:
            self.close()
            raise

    # -- lifecycle -------------------------------------------------------------------------
    def _acquire_lock(self) -> None:
        lock_path = self.path.with_name(self.path.name + ".lock")
        fd = os.open(lock_path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            raise StoreError(
                f"store {self.path}: another run is writing to it (lock {lock_path} held); "
                "wait for it or use another --out"
            ) from None
        self._lock_fd = fd

    def _check_schema(self) -> None:
        try:
            row = self._conn.execute("SELECT value FROM meta WHERE key='schema_version'").fetchone()
        except sqlite3.DatabaseError as e:
            raise StoreError(f"store {self.path}: not a navkit results store ({e})") from None
        if row is None or int(row[0]) != SCHEMA_VERSION:
            raise StoreError(
                f"store {self.path}: schema version {row and row[0]}, this navkit writes "
                f"{SCHEMA_VERSION}; use another --out"
            )

    def close(self) -> None:
        self._conn.close()
        if self._lock_fd is not None:
            fcntl.flock(self._lock_fd, fcntl.LOCK_UN)
            os.close(self._lock_fd)
            self._lock_fd = None

    def __enter__(self) -> EpisodeStore:
        return self

    def __exit__(
        self, et: type[BaseException] | None, ev: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()

    # -- writing ---------------------------------------------------------------------------
    def _provenance_id(self, prov: Provenance) -> int:
        h = prov.hash
        if h in self._prov_ids:
            return self._prov_ids[h]
        self._conn.execute(
            "INSERT OR IGNORE INTO provenance (hash, navkit_version, git_commit, git_dirty, "
            "config_hash, checkpoint_hash, data) VALUES (?, ?, ?, ?, ?, ?, ?)",
            (
                h,
                prov.navkit_version,
                prov.git_commit,
                None if prov.git_dirty is None else int(prov.git_dirty),
                prov.config_hash,
                prov.checkpoint_hash,
                json.dumps(prov.to_dict(), sort_keys=True, default=repr),
            ),
        )
        pid = int(self._conn.execute("SELECT id FROM provenance WHERE hash=?", (h,)).fetchone()[0])
        self._prov_ids[h] = pid
        return pid

    def append(self, result: EpisodeResult, provenance: Provenance) -> None:
        """Write all robots of one finished episode atomically (one transaction)."""
        if self.readonly:
            raise StoreError(f"store {self.path}: opened read-only")
        if not result.robots:
            raise StoreError(f"episode {result.key}: no robot results to store")
        k = result.key
        now = time.time()
        rows = []
        for r in result.robots:
            lat = np.asarray(r.latencies, dtype=np.float32).ravel()
            mean, p95 = _latency_stats(lat)
            metrics = {str(n): _json_safe(v) for n, v in r.metrics.items()}
            rows.append(
                (
                    k.planner,
                    k.follower,
                    k.scenario,
                    int(k.seed),
                    int(k.episode),
                    int(r.robot),
                    r.outcome,
                    int(bool(r.success)),
                    r.error if r.error else result.error,
                    json.dumps(metrics, sort_keys=True),
                    mean,
                    p95,
                    int(lat.size),
                    lat.tobytes(),
                    float(result.wall_s),
                    now,
                )
            )
        try:
            self._conn.execute("BEGIN IMMEDIATE")
            pid = self._provenance_id(provenance)
            self._conn.executemany(
                "INSERT INTO episodes VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                [(*row, pid) for row in rows],
            )
            self._conn.execute("COMMIT")
        except sqlite3.IntegrityError as e:
            self._conn.execute("ROLLBACK")
            self._prov_ids.clear()
            raise StoreError(f"store {self.path}: episode {k} is already stored ({e})") from None
        except BaseException:
            if self._conn.in_transaction:
                self._conn.execute("ROLLBACK")
            self._prov_ids.clear()
            raise

    # -- reading ---------------------------------------------------------------------------
    def done_episodes(self, planner: str, follower: str) -> set[tuple[str, int, int]]:
        """``(scenario, seed, episode)`` of every stored episode of ``planner``/``follower``."""
        cur = self._conn.execute(
            "SELECT DISTINCT scenario, seed, episode FROM episodes WHERE planner=? AND follower=?",
            (planner, follower),
        )
        return {(str(s), int(sd), int(e)) for s, sd, e in cur}

    def count(self) -> int:
        """Number of rows (robot-episodes)."""
        return int(self._conn.execute("SELECT COUNT(*) FROM episodes").fetchone()[0])

    def config_hashes(self, planner: str, follower: str) -> dict[str, int]:
        """Config hash -> number of rows, for records of ``planner``/``follower``."""
        cur = self._conn.execute(
            "SELECT p.config_hash, COUNT(*) FROM episodes e JOIN provenance p ON "
            "e.provenance_id = p.id WHERE e.planner=? AND e.follower=? GROUP BY p.config_hash",
            (planner, follower),
        )
        return {str(h): int(n) for h, n in cur}

    def drop_other_configs(self, planner: str, follower: str, config_hash: str) -> int:
        """Delete the rows of ``planner``/``follower`` made with a config hash other than
        ``config_hash``; returns how many robot-episode rows went. For caches (``make
        reports``) whose planner was reconfigured or retrained; ``navkit compare`` refuses
        such a store instead (:func:`navkit.evaluation.compare_cli.check_store_consistency`)."""
        if self.readonly:
            raise StoreError(f"store {self.path}: opened read-only")
        with self._conn:
            cur = self._conn.execute(
                "DELETE FROM episodes WHERE planner=? AND follower=? AND provenance_id IN "
                "(SELECT id FROM provenance WHERE config_hash != ?)",
                (planner, follower, config_hash),
            )
        return int(cur.rowcount)

    def iter_rows(self, planners: Sequence[str] | None = None) -> Iterator[dict[str, Any]]:
        """Every row as a dict: key columns, outcome, success, error, ``metrics`` (dict),
        latency stats, ``latencies`` (float32 array [s]) and provenance fields."""
        sql = (
            "SELECT e.planner, e.follower, e.scenario, e.seed, e.episode, e.robot, e.outcome, "
            "e.success, e.error, e.metrics, e.latency_mean, e.latency_p95, e.n_plans, "
            "e.latencies, e.wall_s, e.finished_at, p.navkit_version, p.git_commit, "
            "p.config_hash, p.checkpoint_hash FROM episodes e JOIN provenance p ON "
            "e.provenance_id = p.id"
        )
        args: tuple[Any, ...] = ()
        if planners is not None:
            sql += f" WHERE e.planner IN ({','.join('?' * len(planners))})"
            args = tuple(planners)
        sql += " ORDER BY e.planner, e.follower, e.scenario, e.episode, e.seed, e.robot"
        names = (
            "planner",
            "follower",
            "scenario",
            "seed",
            "episode",
            "robot",
            "outcome",
            "success",
            "error",
            "metrics",
            "latency_mean",
            "latency_p95",
            "n_plans",
            "latencies",
            "wall_s",
            "finished_at",
            "navkit_version",
            "git_commit",
            "config_hash",
            "checkpoint_hash",
        )
        for row in self._conn.execute(sql, args):
            d = dict(zip(names, row, strict=True))
            d["success"] = bool(d["success"])
            d["metrics"] = json.loads(d["metrics"])
            d["latencies"] = np.frombuffer(d["latencies"] or b"", dtype=np.float32)
            yield d

    def provenance_records(self) -> list[dict[str, Any]]:
        """All distinct provenance records."""
        return [
            json.loads(d) for (d,) in self._conn.execute("SELECT data FROM provenance ORDER BY id")
        ]


def append_all(store: EpisodeStore, results: Iterable[tuple[EpisodeResult, Provenance]]) -> None:
    """Append several episodes (each in its own transaction)."""
    for res, prov in results:
        store.append(res, prov)
