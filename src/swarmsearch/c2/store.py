"""Persistence of missions with SQLAlchemy 2 (SQLite in WAL mode by default).

Tables: ``missions`` (settings, state, clock and a checkpoint of the engine and the
fleet), ``plan_versions`` (every plan and replan with its reason), ``vehicles`` (the
latest state of each UAV), ``telemetry`` (downsampled), ``visits`` (node, time, UAV;
one row per node, so a node visited stays visited) and ``events``. Each engine step is
saved in one transaction: what happened (visits, events, plans, telemetry) together
with the checkpoint it leads to, so a killed server restarts from a consistent state.
"""

from __future__ import annotations

import time
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

from sqlalchemy import (
    JSON,
    Float,
    ForeignKey,
    Integer,
    String,
    Text,
    create_engine,
    event,
    select,
    update,
)
from sqlalchemy.engine import Engine
from sqlalchemy.exc import ArgumentError
from sqlalchemy.orm import DeclarativeBase, Mapped, Session, mapped_column

from swarmsearch.c2.mission import MissionEngine, Outbox
from swarmsearch.errors import SwarmSearchError


class Base(DeclarativeBase):
    pass


class MissionRow(Base):
    __tablename__ = "missions"

    id: Mapped[str] = mapped_column(String(32), primary_key=True)
    name: Mapped[str] = mapped_column(String(200))
    state: Mapped[str] = mapped_column(String(16), index=True)
    planner: Mapped[str] = mapped_column(String(32))
    settings: Mapped[dict[str, Any]] = mapped_column(JSON)
    clock: Mapped[float] = mapped_column(Float, default=0.0)
    created_at: Mapped[float] = mapped_column(Float)
    updated_at: Mapped[float] = mapped_column(Float)
    instance: Mapped[dict[str, Any]] = mapped_column(JSON)
    fleet_kind: Mapped[str] = mapped_column(String(16))
    checkpoint: Mapped[dict[str, Any]] = mapped_column(JSON)


class PlanVersionRow(Base):
    __tablename__ = "plan_versions"

    id: Mapped[int] = mapped_column(Integer, primary_key=True, autoincrement=True)
    mission_id: Mapped[str] = mapped_column(ForeignKey("missions.id"), index=True)
    version: Mapped[int] = mapped_column(Integer)
    clock: Mapped[float] = mapped_column(Float)
    reason: Mapped[str] = mapped_column(Text)
    planner: Mapped[str] = mapped_column(String(32))
    routes: Mapped[dict[str, Any]] = mapped_column(JSON)
    home: Mapped[list[int]] = mapped_column(JSON)
    planned_coverage: Mapped[float] = mapped_column(Float)
    runtime: Mapped[float | None] = mapped_column(Float, nullable=True)


class VehicleRow(Base):
    __tablename__ = "vehicles"

    mission_id: Mapped[str] = mapped_column(ForeignKey("missions.id"), primary_key=True)
    uav: Mapped[int] = mapped_column(Integer, primary_key=True)
    capacity: Mapped[float] = mapped_column(Float)
    status: Mapped[str] = mapped_column(String(16))
    x: Mapped[float] = mapped_column(Float)
    y: Mapped[float] = mapped_column(Float)
    battery: Mapped[float] = mapped_column(Float)
    rate: Mapped[float] = mapped_column(Float)
    route: Mapped[list[int]] = mapped_column(JSON)


class TelemetryRow(Base):
    __tablename__ = "telemetry"

    id: Mapped[int] = mapped_column(Integer, primary_key=True, autoincrement=True)
    mission_id: Mapped[str] = mapped_column(ForeignKey("missions.id"), index=True)
    uav: Mapped[int] = mapped_column(Integer)
    clock: Mapped[float] = mapped_column(Float)
    x: Mapped[float] = mapped_column(Float)
    y: Mapped[float] = mapped_column(Float)
    battery: Mapped[float] = mapped_column(Float)
    status: Mapped[str] = mapped_column(String(16))


