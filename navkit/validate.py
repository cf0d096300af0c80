"""Checks of user inputs that must pass before any episode runs (one line per problem).

A scene can be valid as data (:class:`~navkit.scenarios.Scenario` validates its fields on
construction) and still fail when its world is built: an agent with an unknown behaviour
model, or agent parameters the model refuses, are only found when the simulation makes its
agent groups. :func:`check_scenario` builds the world exactly as the first step of
:func:`navkit.sim.run_episode` does, so a command that runs many episodes (``navkit
compare``, ``make reports``) refuses such a scene up front instead of storing every one of
its episodes as an error.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from navkit.config import ConfigError, NavkitError


def load_scenario_strict(path: str | Path) -> Any:
    """Load the scenario YAML file ``path`` with :func:`navkit.io.load_yaml` (duplicate keys,
    binary and non-UTF-8 files refused) and validate it; return the
    :class:`~navkit.scenarios.Scenario`. Errors name the file."""
    from navkit.io import load_yaml
    from navkit.scenarios import scenario_from_dict

    p = Path(path)
    data = load_yaml(p, "scenario file")
    if data is None:
        raise ConfigError(f"scenario file {str(p)!r}: the file is empty")
    if not isinstance(data, Mapping):
        raise ConfigError(
            f"scenario file {str(p)!r}: the top level must be a mapping of keys, "
            f"got {type(data).__name__}"
        )
    try:
        return scenario_from_dict(dict(data), where=str(p))
    except NavkitError:
        raise
    except (TypeError, ValueError, OverflowError) as e:
        raise ConfigError(f"scenario file {str(p)!r}: {type(e).__name__}: {e}") from None


def check_scenario(scenario: Any, seed: int, where: str = "scenario") -> None:
    """Build the simulation of ``scenario`` for ``seed`` (world, agent groups, robots, sensors)
    as :func:`navkit.sim.run_episode` does before its first step; raise one
    :class:`~navkit.config.NavkitError` prefixed with ``where`` if that fails."""
    from navkit.sim import Simulation

    try:
        Simulation(scenario, seed=seed)
    except NavkitError as e:
        msg = str(e)
        raise ConfigError(msg if msg.startswith(where) else f"{where}: {msg}") from None
    except (TypeError, ValueError, OverflowError, KeyError, ImportError) as e:
        raise ConfigError(f"{where}: cannot build the scene ({type(e).__name__}: {e})") from None


__all__ = ["check_scenario", "load_scenario_strict"]
