"""A simulated fleet: flies uploaded routes at speed v and drains batteries imperfectly.

Battery energy is counted in seconds of flight per the model (a full battery holds
the UAV's budget ``B(k)``). The actual drain differs from the model: each UAV has a
seeded consumption bias drawn from ``U[1 - variability, 1 + variability]``, every
step adds a little seeded noise, and an optional wind makes headwind legs dearer
(the UAV holds its ground speed v, so it needs airspeed ``|v d - w|``). Faults are
injected on command. Nothing here reads the wall clock: :meth:`SimFleet.advance`
moves time on by exactly ``dt``, so tests step it deterministically.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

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
        Wind vector ``(wx, wy)`` in m/s (blowing towards).
    seed
        Seed of the biases and the noise.
    """

    kind = "sim"

    def __init__(
        self,
        instance: Instance,
        variability: float = 0.15,
        noise: float = 0.03,
        wind: Sequence[float] = (0.0, 0.0),
        seed: int = 0,
    ) -> None:
        if not 0 <= variability < 1 or not 0 <= noise < 1:
            raise SwarmSearchError("sim: variability and noise must be in [0, 1)")
        if len(wind) != 2 or not all(math.isfinite(float(w)) for w in wind):
            raise SwarmSearchError("sim: wind must be a pair [wx, wy] of m/s")
        self.coords = np.asarray(instance.coords, dtype=np.float64)
        self.source = instance.source
        self.speed = float(instance.speed)
        self.variability = float(variability)
        self.noise = float(noise)
        self.wind = (float(wind[0]), float(wind[1]))
        if math.hypot(*self.wind) >= self.speed:
            raise SwarmSearchError("sim: the wind must be slower than the UAVs' speed")
        self.seed = int(seed)
        self.rng = np.random.default_rng(seed)
        self.vehicles: list[SimVehicle] = []
        for k, budget in enumerate(instance.budgets):
            x, y = self.coords[instance.starts[k]]
            self._add(float(x), float(y), float(budget))

    @classmethod
    def from_options(cls, instance: Instance, options: Mapping[str, Any]) -> SimFleet:
        """Build from the ``sim`` object of a mission request."""
        known = {"variability", "noise", "wind", "seed"}
        unknown = sorted(set(options) - known)
        if unknown:
            raise SwarmSearchError(f"sim: unknown option {unknown[0]!r} (known: {sorted(known)})")
        try:
            return cls(
                instance,
                variability=float(options.get("variability", 0.15)),
                noise=float(options.get("noise", 0.03)),
                wind=[float(w) for w in options.get("wind", (0.0, 0.0))],
                seed=int(options.get("seed", 0)),
            )
        except (TypeError, ValueError) as err:
            raise SwarmSearchError(f"sim: bad option: {err}") from None

    def _add(self, x: float, y: float, capacity: float) -> SimVehicle:
        lo, hi = 1.0 - self.variability, 1.0 + self.variability
        bias = float(self.rng.uniform(lo, hi)) if hi > lo else 1.0
        v = SimVehicle(len(self.vehicles), x, y, capacity, capacity, bias)
        self.vehicles.append(v)
        return v

    def _vehicle(self, uav: int) -> SimVehicle:
        if not 0 <= uav < len(self.vehicles):
            raise SwarmSearchError(f"unknown UAV {uav} (UAVs 0..{len(self.vehicles) - 1})")
        return self.vehicles[uav]

    # -- commands ------------------------------------------------------------------------------
    def upload(self, uav: int, route: Sequence[int]) -> None:
        v = self._vehicle(uav)
        if v.mode in ("depleted", "landed") or v.silent:
            return
        v.targets = [int(r) for r in route] or [self.source]
        v.mode = "mission"

    def hold(self, uav: int) -> None:
        v = self._vehicle(uav)
        if v.mode in ("mission", "rtl"):
            v.mode = "hold"

    def rtl(self, uav: int) -> None:
        v = self._vehicle(uav)
        if v.mode in ("mission", "hold", "rtl") and not v.silent:
            v.targets = [self.source]
            v.mode = "rtl"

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
        out = []
        for v in self.vehicles:
            if v.silent:
                continue  # a lost UAV neither flies on in the model nor answers
            jitter = 1.0 + float(self.rng.uniform(-self.noise, self.noise)) if self.noise else 1.0
            self._fly(v, dt, v.bias * jitter)
            if v.energy <= 0 and v.mode not in ("landed", "idle"):
                v.mode, v.energy = "depleted", 0.0
            out.append(
                Telemetry(
                    v.uav, v.x, v.y, max(v.energy, 0.0) / v.capacity, v.capacity, v.mode, v.reached
                )
            )
            v.reached = []
        return out

    def _wind_factor(self, dx: float, dy: float) -> float:
        norm = math.hypot(dx, dy)
        if norm == 0 or self.wind == (0.0, 0.0):
            return 1.0
        ax = self.speed * dx / norm - self.wind[0]
        ay = self.speed * dy / norm - self.wind[1]
        return math.hypot(ax, ay) / self.speed

    def _fly(self, v: SimVehicle, dt: float, rate: float) -> None:
        if v.mode in ("idle", "landed", "depleted"):
            return
        if v.mode == "hold":
            v.energy -= rate * dt
            return
        left = dt
        while left > 0 and v.targets:
            tx, ty = self.coords[v.targets[0]]
            dx, dy = float(tx) - v.x, float(ty) - v.y
            leg = math.hypot(dx, dy) / self.speed
            burn = rate * self._wind_factor(dx, dy)
            step = min(leg, left)
            if v.energy < burn * step:  # the battery runs out on this leg
                frac = max(v.energy, 0.0) / burn / leg if leg > 0 else 0.0
                v.x, v.y, v.energy = v.x + dx * frac, v.y + dy * frac, 0.0
                v.mode = "depleted"
                return
            v.energy -= burn * step
            left -= step
            if step >= leg:
                v.x, v.y = float(tx), float(ty)
                node = v.targets.pop(0)
                if v.mode == "mission":
                    v.reached.append(node)
            else:
                v.x, v.y = v.x + dx * step / leg, v.y + dy * step / leg
        if not v.targets:
            home = self.coords[self.source]
            at_home = math.hypot(v.x - float(home[0]), v.y - float(home[1])) < 1e-6
            v.mode = "landed" if at_home else "hold"
            if v.mode == "hold" and left > 0:
                v.energy -= rate * left

    def now(self) -> None:
        """``None``: simulated time is what the engine steps (no wall clock)."""
        return None

    # -- persistence ---------------------------------------------------------------------------
    def snapshot(self) -> dict[str, Any]:
        return {
            "variability": self.variability,
            "noise": self.noise,
            "wind": list(self.wind),
            "seed": self.seed,
            "rng": self.rng.bit_generator.state,
            "vehicles": [dataclasses.asdict(v) for v in self.vehicles],
        }

    @classmethod
    def restore(cls, instance: Instance, state: Mapping[str, Any]) -> SimFleet:
        fleet = cls(
            instance.replace(budgets=instance.budgets[:1], starts=instance.starts[:1]),
            variability=state["variability"],
            noise=state["noise"],
            wind=state["wind"],
            seed=state["seed"],
        )
        fleet.vehicles = [SimVehicle(**v) for v in state["vehicles"]]
        fleet.rng.bit_generator.state = state["rng"]
        return fleet

    def close(self) -> None:
        """Nothing to release (the protocol's ``close``)."""

    @property
    def depleted(self) -> list[int]:
        """UAVs whose battery ran out away from the source (what must never happen)."""
        return [v.uav for v in self.vehicles if v.mode == "depleted"]