class VisitRow(Base):
    __tablename__ = "visits"

    mission_id: Mapped[str] = mapped_column(ForeignKey("missions.id"), primary_key=True)
    node: Mapped[int] = mapped_column(Integer, primary_key=True)
    uav: Mapped[int] = mapped_column(Integer)
    clock: Mapped[float] = mapped_column(Float)


class EventRow(Base):
    __tablename__ = "events"

    id: Mapped[int] = mapped_column(Integer, primary_key=True, autoincrement=True)
    mission_id: Mapped[str] = mapped_column(ForeignKey("missions.id"), index=True)
    clock: Mapped[float] = mapped_column(Float)
    kind: Mapped[str] = mapped_column(String(32))
    uav: Mapped[int | None] = mapped_column(Integer, nullable=True)
    message: Mapped[str] = mapped_column(Text)
    created_at: Mapped[float] = mapped_column(Float)


def database_url(db: str) -> str:
    """An SQLAlchemy URL: ``db`` itself if it has a scheme, else an SQLite file path."""
    if "://" in db:
        return db
    return f"sqlite:///{Path(db).expanduser().resolve()}"


def _sqlite_pragmas(dbapi_conn: Any, _record: Any) -> None:
    cur = dbapi_conn.cursor()
    cur.execute("PRAGMA journal_mode=WAL")
    cur.execute("PRAGMA synchronous=NORMAL")
    cur.execute("PRAGMA foreign_keys=ON")
    cur.execute("PRAGMA busy_timeout=5000")
    cur.close()


def _row_dict(row: Base, skip: tuple[str, ...] = ("mission_id",)) -> dict[str, Any]:
    return {c.key: getattr(row, c.key) for c in row.__table__.columns if c.key not in skip}


