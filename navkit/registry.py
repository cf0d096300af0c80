"""Registry of planners and followers by string id, with lazy imports.

Like gymnasium's environment registry, an id maps to a ``"module:Class"`` entry point that
is imported only when the planner is made, so listing planners imports neither torch nor
casadi. Other packages register planners by installing an entry point in the group
``navkit.planners`` (followers: ``navkit.followers``)::

    [project.entry-points."navkit.planners"]
    my_planner = "my_package.module:MyPlanner"

A planner spec may carry options: ``"teb:solver=ipopt,horizon=30"``. Options fill the
planner's ``Config`` dataclass; unknown keys and ill-typed values are errors naming the
known keys.
"""

from __future__ import annotations

import dataclasses
import importlib
from collections.abc import Mapping
from dataclasses import dataclass
from importlib.metadata import entry_points
from typing import Any

from navkit.config import ConfigError, NavkitError
from navkit.planning import Follower, Planner


class UnknownIdError(NavkitError, KeyError):
    """An id that is not registered; the message lists the known ones."""

    def __str__(self) -> str:
        return str(self.args[0])


@dataclass(frozen=True)
class Entry:
    """A registered id: its lazy ``"module:Class"`` import and a one-line description.

    ``distribution`` names the installed package that registered it through the
    ``navkit.planners`` / ``navkit.followers`` entry-point group (``None`` for navkit's own).
    """

    id: str
    entry_point: str
    description: str = ""
    distribution: str | None = None

    def summary(self) -> str:
        """The line ``navkit list`` prints: the description, or for another package's entry
        point its class docstring's first line and the distribution's name."""
        if self.distribution is None:
            return self.description
        try:
            doc = (_load(self).__doc__ or "").strip()
        except Exception as exc:  # shown, not swallowed: the id stays listed with the reason
            return f"(from {self.distribution}; not importable: {type(exc).__name__}: {exc})"
        first = doc.splitlines()[0] if doc else "(no docstring)"
        return f"{first} (from {self.distribution})"


_PLANNERS: dict[str, Entry] = {}
_FOLLOWERS: dict[str, Entry] = {}
_LOADED_EPS = False


def register_planner(id: str, entry_point: str, description: str = "") -> None:
    """Register planner ``id`` as the lazy ``"module:Class"`` ``entry_point``."""
    _PLANNERS[id] = Entry(id, entry_point, description)


def register_follower(id: str, entry_point: str, description: str = "") -> None:
    """Register follower ``id`` as the lazy ``"module:Class"`` ``entry_point``."""
    _FOLLOWERS[id] = Entry(id, entry_point, description)


def _load_entry_points() -> None:
    global _LOADED_EPS
    if _LOADED_EPS:
        return
    _LOADED_EPS = True
    for group, table in (("navkit.planners", _PLANNERS), ("navkit.followers", _FOLLOWERS)):
        for ep in entry_points(group=group):
            dist = getattr(ep, "dist", None)
            name = getattr(dist, "name", None) or getattr(dist, "metadata", {}).get("Name")
            table.setdefault(ep.name, Entry(ep.name, ep.value, "", str(name or "unknown")))


def planner_ids() -> list[str]:
    _load_entry_points()
    return sorted(_PLANNERS)


def follower_ids() -> list[str]:
    _load_entry_points()
    return sorted(_FOLLOWERS)


def planner_entries() -> list[Entry]:
    _load_entry_points()
    return [_PLANNERS[k] for k in sorted(_PLANNERS)]


def follower_entries() -> list[Entry]:
    _load_entry_points()
    return [_FOLLOWERS[k] for k in sorted(_FOLLOWERS)]


def parse_spec(spec: str) -> tuple[str, dict[str, str]]:
    """``"id:key=value,key2=value2"`` -> ``("id", {"key": "value", ...})``."""
    id_, _, rest = spec.strip().partition(":")
    options: dict[str, str] = {}
    if rest:
        for item in rest.split(","):
            key, eq, value = item.partition("=")
            if not eq or not key.strip():
                raise ConfigError(f"{spec!r}: option {item!r} is not of the form key=value")
            options[key.strip()] = value.strip()
    return id_, options


def _load(entry: Entry) -> type:
    mod, _, attr = entry.entry_point.partition(":")
    module = importlib.import_module(mod)  # import errors propagate: never swallowed
    cls: type = getattr(module, attr)
    return cls


def planner_class(id: str) -> type[Planner]:
    _load_entry_points()
    if id not in _PLANNERS:
        raise UnknownIdError(f"unknown planner {id!r}; known planners are {planner_ids()}")
    cls = _load(_PLANNERS[id])
    if not (isinstance(cls, type) and issubclass(cls, Planner)):
        raise NavkitError(f"planner {id!r}: {_PLANNERS[id].entry_point} is not a Planner")
    return cls


def follower_class(id: str) -> type[Follower]:
    _load_entry_points()
    if id not in _FOLLOWERS:
        raise UnknownIdError(f"unknown follower {id!r}; known followers are {follower_ids()}")
    cls = _load(_FOLLOWERS[id])
    if not (isinstance(cls, type) and issubclass(cls, Follower)):
        raise NavkitError(f"follower {id!r}: {_FOLLOWERS[id].entry_point} is not a Follower")
    return cls


