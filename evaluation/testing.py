"""Fake episode runners for the harness's tests and benchmarks (no simulator involved).

They live in the package (not in ``tests/``) so worker processes started with ``spawn`` or
``forkserver`` can import them by name.
"""

from __future__ import annotations

import os
import time
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from navkit.evaluation.store import RobotResult, RunKey

from navkit.planning import Planner


def key_token(key: RunKey) -> str:
    """A file-name-safe token for ``key``."""
    raw = f"{key.planner}|{key.follower}|{key.scenario}|{key.seed}|{key.episode}"
    return f"{zlib.crc32(raw.encode()):08x}"


def key_rng(key: RunKey) -> np.random.Generator:
    """A generator that depends only on ``key`` (stable across processes and runs)."""
    raw = f"{key.planner}|{key.follower}|{key.scenario}|{key.seed}|{key.episode}"
    return np.random.default_rng(zlib.crc32(raw.encode()))


@dataclass(frozen=True)
class FakeRunner:
    """Deterministic synthetic episodes.

    Success with probability ``p_success`` (a function of the key only), metrics drawn from
    the key's generator. ``raise_on`` / ``die_on`` are ``(planner, episode)`` pairs on which
    ``run`` raises ``RuntimeError`` / kills its own process with ``os._exit(3)``.
    ``log_dir``: every call writes an empty file ``<token>.<pid>.<ns>`` there first, so a
    test can count how often each key was executed. ``busy_s``: CPU-bound busy-wait per
    episode [s] (for scaling benchmarks; ``sleep_s`` sleeps instead).
    """

    robots: int = 1
    p_success: float = 0.8
    raise_on: tuple[tuple[str, int], ...] = ()
    die_on: tuple[tuple[str, int], ...] = ()
    log_dir: str | None = None
    sleep_s: float = 0.0
    busy_s: float = 0.0

    def run(self, key: RunKey) -> list[RobotResult]:
        if self.log_dir is not None:
            Path(self.log_dir, f"{key_token(key)}.{os.getpid()}.{time.monotonic_ns()}").touch()
        if (key.planner, key.episode) in self.die_on:
            os._exit(3)
        if (key.planner, key.episode) in self.raise_on:
            raise RuntimeError(f"fake planner crash on {key.planner} episode {key.episode}")
        if self.sleep_s:
            time.sleep(self.sleep_s)
        if self.busy_s:
            t_end = time.perf_counter() + self.busy_s
            x = 0.0
            while time.perf_counter() < t_end:
                x += 1.0
        rng = key_rng(key)
        out = []
        for i in range(self.robots):
            ok = bool(rng.random() < self.p_success)
            out.append(
                RobotResult(
                    robot=i,
                    outcome="success" if ok else "collision_static",
                    success=ok,
                    metrics={
                        "curvature": float(rng.gamma(2.0, 0.4)),
                        "length": float(rng.normal(5.0, 0.5)),
                        "time": float(rng.normal(9.0, 1.0)),
                        "delta_theta": float(rng.gamma(2.0, 0.05)),
                        "n_collisions": 0 if ok else 1,
                    },
                    latencies=rng.gamma(2.0, 0.005, size=int(rng.integers(5, 20))).astype(
                        np.float32
                    ),
                )
            )
        return out

    def robot_count(self, key: RunKey) -> int:
        return self.robots


class BrokenPlanner(Planner):
    """A planner whose construction fails the way a broken checkpoint does (a plain
    ``RuntimeError``, not a :class:`~navkit.config.NavkitError`); registered by the
    validation tests to check that ``navkit compare`` reports it in one line."""

    def __init__(self, config: Any = None, **options: Any) -> None:
        raise RuntimeError("checkpoint is truncated (test stand-in)")

    def _reset(self, ctx: Any) -> None:  # pragma: no cover - never constructed
        raise NotImplementedError

    def _plan(self, obs: Any) -> Any:  # pragma: no cover - never constructed
        raise NotImplementedError
