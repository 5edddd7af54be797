"""A simulated fleet: flies uploaded routes by the instance's flight model, drains
batteries imperfectly.

Each UAV flies the same model the planner used (:mod:`swarmsearch.flight`, called
here rather than re-derived): it climbs for its take-off time, holds its airspeed
``speeds[k]`` on every leg and crabs into the wind so its track stays on the leg (the
ground speed of the wind triangle), hovers ``waypoint_time`` at each waypoint it
reaches, and descends for its landing time back at the source. The wind is the
instance's unless the ``wind`` option sets the true one (which the planner may not
know), and optional gusts add a seeded random wind on top at every step.

Battery energy is counted in seconds of flight per the model (a full battery holds
the UAV's budget ``B(k)``): one second in the air costs one second of battery, times
a seeded per-UAV consumption bias drawn from ``U[1 - variability, 1 + variability]``
and a little seeded noise per step. Faults are injected on command. Nothing here
reads the wall clock: :meth:`SimFleet.advance` moves time on by exactly ``dt``, so
tests step it deterministically. Telemetry reports the ground velocity, airspeed and
heading, as MAVLink vehicles do (``VFR_HUD``, ``GLOBAL_POSITION_INT``), unless the
``air_data`` option is off.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from swarmsearch import flight
from swarmsearch.errors import SwarmSearchError
from swarmsearch.instance import Instance
from swarmsearch.vehicles.protocol import Telemetry

FAULTS = ("battery_drop", "lost", "return_early", "join")


@dataclasses.dataclass
class SimVehicle:
    """One simulated UAV."""

    uav: int
    x: float
    y: float
    capacity: float
    energy: float
    bias: float
    mode: str = "idle"
    targets: list[int] = dataclasses.field(default_factory=list)
    silent: bool = False
    reached: list[int] = dataclasses.field(default_factory=list)
    speed: float = 0.0  # cruise airspeed, m/s (0 in a snapshot from before speeds: the default)
    takeoff_time: float = 0.0
    landing_time: float = 0.0
    airborne: bool = False
    climb: float = 0.0  # seconds of take-off left
    dwell: float = 0.0  # seconds of waypoint overhead left
    descent: float = 0.0  # seconds of landing left
    velocity: tuple[float, float] = (0.0, 0.0)  # ground velocity at the end of the last step
    #: Via-points still to fly before the next target (a leg routed around no-fly zones),
    #: or ``None`` when the route to the current target is not worked out yet.
    via: list[list[float]] | None = None
    #: Where the straight segment being flown began (``None`` before it starts): over
    #: terrain its climb is spread along it, as an autopilot flies the 3-D line.
    segment_start: list[float] | None = None


class SimFleet:
    """The simulator backend (see the module docstring).

    Parameters
    ----------
    instance
        The mission's instance: node coordinates, source, speed and one UAV per budget,
        each starting at its start node with a full battery.
    variability
        Half-width of the per-UAV consumption bias (0.15: actual drain within ±15 %).
    noise
        Half-width of the per-step multiplicative noise on the drain.
    wind
        The true wind vector ``(wx, wy)`` in m/s (blowing towards); default the
        instance's.
    gust
        Standard deviation in m/s of a random wind added to each component at every
        step (default 0); the total is kept below 95 % of the slowest airspeed.
    air_data
        Whether telemetry reports ground velocity, airspeed and heading.
    seed
        Seed of the biases, the noise and the gusts.
    """

    kind = "sim"

    def __init__(
        self,
        instance: Instance,
        variability: float = 0.15,
        noise: float = 0.03,
        wind: Sequence[float] | None = None,
        seed: int = 0,
        gust: float = 0.0,
        air_data: bool = True,
    ) -> None:
        if not 0 <= variability < 1 or not 0 <= noise < 1:
            raise SwarmSearchError("sim: variability and noise must be in [0, 1)")
        if wind is None:
            wind = instance.wind
        if len(wind) != 2 or not all(math.isfinite(float(w)) for w in wind):
            raise SwarmSearchError("sim: wind must be a pair [wx, wy] of m/s")
        if not (math.isfinite(gust) and 0 <= gust <= flight_limit(instance)):
            raise SwarmSearchError("sim: gust must be a number of m/s in [0, the slowest airspeed)")
        self.coords = np.asarray(instance.coords, dtype=np.float64)
        self.instance = instance  # for the routes around no-fly zones (leg_route)
        self.source = instance.source
        self.speed = float(instance.speed)
        self.defaults = (
            float(instance.speed),
            max(instance.takeoff_time),
            max(instance.landing_time),
        )
        self.waypoint_time = float(instance.waypoint_time)
        self.variability = float(variability)
        self.noise = float(noise)
        self.wind = (float(wind[0]), float(wind[1]))
        self.gust = float(gust)
        self.air_data = bool(air_data)
        if math.hypot(*self.wind) >= min(instance.speeds):
            raise SwarmSearchError("sim: the wind must be slower than every UAV's airspeed")
        self.seed = int(seed)
        self.rng = np.random.default_rng(seed)
        self.vehicles: list[SimVehicle] = []
        for k, budget in enumerate(instance.budgets):
            x, y = self.coords[instance.starts[k]]
            v = self._add(float(x), float(y), float(budget))
            v.speed = float(instance.speeds[k])
            v.takeoff_time = float(instance.takeoff_time[k])
            v.landing_time = float(instance.landing_time[k])
            v.airborne = instance.starts[k] != instance.source

    @classmethod
    def from_options(cls, instance: Instance, options: Mapping[str, Any]) -> SimFleet:
        """Build from the ``sim`` object of a mission request."""
        known = {"variability", "noise", "wind", "seed", "gust", "air_data"}
        unknown = sorted(set(options) - known)
        if unknown:
            raise SwarmSearchError(f"sim: unknown option {unknown[0]!r} (known: {sorted(known)})")
        wind = options.get("wind")
        try:
            return cls(
                instance,
                variability=float(options.get("variability", 0.15)),
                noise=float(options.get("noise", 0.03)),
                wind=None if wind is None else [float(w) for w in wind],
                seed=int(options.get("seed", 0)),
                gust=float(options.get("gust", 0.0)),
                air_data=bool(options.get("air_data", True)),
            )
        except (TypeError, ValueError) as err:
            raise SwarmSearchError(f"sim: bad option: {err}") from None

    def _add(self, x: float, y: float, capacity: float) -> SimVehicle:
        """A new vehicle with the fleet's default speed and take-off/landing times."""
        lo, hi = 1.0 - self.variability, 1.0 + self.variability
        bias = float(self.rng.uniform(lo, hi)) if hi > lo else 1.0
        speed, takeoff, landing = self.defaults
        v = SimVehicle(len(self.vehicles), x, y, capacity, capacity, bias, speed=speed)
        v.takeoff_time, v.landing_time = takeoff, landing
        self.vehicles.append(v)
        return v

    def _vehicle(self, uav: int) -> SimVehicle:
        if not 0 <= uav < len(self.vehicles):
            raise SwarmSearchError(f"unknown UAV {uav + 1} (UAVs 1..{len(self.vehicles)})")
        return self.vehicles[uav]

    # -- commands ------------------------------------------------------------------------------
    def upload(self, uav: int, route: Sequence[int]) -> None:
        v = self._vehicle(uav)
        if v.mode in ("depleted", "landed") or v.silent:
            return
        v.targets = [int(r) for r in route] or [self.source]
        v.via = v.segment_start = None
        v.mode = "mission"
        v.descent = 0.0  # a UAV landing at the source stays up and flies the new route
        self._take_off(v)

    def hold(self, uav: int) -> None:
        v = self._vehicle(uav)
        if v.mode in ("mission", "rtl"):
            v.mode = "hold"

    def rtl(self, uav: int) -> None:
        v = self._vehicle(uav)
        if v.mode in ("mission", "hold", "rtl") and not v.silent:
            v.targets = [self.source]
            v.via = v.segment_start = None
            v.mode = "rtl"
            v.dwell = 0.0

    def _take_off(self, v: SimVehicle) -> None:
        if not v.airborne:
            v.airborne, v.climb = True, v.takeoff_time

    def inject(self, fault: Mapping[str, Any]) -> dict[str, Any]:
        """Inject a fault: ``{"kind": ..., "uav": k, ...}``.

        Kinds: ``battery_drop`` (``amount``: fraction of a full battery, default 0.25),
        ``lost`` (the UAV stops answering), ``return_early`` (it turns home on its own),
        ``join`` (a new UAV at the source, ``budget`` seconds, default the mean).
        """
        kind = fault.get("kind")
        if kind not in FAULTS:
            raise SwarmSearchError(f"unknown fault {kind!r} (choose from: {', '.join(FAULTS)})")
        if kind == "join":
            budget = fault.get("budget", float(np.mean([v.capacity for v in self.vehicles])))
            if isinstance(budget, bool) or not isinstance(budget, (int, float)) or budget <= 0:
                raise SwarmSearchError(f"join: budget must be a positive number, got {budget!r}")
            x, y = self.coords[self.source]
            new = self._add(float(x), float(y), float(budget))
            return {"kind": kind, "uav": new.uav, "budget": float(budget)}
        uav = fault.get("uav")
        if isinstance(uav, bool) or not isinstance(uav, int):
            raise SwarmSearchError(f"{kind}: 'uav' must be a UAV index, got {uav!r}")
        v = self._vehicle(uav)
        if kind == "battery_drop":
            amount = fault.get("amount", 0.25)
            if isinstance(amount, bool) or not isinstance(amount, (int, float)):
                raise SwarmSearchError("battery_drop: 'amount' must be a number")
            if not 0 < amount <= 1:
                raise SwarmSearchError(f"battery_drop: amount must be in (0, 1], got {amount}")
            v.energy -= float(amount) * v.capacity
            return {"kind": kind, "uav": uav, "amount": float(amount)}
        if kind == "lost":
            v.silent = True
        elif kind == "return_early":
            self.rtl(uav)
        return {"kind": kind, "uav": uav}

    # -- time ----------------------------------------------------------------------------------
    def advance(self, dt: float) -> list[Telemetry]:
        """Move every vehicle on by ``dt`` seconds; report from those that answer."""
        wind = self._wind_now()
        out = []
        for v in self.vehicles:
            if v.silent:
                continue  # a lost UAV neither flies on in the model nor answers
            jitter = 1.0 + float(self.rng.uniform(-self.noise, self.noise)) if self.noise else 1.0
            v.velocity = (0.0, 0.0)
            self._fly(v, dt, v.bias * jitter, wind)
            if v.energy <= 0 and v.mode not in ("landed", "idle"):
                v.mode, v.energy = "depleted", 0.0
            tel = Telemetry(
                v.uav, v.x, v.y, max(v.energy, 0.0) / v.capacity, v.capacity, v.mode, v.reached
            )
            if self.air_data and v.airborne and v.mode != "depleted":
                tel.velocity = v.velocity
                tel.airspeed, tel.heading = _air(v.velocity, wind)
            out.append(tel)
            v.reached = []
        return out

    def _wind_now(self) -> tuple[float, float]:
        """The wind of this step: the steady wind plus a seeded gust (kept flyable)."""
        if not self.gust:
            return self.wind
        gx, gy = self.rng.normal(0.0, self.gust, size=2)
        wx, wy = self.wind[0] + float(gx), self.wind[1] + float(gy)
        slowest = min((v.speed for v in self.vehicles), default=self.speed)
        strength, cap = math.hypot(wx, wy), 0.95 * slowest
        if strength > cap:
            wx, wy = wx * cap / strength, wy * cap / strength
        return wx, wy

    def _burn(self, v: SimVehicle, seconds: float, rate: float) -> float:
        """Spend up to ``seconds`` of flight; returns the seconds the battery allowed."""
        need = rate * seconds
        if v.energy >= need:
            v.energy -= need
            return seconds
        done = max(v.energy, 0.0) / rate if rate > 0 else seconds
        v.energy, v.mode = 0.0, "depleted"
        return done

    def _fly(self, v: SimVehicle, dt: float, rate: float, wind: tuple[float, float]) -> None:
        if v.mode in ("idle", "landed", "depleted"):
            return
        if v.mode == "hold":
            self._burn(v, dt, rate)
            return
        left = dt
        while left > 0 and v.mode != "depleted":
            for phase in ("climb", "dwell", "descent"):
                wait = getattr(v, phase)
                if wait > 0:
                    step = self._burn(v, min(wait, left), rate)
                    setattr(v, phase, wait - step if step < wait else 0.0)
                    left -= step
                    if phase == "descent" and v.descent == 0.0 and v.mode != "depleted":
                        v.mode, v.airborne = "landed", False
                    break
            else:
                if not v.targets:
                    break
                left = self._leg(v, left, rate, wind)
            if v.mode in ("landed", "depleted"):
                return
        if not v.targets and v.mode in ("mission", "rtl") and v.descent == 0.0:
            home = self.coords[self.source]
            at_home = math.hypot(v.x - float(home[0]), v.y - float(home[1])) < 1e-6
            if not at_home:
                v.mode = "hold"
                if left > 0:
                    self._burn(v, left, rate)

    def _leg(self, v: SimVehicle, left: float, rate: float, wind: tuple[float, float]) -> float:
        """Fly towards the next target for at most ``left`` seconds; returns the time left.

        A leg the instance routes around no-fly zones is flown through its via-points
        (:meth:`~swarmsearch.instance.Instance.leg_route`), as the exports fly it.
        """
        here = np.array([v.x, v.y])
        if v.via is None:
            v.via = self.instance.leg_route(here, self.coords[v.targets[0]]).tolist()
        if v.via:
            return self._via(v, here, left, rate, wind)
        target = self.coords[v.targets[0]]
        leg = self._segment_time(v, here, target, wind)
        step = self._burn(v, min(leg, left), rate)
        if leg > 0:
            frac = step / leg
            dx, dy = float(target[0]) - v.x, float(target[1]) - v.y
            v.velocity = (dx / leg, dy / leg)
            v.x, v.y = v.x + dx * frac, v.y + dy * frac
        if v.mode == "depleted" or step < leg:
            return left - step
        v.x, v.y = float(target[0]), float(target[1])
        node = v.targets.pop(0)
        v.via = v.segment_start = None
        if node != self.source:
            if v.mode == "mission":
                v.reached.append(node)
            v.dwell = self.waypoint_time
        elif not v.targets:
            v.descent = v.landing_time
            if v.descent == 0.0:
                v.mode, v.airborne = "landed", False
        return left - step

    def _via(
        self, v: SimVehicle, here: np.ndarray, left: float, rate: float, wind: tuple[float, float]
    ) -> float:
        """Fly towards the next via-point (a plain waypoint: no visit, no overhead)."""
        assert v.via
        point = np.asarray(v.via[0], dtype=np.float64)
        leg = self._segment_time(v, here, point, wind)
        step = self._burn(v, min(leg, left), rate)
        dx, dy = float(point[0]) - v.x, float(point[1]) - v.y
        if leg > 0:
            v.velocity = (dx / leg, dy / leg)
        if v.mode == "depleted" or step < leg:
            frac = step / leg if leg > 0 else 1.0
            v.x, v.y = v.x + dx * frac, v.y + dy * frac
            return left - step
        v.x, v.y = float(point[0]), float(point[1])
        v.via.pop(0)
        v.segment_start = None
        return left - step

    def _segment_time(
        self, v: SimVehicle, here: np.ndarray, point: np.ndarray, wind: tuple[float, float]
    ) -> float:
        """Seconds left to ``point`` on the straight segment being flown: the horizontal
        time in this step's wind, or the segment's height change (the instance's
        :class:`~swarmsearch.flight.Vertical`, from where the segment began) in
        proportion to the distance left, whichever is longer."""
        flat = float(flight.leg_times(here[None, :], point[None, :], v.speed, wind)[0])
        vertical = self.instance.vertical
        if vertical is None:
            return flat
        if v.segment_start is None:
            v.segment_start = [float(here[0]), float(here[1])]
        start = np.asarray(v.segment_start, dtype=np.float64)
        full = math.hypot(*(point - start))
        if full == 0.0:
            return flat
        climb = float(vertical.times(start[None, :], point[None, :])[0])
        return max(flat, climb * math.hypot(*(point - here)) / full)

    def now(self) -> None:
        """``None``: simulated time is what the engine steps (no wall clock)."""
        return None

    # -- persistence ---------------------------------------------------------------------------
    def snapshot(self) -> dict[str, Any]:
        return {
            "variability": self.variability,
            "noise": self.noise,
            "wind": list(self.wind),
            "gust": self.gust,
            "air_data": self.air_data,
            "seed": self.seed,
            "rng": self.rng.bit_generator.state,
            "vehicles": [dataclasses.asdict(v) for v in self.vehicles],
        }

    @classmethod
    def restore(cls, instance: Instance, state: Mapping[str, Any]) -> SimFleet:
        fleet = cls(
            instance,
            variability=state["variability"],
            noise=state["noise"],
            wind=state["wind"],
            seed=state["seed"],
            gust=state.get("gust", 0.0),
            air_data=state.get("air_data", True),
        )
        vehicles = []
        for saved in state["vehicles"]:
            v = SimVehicle(**{**saved, "velocity": tuple(saved.get("velocity", (0.0, 0.0)))})
            if not v.speed:  # saved before the flight model: the instance's speed
                v.speed = fleet.speed
                v.airborne = v.mode not in ("idle", "landed")
            vehicles.append(v)
        fleet.vehicles = vehicles
        fleet.rng.bit_generator.state = state["rng"]
        return fleet

    def close(self) -> None:
        """Nothing to release (the protocol's ``close``)."""

    @property
    def depleted(self) -> list[int]:
        """UAVs whose battery ran out away from the source (what must never happen)."""
        return [v.uav for v in self.vehicles if v.mode == "depleted"]


def flight_limit(instance: Instance) -> float:
    """The slowest airspeed of the fleet (a wind must stay below it)."""
    return float(min(instance.speeds))


def _air(velocity: tuple[float, float], wind: tuple[float, float]) -> tuple[float, float]:
    """Airspeed (m/s) and heading (degrees true) of a UAV with ``velocity`` over the ground."""
    ax, ay = velocity[0] - wind[0], velocity[1] - wind[1]
    return math.hypot(ax, ay), math.degrees(math.atan2(ax, ay)) % 360.0