def format_spec(id: str, options: Mapping[str, str]) -> str:
    """``("id", {"key": "value"})`` -> ``"id:key=value"``: the inverse of :func:`parse_spec`."""
    return id + (":" + ",".join(f"{k}={v}" for k, v in options.items()) if options else "")


def seed_specs(spec: str) -> tuple[str, ...]:
    """``spec`` and the specs of the further training seeds of the model it names
    (:meth:`Planner.seed_options`), seed 0 (``spec`` itself) first; ``(spec,)`` for a planner
    without further seeds or an unknown id (reported where the planner is made)."""
    id_, options = parse_spec(spec)
    try:
        cls = planner_class(id_)
    except UnknownIdError:
        return (spec,)
    return (spec, *(format_spec(id_, o) for o in cls.seed_options(options)))


def make_planner(spec: str, **overrides: Any) -> Planner:
    """Instantiate a planner from ``"id[:key=value,...]"`` (plus keyword ``overrides``)."""
    id_, options = parse_spec(spec)
    cls = planner_class(id_)
    options.update(overrides)
    try:
        planner = cls(**options)
    except ConfigError as e:
        raise ConfigError(f"planner {id_!r}: {e}") from None
    planner.spec = spec  # type: ignore[attr-defined]
    return planner


DEFAULT_FOLLOWER = "pure_pursuit"
"""Follower of path planners that name none (:attr:`Planner.preferred_follower`)."""


def follower_spec_for(planner: Planner, requested: str | None) -> str:
    """The follower spec that drives ``planner``: ``"none"`` for command planners, else the
    ``requested`` one, else the planner's :attr:`~Planner.preferred_follower`, else
    :data:`DEFAULT_FOLLOWER`."""
    if planner.kind == "command":
        return "none"
    return requested or planner.preferred_follower or DEFAULT_FOLLOWER


def make_follower(spec: str, **overrides: Any) -> Follower:
    """Instantiate a follower from ``"id[:key=value,...]"`` (``spec`` kept on it, as on a
    planner, to label its episodes)."""
    id_, options = parse_spec(spec)
    cls = follower_class(id_)
    options.update(overrides)
    try:
        follower = cls(**options)
    except ConfigError as e:
        raise ConfigError(f"follower {id_!r}: {e}") from None
    follower.spec = spec  # type: ignore[attr-defined]
    return follower


def follower_for(planner: Planner, requested: str | None = None) -> Follower | None:
    """The follower that drives ``planner`` (:func:`follower_spec_for`): None for a command
    planner, else a fresh follower of the ``requested`` spec or the planner's own. What the
    callers of :func:`navkit.sim.run_episode` hand it (``navkit run``, the harness)."""
    spec = follower_spec_for(planner, requested)
    return None if spec == "none" else make_follower(spec)


def config_fields(cls: type) -> list[tuple[str, Any, str]]:
    """``(name, default, type)`` of a planner/follower's options, for ``navkit list``."""
    conf = getattr(cls, "Config", None)
    if conf is None or not dataclasses.is_dataclass(conf):
        return []
    out = []
    for f in dataclasses.fields(conf):
        default = f.default if f.default is not dataclasses.MISSING else None
        out.append((f.name, default, str(f.type)))
    return out


# Built-in planners and followers. Entries whose module is not importable yet stay listed
# with their description; making them raises the import error.
register_planner(
    "straight",
    "navkit.planners.straight:StraightLinePlanner",
    "straight line to the goal, followed by a follower (reference planner)",
)
register_follower(
    "pure_pursuit",
    "navkit.followers.pure_pursuit:PurePursuit",
    "pure pursuit: Ackermann steering law, speed-scaled look-ahead",
)
register_planner(
    "teb",
    "navkit.planners.teb:TebPlanner",
    "TEB-style CasADi trajectory optimiser (fatrop/ipopt); commands from the band",
)
register_planner(
    "teb_path",
    "navkit.planners.teb:TebPathPlanner",
    "TEB-style optimiser; its timed band goes to the follower",
)
register_planner(
    "ompl",
    "navkit.planners.ompl_planner:OmplPlanner",
    "OMPL Dubins planner (BIT*, RRT*, Informed RRT*); path to the follower",
)
register_follower(
    "curvature",
    "navkit.followers.curvature:CurvatureFollower",
    "curvature feedforward with lateral/heading feedback (continuous across path hand-overs)",
)
register_follower(
    "mpc",
    "navkit.followers.mpc:MpcFollower",
    "kinematic-bicycle MPC in CasADi with an LQR terminal cost",
)
register_planner(
    "pathrl",
    "navkit.learned.pathrl_planner:PathRLPlanner",
    "PathRL: SAC policy that outputs Bezier control points (shipped checkpoint)",
)
register_planner(
    "ppo",
    "navkit.learned.velocity_planners:PPOPlanner",
    "PPO velocity policy (Chen et al. 2020 style), direct commands (shipped checkpoint)",
)
register_planner(
    "sac",
    "navkit.learned.velocity_planners:SACPlanner",
    "SAC velocity policy (Haarnoja et al. 2018), direct commands (shipped checkpoint)",
)
register_planner(
    "psd",
    "navkit.learned.velocity_planners:PSDPlanner",
    "PSD-style velocity policy with a pedestrian map (Yao et al. 2021), direct commands "
    "(shipped checkpoint)",
)
