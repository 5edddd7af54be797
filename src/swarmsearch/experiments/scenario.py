"""What an experiment is: networks, fleet sizes, a budget distribution, planners and runs.

An :class:`Experiment` is plain data (it round-trips through ``config.json``); every
instance of it is rebuilt from ``(experiment, network index, draw, fleet size)`` alone
by :func:`build_instance`, with random streams
``SeedSequence(seed, spawn_key=(network, draw, ...))`` - the same children
``SeedSequence(seed).spawn(...)`` hands out - so a draw never depends on which worker
runs it, nor on how many draws or networks there are.

Within one draw the network is shared by every fleet size (common random numbers);
the budgets are drawn per fleet size.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from swarmsearch import generators
from swarmsearch.errors import SwarmSearchError
from swarmsearch.instance import Instance
from swarmsearch.planners import get_planner, planner_names

#: The paper's heuristics, in the order of its figures.
PAPER_ALGORITHMS = ("cv-opt", "cv-ax", "gb", "dp")

#: Stream labels inside one draw's spawn key.
_NETWORK_STREAM, _BUDGET_STREAM, _PLANNER_STREAM = 0, 1, 2


class ConfigError(SwarmSearchError):
    """An experiment configuration is malformed; the message names the field."""


@dataclasses.dataclass(frozen=True)
class Network:
    """One network family: a fixed grid or a fresh uniform random network per draw.

    Attributes
    ----------
    name
        Label used in tables and figures (``grid``, ``random``, ...).
    kind
        ``"grid"`` or ``"random"``.
    width, height
        Size of the area in metres; the source is at the corner ``(0, 0)``.
    rows, cols
        Grid size (``kind="grid"``), see :func:`swarmsearch.generators.grid`.
    nodes
        Number of nodes, the source included (``kind="random"``).
    """

    name: str
    kind: str
    width: float
    height: float
    rows: int = 0
    cols: int = 0
    nodes: int = 0

    @property
    def size(self) -> int:
        """Number of nodes of every instance of this network."""
        return self.rows * self.cols if self.kind == "grid" else self.nodes


@dataclasses.dataclass(frozen=True)
class Experiment:
    """A Monte Carlo experiment.

    Attributes
    ----------
    name
        Label (``paper`` for the paper's evaluation).
    networks
        The network families.
    fleets
        Fleet sizes ``K``.
    budget_min, budget_max
        Each UAV's budget is drawn from ``U[budget_min, budget_max]`` minutes.
    speed
        Cruise speed in m/s.
    runs
        Monte Carlo draws per (network, fleet size).
    seed
        Root seed.
    algorithms
        Registered planner names.
    time_limit
        Seconds, given to the planners that take a time limit (``None``: their default).
    options
        Extra keyword options per planner name (see ``PlannerSpec.options``), e.g.
        ``{"swarm": {"iterations": 2000}}`` to make an anytime planner reproducible.
    """

    name: str
    networks: tuple[Network, ...]
    fleets: tuple[int, ...]
    budget_min: float
    budget_max: float
    speed: float
    runs: int
    seed: int
    algorithms: tuple[str, ...]
    time_limit: float | None = None
    options: Mapping[str, Mapping[str, Any]] = dataclasses.field(default_factory=dict)

    def __post_init__(self) -> None:
        validate(self)

    # -- identity -------------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form, stored as ``config.json`` next to the results."""
        out = dataclasses.asdict(self)
        out["networks"] = [dataclasses.asdict(n) for n in self.networks]
        out["fleets"] = list(self.fleets)
        out["algorithms"] = list(self.algorithms)
        if self.options:
            out["options"] = {name: dict(opts) for name, opts in self.options.items()}
        else:
            del out["options"]
        return out

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> Experiment:
        """Inverse of :meth:`to_dict`."""
        fields = dict(data)
        fields["networks"] = tuple(Network(**n) for n in data["networks"])
        fields["fleets"] = tuple(data["fleets"])
        fields["algorithms"] = tuple(data["algorithms"])
        fields["options"] = dict(data.get("options", {}))
        return cls(**fields)

    @property
    def n_plans(self) -> int:
        """Number of plans of the whole experiment."""
        return len(self.networks) * len(self.fleets) * self.runs * len(self.algorithms)


def default_algorithms() -> tuple[str, ...]:
    """The paper's heuristics, plus ``swarm`` when such a planner is registered."""
    return PAPER_ALGORITHMS + (("swarm",) if "swarm" in planner_names() else ())


def paper_experiment(
    runs: int = 100,
    seed: int = 0,
    algorithms: Sequence[str] | None = None,
    time_limit: float | None = None,
) -> Experiment:
    """The paper's evaluation: a 20 x 30 grid and 600 random nodes over 2000 m x 3000 m,
    4, 5 and 6 UAVs at 10 m/s with budgets ``U[20, 30]`` minutes."""
    return Experiment(
        name="paper",
        networks=(
            Network("grid", "grid", 2000.0, 3000.0, rows=20, cols=30),
            Network("random", "random", 2000.0, 3000.0, nodes=600),
        ),
        fleets=(4, 5, 6),
        budget_min=20.0,
        budget_max=30.0,
        speed=10.0,
        runs=runs,
        seed=seed,
        algorithms=tuple(algorithms) if algorithms is not None else default_algorithms(),
        time_limit=time_limit,
    )


def is_paper_setup(exp: Experiment) -> bool:
    """Whether the experiment has the paper's networks, fleets, budgets and speed."""
    ref = paper_experiment(runs=1, algorithms=exp.algorithms or PAPER_ALGORITHMS)
    same = ("networks", "fleets", "budget_min", "budget_max", "speed")
    return all(getattr(exp, f) == getattr(ref, f) for f in same)


# -- instances ---------------------------------------------------------------------------------
def _stream(exp: Experiment, network: int, draw: int, *key: int) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence(exp.seed, spawn_key=(network, draw, *key)))