class Store:
    """The database behind the C2 server.

    Parameters
    ----------
    db
        An SQLAlchemy URL, or a path to an SQLite file (created if missing, WAL mode).
    """

    def __init__(self, db: str) -> None:
        url = database_url(db)
        try:
            sqlite = url.startswith("sqlite")
            args = {"check_same_thread": False} if sqlite else {}
            self.engine: Engine = create_engine(url, connect_args=args)
        except (ArgumentError, ImportError) as err:
            raise SwarmSearchError(f"--db: cannot use {db!r}: {err}") from None
        if url.startswith("sqlite"):
            event.listen(self.engine, "connect", _sqlite_pragmas)
        try:
            Base.metadata.create_all(self.engine)
        except Exception as err:  # a bad URL or an unreachable server: say which
            raise SwarmSearchError(f"--db: cannot open {db!r}: {err}") from None
        self.url = url

    def close(self) -> None:
        self.engine.dispose()

    # -- writing -------------------------------------------------------------------------------
    def create(self, engine: MissionEngine, settings: Mapping[str, Any], out: Outbox) -> None:
        """Insert a new mission with its first plan."""
        now = time.time()
        cp = engine.checkpoint()
        with Session(self.engine) as s, s.begin():
            s.add(
                MissionRow(
                    id=engine.id,
                    name=engine.name,
                    state=engine.state,
                    planner=engine.planner,
                    settings=dict(settings),
                    clock=engine.clock,
                    created_at=now,
                    updated_at=now,
                    instance=cp.pop("instance"),
                    fleet_kind=cp["fleet_kind"],
                    checkpoint=cp,
                )
            )
            s.flush()
            for t in engine.tracks:
                s.add(VehicleRow(mission_id=engine.id, **self._vehicle(engine, t.uav)))
            self._write_outbox(s, engine.id, out)

    def save(self, engine: MissionEngine, out: Outbox, instance_changed: bool = False) -> None:
        """Save one step: what happened and the checkpoint it leads to, atomically."""
        cp = engine.checkpoint()
        inst = cp.pop("instance")
        values: dict[str, Any] = {
            "state": engine.state,
            "clock": engine.clock,
            "updated_at": time.time(),
            "checkpoint": cp,
        }
        if instance_changed:
            values["instance"] = inst
        with Session(self.engine) as s, s.begin():
            s.execute(update(MissionRow).where(MissionRow.id == engine.id).values(**values))
            known = set(s.scalars(select(VehicleRow.uav).where(VehicleRow.mission_id == engine.id)))
            rows = [self._vehicle(engine, t.uav) for t in engine.tracks]
            old = [{"mission_id": engine.id, **r} for r in rows if r["uav"] in known]
            if old:  # one executemany UPDATE by primary key
                s.execute(update(VehicleRow), old)
            s.add_all(VehicleRow(mission_id=engine.id, **r) for r in rows if r["uav"] not in known)
            self._write_outbox(s, engine.id, out)

    @staticmethod
    def _vehicle(engine: MissionEngine, uav: int) -> dict[str, Any]:
        t = engine.tracks[uav]
        return {
            "uav": t.uav,
            "capacity": t.capacity,
            "status": t.status,
            "x": t.x,
            "y": t.y,
            "battery": t.battery,
            "rate": t.rate,
            "route": list(t.route),
        }

    @staticmethod
    def _write_outbox(s: Session, mid: str, out: Outbox) -> None:
        now = time.time()
        s.add_all(VisitRow(mission_id=mid, **v) for v in out.visits)
        s.add_all(EventRow(mission_id=mid, created_at=now, **e) for e in out.events)
        s.add_all(PlanVersionRow(mission_id=mid, **p) for p in out.plans)
        s.add_all(TelemetryRow(mission_id=mid, **t) for t in out.telemetry)

    # -- reading -------------------------------------------------------------------------------
    def missions(self) -> Iterator[dict[str, Any]]:
        """Every mission's row (with its checkpoint and instance), oldest first."""
        with Session(self.engine) as s:
            for row in s.scalars(select(MissionRow).order_by(MissionRow.created_at)):
                yield _row_dict(row, ())

    def visited(self, mid: str) -> dict[int, tuple[float, int]]:
        with Session(self.engine) as s:
            rows = s.scalars(select(VisitRow).where(VisitRow.mission_id == mid))
            return {r.node: (r.clock, r.uav) for r in rows}

    def visits(self, mid: str) -> list[dict[str, Any]]:
        with Session(self.engine) as s:
            q = select(VisitRow).where(VisitRow.mission_id == mid).order_by(VisitRow.clock)
            return [_row_dict(r) for r in s.scalars(q)]

    def plans(self, mid: str, version: int | None = None) -> list[dict[str, Any]]:
        with Session(self.engine) as s:
            q = select(PlanVersionRow).where(PlanVersionRow.mission_id == mid)
            if version is not None:
                q = q.where(PlanVersionRow.version == version)
            q = q.order_by(PlanVersionRow.version)
            return [_row_dict(r, ("mission_id", "id")) for r in s.scalars(q)]

    def events(self, mid: str, after: int = 0, limit: int = 1000) -> list[dict[str, Any]]:
        with Session(self.engine) as s:
            q = (
                select(EventRow)
                .where(EventRow.mission_id == mid, EventRow.id > after)
                .order_by(EventRow.id)
                .limit(limit)
            )
            return [_row_dict(r) for r in s.scalars(q)]

    def telemetry(
        self, mid: str, uav: int | None = None, after: float = -1.0, limit: int = 10000
    ) -> list[dict[str, Any]]:
        with Session(self.engine) as s:
            q = select(TelemetryRow).where(
                TelemetryRow.mission_id == mid, TelemetryRow.clock > after
            )
            if uav is not None:
                q = q.where(TelemetryRow.uav == uav)
            q = q.order_by(TelemetryRow.id).limit(limit)
            return [_row_dict(r, ("mission_id", "id")) for r in s.scalars(q)]

    def vehicles(self, mid: str) -> list[dict[str, Any]]:
        with Session(self.engine) as s:
            q = select(VehicleRow).where(VehicleRow.mission_id == mid).order_by(VehicleRow.uav)
            return [_row_dict(r) for r in s.scalars(q)]
