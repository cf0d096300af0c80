"""Crash-safe store of finished episodes, keyed by what made them (SQLite, WAL).

One row per robot per finished episode (multi-robot scenes give several rows). The rows of
one episode are written in a single transaction the moment the episode finishes, so a run
killed at any instant (SIGKILL included) leaves every finished episode complete on disk and
no partial episode. Durability: WAL journal with ``synchronous=FULL``; an interrupted
transaction is rolled back by SQLite on the next open.

Content identity: every episode is stored with an :class:`EpisodeIdentity`, the hash of its
scene's content (a scene file's bytes, or a generated family's name and variant), of the
planner and follower configuration with the checkpoint hash (``config_hash``, which also
covers the robot-independent run options), and of the code version (``code_hash``: the
sources and dependencies that run the episode, see :mod:`navkit.evaluation.provenance`).
The key ``(planner, follower, scenario, seed, episode, robot)`` names *which* episode; the
identity says *what* it was made of. The harness reuses a stored episode only when its
identity equals the current one and it is not an error; otherwise it reruns it and replaces
the old rows in the same transaction that writes the new ones (:meth:`EpisodeStore.append`
with ``replace=True``), so the store holds one version of every episode and a crash leaves
either the old rows or the new ones.

Error rows (outcome :data:`ERROR_OUTCOME`: the episode raised outside the planner, or its
worker died) are kept as a record of what happened, are never counted as done, and are not
counted as results by the tables.

Schema: :data:`SCHEMA_VERSION` 2 adds the identity columns. A schema-1 store is migrated in
place on the first writable open (the columns are added empty; an episode without an
identity is not done, so all of its episodes are rerun and replaced); opened read-only, a
schema-1 store is refused with one line. A store from a newer navkit is refused.

Only one process may write a store at a time (an exclusive ``flock`` on ``<store>.lock``);
the harness writes from its parent process only, workers return results. A store that cannot
be written (read-only file or folder) opens with ``readonly=True``: its table can be printed.
"""

from __future__ import annotations

import fcntl
import functools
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
from urllib.parse import quote

import numpy as np
from navkit.evaluation.provenance import Provenance

from navkit.config import NavkitError

