"""Persistence of missions with SQLAlchemy 2 (SQLite in WAL mode by default).

Tables: ``missions`` (settings, state, clock and a checkpoint of the engine and the
fleet), ``plan_versions`` (every plan and replan with its reason), ``vehicles`` (the
latest state of each UAV), ``telemetry`` (downsampled), ``visits`` (node, time, UAV;
one row per node, so a node visited stays visited) and ``events``. Each engine step is
saved in one transaction: what happened (visits, events, plans, telemetry) together
with the checkpoint it leads to, so a killed server restarts from a consistent state.
"""

from __future__ import annotations

import contextlib
import fcntl
import logging
import os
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
    inspect,
    select,
    text,
    update,
)
from sqlalchemy.engine import Engine
from sqlalchemy.exc import ArgumentError
from sqlalchemy.orm import DeclarativeBase, Mapped, Session, mapped_column

from swarmsearch.c2.mission import MissionEngine, Outbox
from swarmsearch.errors import SwarmSearchError

logger = logging.getLogger("swarmsearch")
#: PostgreSQL advisory lock key of a C2 server's database (any constant agreed by all).
PG_LOCK_KEY = 0x5357_4152_4D43_32  # "SWARMC2"


class DatabaseInUseError(SwarmSearchError):
    """Another server holds this database: two writers would both fly its missions."""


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
    level: Mapped[str | None] = mapped_column(String(16), nullable=True)


class AuditRow(Base):
    """One command (any mutating request): who, when, what, with which result."""

    __tablename__ = "audit"

    id: Mapped[int] = mapped_column(Integer, primary_key=True, autoincrement=True)
    at: Mapped[float] = mapped_column(Float, index=True)
    who: Mapped[str] = mapped_column(String(64))
    role: Mapped[str] = mapped_column(String(16))
    client: Mapped[str] = mapped_column(String(64))
    method: Mapped[str] = mapped_column(String(8))
    path: Mapped[str] = mapped_column(String(300))
    mission_id: Mapped[str | None] = mapped_column(String(64), nullable=True, index=True)
    request: Mapped[str] = mapped_column(Text)
    status: Mapped[int] = mapped_column(Integer)
    result: Mapped[str] = mapped_column(Text)


_EVENT = ("clock", "kind", "uav", "message", "level")


def _add_missing_columns(engine: Engine) -> None:
    """Add columns newer than an existing database (nullable ones only, as ours are)."""
    insp = inspect(engine)
    with engine.begin() as conn:
        for table in Base.metadata.sorted_tables:
            have = {c["name"] for c in insp.get_columns(table.name)}
            for col in table.columns:
                if col.name not in have and col.nullable:
                    kind = col.type.compile(engine.dialect)
                    conn.execute(text(f"ALTER TABLE {table.name} ADD COLUMN {col.name} {kind}"))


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

    def __init__(self, db: str, *, exclusive: bool = True) -> None:
        url = database_url(db)
        self._lockfile: Any = None
        self._pg_lock: Any = None
        try:
            sqlite = url.startswith("sqlite")
            args = {"check_same_thread": False} if sqlite else {}
            self.engine: Engine = create_engine(url, connect_args=args)
        except (ArgumentError, ImportError) as err:
            raise SwarmSearchError(f"--db: cannot use {db!r}: {err}") from None
        if url.startswith("sqlite"):
            event.listen(self.engine, "connect", _sqlite_pragmas)
        self.url = url
        if exclusive:
            self._lock_writer(db)
        try:
            Base.metadata.create_all(self.engine)
            _add_missing_columns(self.engine)
        except Exception as err:  # a bad URL or an unreachable server: say which
            self.close()
            raise SwarmSearchError(f"--db: cannot open {db!r}: {err}") from None

    # -- one writer ----------------------------------------------------------------------------
    def _lock_writer(self, db: str) -> None:
        """Hold the database's writer lock for the life of this store, or refuse.

        SQLite: an exclusive ``flock`` on ``<file>.lock`` (released by the kernel when
        the process dies, even by SIGKILL). PostgreSQL: a session advisory lock on a
        connection kept open (released when that connection ends). Other databases:
        no lock (a warning says so).
        """
        backend = self.engine.url.get_backend_name()
        database = self.engine.url.database
        if backend == "sqlite":
            if not database or database == ":memory:":
                return
            path = f"{database}.lock"
            try:
                handle = open(path, "a+")  # kept open: it is the lock
            except OSError as err:
                raise SwarmSearchError(
                    f"--db {database}: cannot open the database there "
                    f"({err.strerror or err}: {path})"
                ) from None
            try:
                fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                handle.seek(0)
                holder = handle.read().strip() or "another process"
                handle.close()
                raise DatabaseInUseError(
                    f"--db: {database} is in use by another swarmsearch serve ({holder}, "
                    f"lock {path}); stop it first or use another database"
                ) from None
            handle.seek(0)
            handle.truncate()
            handle.write(f"pid {os.getpid()}\n")
            handle.flush()
            self._lockfile = handle
        elif backend == "postgresql":
            try:
                conn = self.engine.connect()
                got = conn.execute(text("SELECT pg_try_advisory_lock(:k)"), {"k": PG_LOCK_KEY})
                held = bool(got.scalar())
                conn.commit()
            except Exception as err:
                raise SwarmSearchError(f"--db: cannot open {db!r}: {err}") from None
            if not held:
                conn.close()
                raise DatabaseInUseError(
                    f"--db: {self.engine.url.render_as_string(hide_password=True)} is in use "
                    "by another swarmsearch serve (advisory lock held); stop it first"
                )
            self._pg_lock = conn
        else:
            logger.warning("--db: no writer lock for %s databases: run one server only", backend)

    def close(self) -> None:
        """Release the writer lock and the connections (idempotent)."""
        if self._pg_lock is not None:
            with contextlib.suppress(Exception):
                self._pg_lock.close()
            self._pg_lock = None
        self.engine.dispose()
        if self._lockfile is not None:
            with contextlib.suppress(OSError):
                fcntl.flock(self._lockfile, fcntl.LOCK_UN)
            self._lockfile.close()
            self._lockfile = None

    # -- audit ---------------------------------------------------------------------------------
    def audit(self, **entry: Any) -> None:
        """Append one entry to the audit log (see :class:`AuditRow`)."""
        with Session(self.engine) as s, s.begin():
            s.add(AuditRow(at=time.time(), **entry))

    def audit_log(
        self, after: int = 0, limit: int = 1000, mission: str | None = None
    ) -> list[dict[str, Any]]:
        with Session(self.engine) as s:
            q = select(AuditRow).where(AuditRow.id > after)
            if mission is not None:
                q = q.where(AuditRow.mission_id == mission)
            q = q.order_by(AuditRow.id).limit(limit)
            return [_row_dict(r, ()) for r in s.scalars(q)]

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
        s.add_all(
            EventRow(mission_id=mid, created_at=now, **{k: v for k, v in e.items() if k in _EVENT})
            for e in out.events
        )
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