def build_instance(exp: Experiment, network: int, draw: int, n_uavs: int) -> Instance:
    """Instance of draw ``draw`` of network ``network`` (an index) for ``n_uavs`` UAVs."""
    net = exp.networks[network]
    budgets = generators.draw_budgets(
        n_uavs, exp.budget_min, exp.budget_max, _stream(exp, network, draw, _BUDGET_STREAM, n_uavs)
    )
    if net.kind == "grid":
        inst = generators.grid(net.rows, net.cols, net.width, net.height, speed=exp.speed, rng=0)
    else:
        inst = generators.random(
            net.nodes,
            net.width,
            net.height,
            speed=exp.speed,
            rng=_stream(exp, network, draw, _NETWORK_STREAM),
        )
    return inst.replace(budgets=budgets, starts=None, name=f"{net.name} draw {draw}, {n_uavs} UAVs")


def planner_rng(exp: Experiment, network: int, draw: int, n_uavs: int) -> np.random.Generator:
    """The random stream a (randomised) planner gets on this draw: the same for each planner."""
    return _stream(exp, network, draw, _PLANNER_STREAM, n_uavs)


# -- validation --------------------------------------------------------------------------------
def _fail(field: str, message: str) -> ConfigError:
    return ConfigError(f"{field}: {message}")


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def validate(exp: Experiment) -> None:
    """Raise :class:`ConfigError` naming the first bad field of ``exp``."""
    if not isinstance(exp.name, str) or not exp.name:
        raise _fail("name", "must be a non-empty string")
    if not exp.networks:
        raise _fail("networks", "at least one network is needed")
    names = [n.name for n in exp.networks]
    for i, net in enumerate(exp.networks):
        _validate_network(net, f"networks[{i}]")
        if names.count(net.name) > 1:
            raise _fail(f"networks[{i}].name", f"{net.name!r} is used twice")
    if not exp.fleets:
        raise _fail("fleets", "at least one fleet size is needed")
    for k in exp.fleets:
        if isinstance(k, bool) or not isinstance(k, int) or k < 1:
            raise _fail("fleets", f"fleet sizes must be integers >= 1, got {k!r}")
    if len(set(exp.fleets)) != len(exp.fleets):
        raise _fail("fleets", "a fleet size is listed twice")
    for field in ("budget_min", "budget_max"):
        value = getattr(exp, field)
        if not _is_number(value) or value < 0:
            raise _fail(field, f"must be a number of minutes >= 0, got {value!r}")
    if exp.budget_min > exp.budget_max:
        raise _fail("budget", f"min {exp.budget_min} is larger than max {exp.budget_max}")
    if not _is_number(exp.speed) or exp.speed <= 0:
        raise _fail("speed", f"must be a positive number of m/s, got {exp.speed!r}")
    if isinstance(exp.runs, bool) or not isinstance(exp.runs, int) or exp.runs < 1:
        raise _fail("runs", f"must be an integer >= 1, got {exp.runs!r}")
    if isinstance(exp.seed, bool) or not isinstance(exp.seed, int) or exp.seed < 0:
        raise _fail("seed", f"must be an integer >= 0, got {exp.seed!r}")
    if exp.time_limit is not None and (not _is_number(exp.time_limit) or exp.time_limit <= 0):
        raise _fail("time_limit", f"must be a positive number of seconds, got {exp.time_limit!r}")
    _validate_algorithms(exp)