SCHEMA_VERSION = 2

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
    identity TEXT,
    scene_hash TEXT,
    code_hash TEXT,
    PRIMARY KEY (planner, follower, scenario, seed, episode, robot)
);
"""

_IDENTITY_COLUMNS = ("identity", "scene_hash", "code_hash")
"""Columns schema 2 added to ``episodes`` (NULL in rows migrated from schema 1)."""

_INSERT_COLUMNS = (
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
    "provenance_id",
    *_IDENTITY_COLUMNS,
)

KEY_COLUMNS = ("planner", "follower", "scenario", "seed", "episode", "robot")
ERROR_OUTCOME = "error"
"""Outcome of a robot whose episode raised (planner crash, worker death)."""


class StoreError(NavkitError):
    """The store is unusable (locked by another run, wrong schema, duplicate record)."""


class StoreReadOnlyError(StoreError):
    """The store exists but cannot be written (open it with ``readonly=True`` to read it)."""


@dataclass(frozen=True)
class EpisodeIdentity:
    """What made a stored episode (see the module docstring)."""

    scene_hash: str
    config_hash: str
    code_hash: str

    @functools.cached_property
    def identity(self) -> str:
        """One hash over the three parts (the stored ``identity`` column)."""
        from navkit.evaluation.provenance import stable_hash

        return stable_hash([self.scene_hash, self.config_hash, self.code_hash])

    @classmethod
    def of(cls, scene_hash: str, provenance: Provenance) -> EpisodeIdentity:
        return cls(scene_hash, provenance.config_hash, provenance.code_hash)


@dataclass(frozen=True)
class StoredEpisode:
    """What the store holds for one episode key (:meth:`EpisodeStore.episode_states`)."""

    identity: str | None
    """None: stored before content identity (a migrated schema-1 row)."""
    scene_hash: str | None
    config_hash: str
    code_hash: str | None
    error: bool
    """Some robot of the episode has outcome :data:`ERROR_OUTCOME`."""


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


def _writable(path: Path) -> bool:
    """Whether this process may write ``path`` and create files beside it (SQLite's journal,
    the lock file)."""
    parent = path.parent if str(path.parent) else Path(".")
    return os.access(path, os.W_OK) and os.access(parent, os.W_OK | os.X_OK)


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
        self._closed = False
        if self.path.is_dir():
            raise StoreError(f"store {str(self.path)!r} is a directory, not a results store")
        if readonly:
            if not self.path.exists():
                raise StoreError(f"store {self.path}: no such file")
            self._conn = self._connect_readonly()
        else:
            if self.path.exists() and not _writable(self.path):
                raise StoreReadOnlyError(f"store {self.path} is read-only")
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._acquire_lock()
            self._conn = sqlite3.connect(self.path, isolation_level=None)
        try:
            self._conn.execute("PRAGMA busy_timeout=10000")
            if not readonly:
                self._conn.execute("PRAGMA journal_mode=WAL")
                self._conn.execute("PRAGMA synchronous=FULL")
                self._migrate()
                self._conn.executescript(_SCHEMA)
                self._conn.execute(
                    "INSERT OR IGNORE INTO meta VALUES ('schema_version', ?)",
                    (str(SCHEMA_VERSION),),
                )
            self._check_schema()
        except sqlite3.DatabaseError as e:
            self.close()
            if not readonly and "readonly" in str(e):
                raise StoreReadOnlyError(f"store {self.path} is read-only ({e})") from None
            raise StoreError(f"store {self.path}: not a navkit results store ({e})") from None
        except StoreError:
            self.close()
            raise

    def _connect_readonly(self) -> sqlite3.Connection:
        """``mode=ro``; where that cannot open (a WAL store in a folder this process may not
        write: SQLite cannot make the shared-memory file), ``immutable=1``, which reads the
        file as it is without locking (nobody can be writing a store that cannot be
        written)."""
        uri = f"file:{quote(str(self.path.resolve()))}"
        conn = sqlite3.connect(f"{uri}?mode=ro", uri=True, isolation_level=None)
        try:
            conn.execute("SELECT COUNT(*) FROM sqlite_master").fetchone()
            return conn
        except sqlite3.OperationalError:
            conn.close()
        return sqlite3.connect(f"{uri}?mode=ro&immutable=1", uri=True, isolation_level=None)

    def _migrate(self) -> None:
        """Schema 1 -> 2: add the identity columns (empty) in one transaction."""
        has = self._conn.execute(
            "SELECT name FROM sqlite_master WHERE type='table' AND name IN ('meta','episodes')"
        ).fetchall()
        if len(has) < 2:
            return
        row = self._conn.execute("SELECT value FROM meta WHERE key='schema_version'").fetchone()
        if row is None or row[0] != "1":
            return
        self._conn.execute("BEGIN IMMEDIATE")
        try:
            cols = {r[1] for r in self._conn.execute("PRAGMA table_info(episodes)")}
            for c in _IDENTITY_COLUMNS:
                if c not in cols:
                    self._conn.execute(f"ALTER TABLE episodes ADD COLUMN {c} TEXT")
            self._conn.execute(
                "UPDATE meta SET value=? WHERE key='schema_version'", (str(SCHEMA_VERSION),)
            )
            self._conn.execute("COMMIT")
        except BaseException:
            self._conn.execute("ROLLBACK")
            raise

    # -- lifecycle -------------------------------------------------------------------------
    def _acquire_lock(self) -> None:
        lock_path = self.path.with_name(self.path.name + ".lock")
        try:
            fd = os.open(lock_path, os.O_RDWR | os.O_CREAT, 0o644)
        except OSError as e:
            raise StoreError(
                f"store {self.path}: cannot open its lock file {lock_path} ({e.strerror or e})"
            ) from None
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
        version = None if row is None else str(row[0])
        if version == "1" and self.readonly:
            raise StoreError(
                f"store {self.path}: schema version 1, made before content identity; its "
                "episodes cannot be shown as current results (open it writable once: the "
                "run migrates it and reruns them)"
            )
        if version != str(SCHEMA_VERSION):
            raise StoreError(
                f"store {self.path}: schema version {version}, this navkit reads "
                f"{SCHEMA_VERSION}; use another --out"
            )

    def close(self) -> None:
        if not self._closed and hasattr(self, "_conn"):
            self._conn.close()
            self._closed = True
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

    def append(
        self,
        result: EpisodeResult,
        provenance: Provenance,
        identity: EpisodeIdentity | None = None,
        *,
        replace: bool = False,
    ) -> None:
        """Write all robots of one finished episode atomically (one transaction).

        ``identity`` defaults to the scene hash of the key's scenario
        (:func:`navkit.evaluation.manifest.scene_hash`) with ``provenance``'s config and code
        hashes. ``replace``: delete the rows stored for the same episode key (a stale or
        failed version) in the same transaction; without it, an existing key is an error."""
        if identity is None:
            from navkit.evaluation.manifest import scene_hash

            identity = EpisodeIdentity.of(scene_hash(result.key.scenario), provenance)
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
        ident = (identity.identity, identity.scene_hash, identity.code_hash)
        sql = (
            f"INSERT INTO episodes ({', '.join(_INSERT_COLUMNS)}) "
            f"VALUES ({', '.join('?' * len(_INSERT_COLUMNS))})"
        )
        try:
            self._conn.execute("BEGIN IMMEDIATE")
            if replace:
                self._conn.execute(
                    "DELETE FROM episodes WHERE planner=? AND follower=? AND scenario=? "
                    "AND seed=? AND episode=?",
                    (k.planner, k.follower, k.scenario, int(k.seed), int(k.episode)),
                )
            pid = self._provenance_id(provenance)
            self._conn.executemany(sql, [(*row, pid, *ident) for row in rows])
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
    def episode_states(
        self, planner: str, follower: str
    ) -> dict[tuple[str, int, int], StoredEpisode]:
        """``(scenario, seed, episode)`` -> :class:`StoredEpisode` for every stored episode of
        ``planner``/``follower`` (the harness compares each with the current identity)."""
        cur = self._conn.execute(
            "SELECT e.scenario, e.seed, e.episode, MAX(e.identity), MAX(e.scene_hash), "
            "MAX(p.config_hash), MAX(e.code_hash), MAX(e.outcome = ?) FROM episodes e "
            "JOIN provenance p ON e.provenance_id = p.id WHERE e.planner=? AND e.follower=? "
            "GROUP BY e.scenario, e.seed, e.episode",
            (ERROR_OUTCOME, planner, follower),
        )
        return {
            (str(sc), int(sd), int(ep)): StoredEpisode(ident, sh, str(ch), code, bool(err))
            for sc, sd, ep, ident, sh, ch, code, err in cur
        }

    def done_episodes(self, planner: str, follower: str) -> set[tuple[str, int, int]]:
        """``(scenario, seed, episode)`` of every stored episode of ``planner``/``follower``
        that is not an error (whatever its identity: the harness also checks that)."""
        return {k for k, st in self.episode_states(planner, follower).items() if not st.error}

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
        ``config_hash``; returns how many robot-episode rows went. The harness reruns and
        replaces such rows anyway (their identity differs); this frees the rows of episodes
        the current manifest no longer names."""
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
        episode_cols = [c for c in _INSERT_COLUMNS if c != "provenance_id"]
        provenance_cols = ["navkit_version", "git_commit", "config_hash", "checkpoint_hash"]
        names = (*episode_cols, *provenance_cols)
        sql = (
            "SELECT "
            + ", ".join([*(f"e.{c}" for c in episode_cols), *(f"p.{c}" for c in provenance_cols)])
            + " FROM episodes e JOIN provenance p ON e.provenance_id = p.id"
        )
        args: tuple[Any, ...] = ()
        if planners is not None:
            sql += f" WHERE e.planner IN ({','.join('?' * len(planners))})"
            args = tuple(planners)
        sql += " ORDER BY e.planner, e.follower, e.scenario, e.episode, e.seed, e.robot"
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
