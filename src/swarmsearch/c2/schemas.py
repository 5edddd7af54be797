"""Request models of the C2 API: every body and query parameter, finite and bounded.

The bounds here are the schema's absolute ones (documented in ``/openapi.json``);
the server's own, tighter caps on sizes (nodes, UAVs, missions) come from
:class:`~swarmsearch.c2.settings.ServerSettings` and are checked by the service. UAV
numbers in the API count from 1, like the CLI and the files.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from swarmsearch.errors import SwarmSearchError

#: Largest integer a query or body field takes (SQLite and JSON clients stay exact).
MAX_INT = 2**31 - 1
#: Hard ceilings of the schema (servers cap lower through their settings).
HARD_NODES = 100_000
HARD_UAVS = 1000

Finite = Annotated[float, Field(allow_inf_nan=False)]
Positive = Annotated[float, Field(gt=0, allow_inf_nan=False)]
Seed = Annotated[int, Field(ge=0, le=MAX_INT)]
UavId = Annotated[int, Field(ge=1, le=HARD_UAVS, description="UAV number, counted from 1")]
Seconds = Annotated[float, Field(gt=0, le=1e6, allow_inf_nan=False)]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)


class Error(BaseModel):
    """Every 4xx answer: one clear line."""

    detail: str


class SimOptions(_Strict):
    """The simulator: consumption bias, noise, wind and seed."""

    variability: Annotated[float, Field(ge=0, lt=1)] = 0.15
    noise: Annotated[float, Field(ge=0, lt=1)] = 0.03
    wind: tuple[
        Annotated[float, Field(ge=-100, le=100)], Annotated[float, Field(ge=-100, le=100)]
    ] = (0.0, 0.0)
    seed: Seed = 0


class MavlinkOptions(BaseModel):
    """Real vehicles over MAVLink (see docs/c2.md); other keys go to the backend."""

    model_config = ConfigDict(extra="allow", allow_inf_nan=False)

    connections: (
        Annotated[
            list[Annotated[str, Field(max_length=200)]], Field(min_length=1, max_length=HARD_UAVS)
        ]
        | dict[Annotated[str, Field(max_length=8)], Annotated[str, Field(max_length=200)]]
    )
    timeout: Annotated[float, Field(gt=0, le=600)] | None = None
    stale_after: Annotated[float, Field(gt=0, le=600)] | None = None
    arm: bool | None = None
    home_radius: Annotated[float, Field(gt=0, le=10_000)] | None = None


class InstanceBody(_Strict):
    """The instance file format (``swarmsearch`` instance JSON)."""

    nodes: Annotated[
        list[
            tuple[
                Annotated[float, Field(ge=-1e7, le=1e7)], Annotated[float, Field(ge=-1e7, le=1e7)]
            ]
        ],
        Field(min_length=1, max_length=HARD_NODES, description="[x, y] in metres"),
    ]
    source: Annotated[int, Field(ge=0, le=HARD_NODES)]
    speed: Annotated[float, Field(gt=0, le=1000, description="m/s")]
    budgets: Annotated[
        list[Annotated[float, Field(gt=0, le=1e6)]],
        Field(min_length=1, max_length=HARD_UAVS, description="flight time of each UAV, s"),
    ]
    scores: (
        Annotated[list[Annotated[float, Field(ge=0, le=1e9)]], Field(max_length=HARD_NODES)] | None
    ) = None
    starts: (
        Annotated[list[Annotated[int, Field(ge=0, le=HARD_NODES)]], Field(max_length=HARD_UAVS)]
        | None
    ) = None
    name: Annotated[str, Field(max_length=200)] = ""
    frame: dict[str, Any] | None = None
    meta: dict[str, Any] | None = None


_GRID = ("rows", "cols")
_RANDOM = ("nodes",)
_GEN = ("width", "height", "n_uavs", "budget_min", "budget_max", "speed", "rng")
_GEO = ("launch", "budgets", "spacing", "altitude", "speed", "exclusions")


class MissionRequest(_Strict):
    """Create a mission: exactly one of ``instance``, ``generator`` or ``geojson``.

    ``generator`` takes its fields at the top level (``rows``, ``cols`` or ``nodes``,
    ``width``, ``height``, ``n_uavs``, ``budget_min``, ``budget_max`` in minutes,
    ``speed``, ``rng``); ``geojson`` takes ``launch``, ``budgets`` (s), ``spacing`` (m)
    and optionally ``altitude``, ``speed``, ``exclusions``.
    """

    instance: InstanceBody | None = None
    generator: Literal["grid", "random"] | None = None
    geojson: dict[str, Any] | None = Field(None, description="a GeoJSON (Multi)Polygon area")
    # generator fields
    rows: Annotated[int, Field(ge=1, le=1000)] | None = None
    cols: Annotated[int, Field(ge=1, le=1000)] | None = None
    nodes: Annotated[int, Field(ge=2, le=HARD_NODES)] | None = None
    width: Annotated[float, Field(gt=0, le=1e6, description="m")] | None = None
    height: Annotated[float, Field(gt=0, le=1e6, description="m")] | None = None
    n_uavs: Annotated[int, Field(ge=1, le=HARD_UAVS)] | None = None
    budget_min: Annotated[float, Field(gt=0, le=1e4, description="minutes")] | None = None
    budget_max: Annotated[float, Field(gt=0, le=1e4, description="minutes")] | None = None
    rng: Seed | None = None
    # geojson fields
    launch: (
        tuple[Annotated[float, Field(ge=-90, le=90)], Annotated[float, Field(ge=-180, le=180)]]
        | None
    ) = Field(None, description="[lat, lon] in degrees")
    budgets: (
        Annotated[
            list[Annotated[float, Field(gt=0, le=1e6)]], Field(min_length=1, max_length=HARD_UAVS)
        ]
        | None
    ) = None
    spacing: Annotated[float, Field(ge=1, le=10_000, description="m")] | None = None
    altitude: Annotated[float, Field(gt=0, le=10_000, description="m above launch")] | None = None
    speed: Annotated[float, Field(gt=0, le=1000, description="m/s")] | None = None
    exclusions: dict[str, Any] | None = None
    # settings
    name: Annotated[str, Field(max_length=200)] = ""
    planner: Annotated[str, Field(max_length=32)] = "dp"
    reserve: Annotated[float, Field(ge=0, lt=1)] = 0.1
    replan_every: Annotated[float, Field(ge=1, le=86_400, description="s of mission time")] = 30.0
    seed: Seed = 0
    lost_after: Annotated[float, Field(ge=0.5, le=3600, description="s of silence")] = 5.0
    telemetry_every: Annotated[float, Field(ge=0.1, le=3600, description="s")] = 1.0
    replan_time_limit: Annotated[float, Field(ge=0.1, le=120, description="s")] = 2.0
    fleet: Literal["sim", "mavlink"] = "sim"
    sim: SimOptions | None = None
    mavlink: MavlinkOptions | None = None
    start: bool = False

    @model_validator(mode="after")
    def _one_source(self) -> MissionRequest:
        given = [k for k in ("instance", "generator", "geojson") if getattr(self, k) is not None]
        if len(given) != 1:
            raise ValueError(
                "give exactly one of 'instance' (the instance file format), 'generator' "
                '(e.g. {"generator": "grid", "rows": 8, ...}) or \'geojson\' (an area)'
            )
        allowed = {
            "instance": (),
            "generator": (*(_GRID if self.generator == "grid" else _RANDOM), *_GEN),
            "geojson": _GEO,
        }[given[0]]
        for key in (*_GRID, *_RANDOM, *_GEN, *_GEO):
            if key in self.model_fields_set and key not in allowed:
                raise ValueError(f"unknown field {key!r} with {given[0]} ({', '.join(allowed)})")
        if given[0] == "geojson":
            missing = [k for k in ("launch", "budgets", "spacing") if getattr(self, k) is None]
            if missing:
                raise ValueError(f"geojson: {missing[0]!r} is needed ({', '.join(_GEO)})")
        if self.mavlink is not None and self.fleet != "mavlink":
            raise ValueError('\'mavlink\' options need "fleet": "mavlink"')
        if self.fleet == "mavlink" and self.sim is not None:
            raise ValueError('\'sim\' options need "fleet": "sim"')
        lo, hi = self.budget_min, self.budget_max
        if lo is not None and hi is not None and lo > hi:
            raise ValueError(f"budget_min {lo} is above budget_max {hi}")
        return self

    def settings(self) -> dict[str, Any]:
        """The engine settings (stored with the mission)."""
        keys: tuple[str, ...] = ("planner", "reserve", "replan_every", "seed", "lost_after")
        keys += ("telemetry_every", "replan_time_limit")
        return {k: getattr(self, k) for k in keys}


class Wind(_Strict):
    """The wind to plan with, from the operator or a forecast: either ``wind`` (the vector
    ``[wx, wy]`` in m/s the air moves towards, east/north) or ``speed`` with ``from_deg``
    (meteorological: where it blows from, degrees true)."""

    wind: (
        Annotated[list[Annotated[float, Field(ge=-100, le=100)]], Field(min_length=2, max_length=2)]
        | None
    ) = None
    speed: Annotated[float, Field(ge=0, le=100, description="m/s")] | None = None
    from_deg: Annotated[float, Field(ge=0, le=360, description="degrees true")] | None = None

    @model_validator(mode="after")
    def _one_form(self) -> Wind:
        if (self.wind is None) == (self.speed is None or self.from_deg is None):
            raise ValueError("give either 'wind' [wx, wy] or both 'speed' and 'from_deg'")
        return self

    def vector(self) -> tuple[float, float]:
        """``(wx, wy)`` in m/s."""
        if self.wind is not None:
            return (float(self.wind[0]), float(self.wind[1]))
        from swarmsearch.flight import wind_from

        assert self.speed is not None and self.from_deg is not None
        return wind_from(self.speed, self.from_deg)


class Fault(_Strict):
    """A simulator fault: ``battery_drop`` (``amount``, fraction of a full battery),
    ``lost``, ``return_early`` (these three name a ``uav``) or ``join`` (``budget`` s)."""

    kind: Literal["battery_drop", "lost", "return_early", "join"]
    uav: UavId | None = None
    amount: Annotated[float, Field(gt=0, le=1)] | None = None
    budget: Annotated[float, Field(gt=0, le=1e6, description="s of flight")] | None = None

    @model_validator(mode="after")
    def _fields(self) -> Fault:
        if self.kind == "join":
            if self.uav is not None or self.amount is not None:
                raise ValueError("join: takes only 'budget'")
        else:
            if self.uav is None:
                raise ValueError(f"{self.kind}: 'uav' is needed (a UAV number from 1)")
            if self.budget is not None or (self.amount is not None and self.kind != "battery_drop"):
                raise ValueError(
                    f"{self.kind}: takes 'uav'"
                    + (" and 'amount'" if self.kind == "battery_drop" else "")
                )
        return self


def error_line(err: ValidationError | list[Any]) -> str:
    """One clear line from pydantic's (or FastAPI's) validation errors."""
    errors = err.errors() if isinstance(err, ValidationError) else err
    parts = []
    for e in errors[:3]:
        loc = [str(p) for p in e.get("loc", ()) if p not in ("body", "query", "path")]
        where = ".".join(loc)
        if e.get("type") == "extra_forbidden":
            parts.append(f"unknown field {loc[-1] if loc else '?'!r}")
            continue
        msg = str(e.get("msg", "invalid")).removeprefix("Value error, ")
        parts.append(f"{where}: {msg}" if where else msg)
    more = f" (and {len(errors) - 3} more)" if len(errors) > 3 else ""
    return "; ".join(parts) + more


def parse(model: type[BaseModel], data: Any) -> Any:
    """``model`` from JSON-like data, or one clear :class:`SwarmSearchError`."""
    if isinstance(data, model):
        return data
    try:
        return model.model_validate(data)
    except ValidationError as err:
        raise SwarmSearchError(error_line(err)) from None