def _validate_network(net: Network, field: str) -> None:
    if not isinstance(net.name, str) or not net.name or "," in net.name:
        raise _fail(f"{field}.name", "must be a non-empty string without commas")
    if net.kind not in ("grid", "random"):
        raise _fail(f"{field}.type", f"must be 'grid' or 'random', got {net.kind!r}")
    for dim in ("width", "height"):
        value = getattr(net, dim)
        if not _is_number(value) or value <= 0:
            raise _fail(f"{field}.{dim}", f"must be a positive number of metres, got {value!r}")
    sizes = ("rows", "cols") if net.kind == "grid" else ("nodes",)
    for size in sizes:
        value = getattr(net, size)
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise _fail(f"{field}.{size}", f"must be an integer >= 1, got {value!r}")
    if net.size < 2:
        raise _fail(field, "a network needs at least 2 nodes")


def _validate_algorithms(exp: Experiment) -> None:
    known = planner_names()
    if not exp.algorithms:
        raise _fail("algorithms", "at least one algorithm is needed")
    for name in exp.algorithms:
        if name not in known:
            raise _fail(
                "algorithms", f"unknown algorithm {name!r} (choose from: {', '.join(known)})"
            )
    if len(set(exp.algorithms)) != len(exp.algorithms):
        raise _fail("algorithms", "an algorithm is listed twice")
    if not isinstance(exp.options, Mapping):
        raise _fail("options", "must be a table of tables, e.g. [options.swarm]")
    for name, opts in exp.options.items():
        if name not in exp.algorithms:
            raise _fail(f"options.{name}", f"{name!r} is not among the algorithms")
        if not isinstance(opts, Mapping):
            raise _fail(f"options.{name}", "must be a table of option = value")
        allowed = get_planner(name).options
        for key in opts:
            if key not in allowed:
                listed = ", ".join(allowed) if allowed else "none"
                raise _fail(f"options.{name}", f"{name} has no option {key!r} (options: {listed})")
    for name in exp.algorithms:
        spec = get_planner(name)
        largest = max(n.size for n in exp.networks)
        if spec.max_nodes is not None and largest > spec.max_nodes:
            raise _fail(
                "algorithms",
                f"{name} is limited to {spec.max_nodes} nodes, a network has {largest}",
            )


# -- TOML ----------------------------------------------------------------------------------------
_TOP_KEYS = {
    "options",
    "name",
    "runs",
    "seed",
    "fleets",
    "speed",
    "algorithms",
    "time_limit",
    "budget",
    "networks",
}
_NETWORK_KEYS = {
    "grid": {"name", "type", "rows", "cols", "width", "height"},
    "random": {"name", "type", "nodes", "width", "height"},
}


def _check_keys(table: Mapping[str, Any], allowed: set[str], field: str) -> None:
    unknown = sorted(set(table) - allowed)
    if unknown:
        where = f"{field}: " if field else ""
        raise ConfigError(
            f"{where}unknown key {unknown[0]!r} (known keys: {', '.join(sorted(allowed))})"
        )


