"""Checks of user inputs that must pass before any episode runs (one line per problem).

A scene can be valid as data (:class:`~navkit.scenarios.Scenario` validates its fields on
construction) and still fail when its world is built: an agent with an unknown behaviour
model, or agent parameters the model refuses, are only found when the simulation makes its
agent groups. :func:`check_scenario` builds the world exactly as the first step of
:func:`navkit.sim.run_episode` does, so a command that runs many episodes (``navkit
compare``, ``make reports``) refuses such a scene up front instead of storing every one of
its episodes as an error.

Scenario files themselves are read strictly by :func:`navkit.scenarios.load_scenario`.
"""

from __future__ import annotations

from typing import Any

from navkit.config import ConfigError, NavkitError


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


__all__ = ["check_scenario"]