def _budget(table: Any) -> tuple[float, float]:
    if not isinstance(table, Mapping):
        raise _fail("budget", 'must be a table, e.g. [budget] distribution = "uniform"')
    kind = table.get("distribution", "uniform")
    if kind == "uniform":
        _check_keys(table, {"distribution", "min", "max"}, "budget")
        for key in ("min", "max"):
            if key not in table:
                raise _fail(f"budget.{key}", "missing (minutes)")
        return table["min"], table["max"]
    if kind == "fixed":
        _check_keys(table, {"distribution", "minutes"}, "budget")
        if "minutes" not in table:
            raise _fail("budget.minutes", "missing")
        return table["minutes"], table["minutes"]
    raise _fail("budget.distribution", f"must be 'uniform' or 'fixed', got {kind!r}")


def _network(table: Any, i: int) -> Network:
    field = f"networks[{i}]"
    if not isinstance(table, Mapping):
        raise _fail(field, "must be a table ([[networks]])")
    kind = table.get("type")
    if kind not in _NETWORK_KEYS:
        raise _fail(f"{field}.type", f"must be 'grid' or 'random', got {kind!r}")
    _check_keys(table, _NETWORK_KEYS[kind], field)
    required = ("rows", "cols") if kind == "grid" else ("nodes",)
    for key in ("width", "height", *required):
        if key not in table:
            raise _fail(f"{field}.{key}", "missing")
    return Network(
        name=table.get("name", kind),
        kind=kind,
        width=table["width"],
        height=table["height"],
        rows=table.get("rows", 0),
        cols=table.get("cols", 0),
        nodes=table.get("nodes", 0),
    )


def experiment_from_toml(data: Mapping[str, Any]) -> Experiment:
    """Build an experiment from a parsed TOML document (format: ``examples/experiment.toml``)."""
    _check_keys(data, _TOP_KEYS, "")
    networks = data.get("networks")
    if not isinstance(networks, list) or not networks:
        raise _fail("networks", "at least one [[networks]] table is needed")
    fleets = data.get("fleets")
    if isinstance(fleets, int) and not isinstance(fleets, bool):
        fleets = [fleets]
    if not isinstance(fleets, list):
        raise _fail("fleets", "missing: a list of fleet sizes, e.g. fleets = [4, 5, 6]")
    algorithms = data.get("algorithms")
    if algorithms is None:
        algorithms = list(default_algorithms())
    if not isinstance(algorithms, list) or not all(isinstance(a, str) for a in algorithms):
        raise _fail("algorithms", "must be a list of planner names")
    if "budget" not in data:
        raise _fail("budget", 'missing: e.g. [budget] distribution = "uniform", min = 20, max = 30')
    low, high = _budget(data["budget"])
    speed = data.get("speed", 10.0)
    time_limit = data.get("time_limit")
    floats = {"budget.min": low, "budget.max": high, "speed": speed, "time_limit": time_limit}
    for field, value in floats.items():
        if value is not None and not _is_number(value):
            raise _fail(field, f"must be a number, got {value!r}")
    return Experiment(
        name=data.get("name", "experiment"),
        networks=tuple(_network(t, i) for i, t in enumerate(networks)),
        fleets=tuple(fleets),
        budget_min=float(low),
        budget_max=float(high),
        speed=float(speed),
        runs=data.get("runs", 10),
        seed=data.get("seed", 0),
        algorithms=tuple(algorithms),
        time_limit=None if time_limit is None else float(time_limit),
        options=data.get("options", {}),
    )


def load_experiment(path: str | Path) -> Experiment:
    """Read and validate an experiment TOML file."""
    path = Path(path)
    try:
        with path.open("rb") as fh:
            data = tomllib.load(fh)
    except FileNotFoundError:
        raise SwarmSearchError(f"{path}: no such file") from None
    except OSError as err:
        raise SwarmSearchError(f"{path}: cannot read: {err}") from None
    except tomllib.TOMLDecodeError as err:
        raise SwarmSearchError(f"{path}: not valid TOML: {err}") from None
    try:
        return experiment_from_toml(data)
    except ConfigError as err:
        raise ConfigError(f"{path}: {err}") from None
