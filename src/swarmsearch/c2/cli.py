"""``swarmsearch serve``: run the C2 server (FastAPI + uvicorn)."""

from __future__ import annotations

import argparse
import dataclasses
import ipaddress
import json
import os
import secrets
import signal
import threading
from pathlib import Path
from typing import Any

from swarmsearch.argtypes import nonneg_int, port, positive_float, positive_int
from swarmsearch.c2.settings import LOOPBACK_HOSTS, Operator, ServerSettings, operators_from
from swarmsearch.errors import SwarmSearchError

#: The server's own defaults: the options below start from them (one place for each).
_DEFAULTS = ServerSettings()
LOOPBACK_NAMES = ("localhost",)


def is_loopback(host: str) -> bool:
    """Whether ``host`` only listens on this machine."""
    if host in LOOPBACK_NAMES:
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def add_parsers(sub: argparse._SubParsersAction) -> None:
    """Add the ``serve`` command."""
    p = sub.add_parser("serve", help="run the C2 server: fly plans on a (simulated) fleet")
    p.add_argument(
        "--db",
        default="swarmsearch-c2.db",
        help="SQLite file or SQLAlchemy URL (default swarmsearch-c2.db in the current folder)",
    )
    p.add_argument("--host", default="127.0.0.1", help="address to bind (default 127.0.0.1)")
    p.add_argument("--port", type=port, default=8000, help="port (default 8000)")
    p.add_argument(
        "--sim",
        type=nonneg_int,
        default=4,
        metavar="K",
        help="UAVs of the demo mission made on an empty database (default 4; 0: no demo)",
    )
    p.add_argument(
        "--speedup",
        type=positive_float,
        default=1.0,
        metavar="X",
        help="simulated seconds per real second (default 1)",
    )
    p.add_argument(
        "--token",
        help="an operator token for the API (generated, and written to a file next to the "
        "database, if binding a non-loopback address without --token or --tokens-file)",
    )
    p.add_argument(
        "--tokens-file",
        type=Path,
        metavar="FILE",
        help='JSON list of named tokens with roles: [{"name", "token", "role": '
        '"viewer" | "operator"}]',
    )
    p.add_argument(
        "--allow-host",
        action="append",
        default=[],
        metavar="HOST",
        help="Host header the server answers to (repeatable; '*' any). Default: the "
        "loopback names, plus the bound address; any host when binding 0.0.0.0 or ::",
    )
    p.add_argument(
        "--allow-origin",
        action="append",
        default=[],
        metavar="URL",
        help="another browser origin allowed to use the API (repeatable)",
    )
    p.add_argument("--certfile", type=Path, help="TLS certificate (PEM): serve HTTPS and WSS")
    p.add_argument("--keyfile", type=Path, help="TLS private key (PEM) of --certfile")
    p.add_argument(
        "--safe-action",
        choices=("hold", "rtl"),
        default=_DEFAULTS.safe_action,
        help="what a failing mission's UAVs are told after --fail-limit failed steps",
    )
    p.add_argument(
        "--fail-limit",
        type=positive_int,
        default=_DEFAULTS.fail_limit,
        metavar="N",
        help="failed steps in a row before the safe action (default %(default)s)",
    )
    p.add_argument(
        "--max-nodes",
        type=positive_int,
        default=_DEFAULTS.max_nodes,
        help="largest mission (nodes)",
    )
    p.add_argument(
        "--max-uavs", type=positive_int, default=_DEFAULTS.max_uavs, help="largest fleet"
    )
    p.add_argument(
        "--max-body",
        type=positive_int,
        default=_DEFAULTS.max_body_bytes,
        metavar="BYTES",
        help="largest request body (default %(default)s; larger: 413)",
    )
    p.add_argument(
        "--plan-in",
        choices=("process", "thread"),
        default=_DEFAULTS.plan_in,
        help="where replans are computed: worker processes (default; no planner can slow "
        "the ticks) or threads",
    )
    p.add_argument(
        "--basemap",
        metavar="FILE",
        help="offline base map for the page: a raster MBTiles file (served at /tiles/{z}/{x}/{y})",
    )
    p.add_argument(
        "--tiles",
        metavar="URL",
        help="online base map for the page: an XYZ tile URL template with {z}, {x}, {y}",
    )
    p.set_defaults(func=_cmd_serve)


def _shown(token: str) -> str:
    """A token as it may be printed: its first 4 characters only."""
    return f"{token[:4]}... ({len(token)} characters)"


def _settings(args: argparse.Namespace) -> ServerSettings:
    operators: tuple[Operator, ...] = ()
    if args.tokens_file is not None:
        try:
            data = json.loads(args.tokens_file.read_text(encoding="utf-8"))
        except (OSError, ValueError) as err:
            raise SwarmSearchError(
                f"--tokens-file: cannot read {args.tokens_file}: {err}"
            ) from None
        operators = operators_from(data)
    if args.token is not None:
        if len(args.token) < 8:
            raise SwarmSearchError("--token: use at least 8 characters")
        operators = (*operators, Operator("operator", args.token, "operator"))
    hosts = tuple(args.allow_host)
    if not hosts:
        wildcard = args.host in ("0.0.0.0", "::", "")
        hosts = ("*",) if wildcard else (*LOOPBACK_HOSTS, args.host)
    if (args.certfile is None) != (args.keyfile is None):
        raise SwarmSearchError("--certfile and --keyfile go together")
    for path in (args.certfile, args.keyfile):
        if path is not None and not path.is_file():
            raise SwarmSearchError(f"{path}: no such file")
    return ServerSettings(
        max_nodes=args.max_nodes,
        max_uavs=args.max_uavs,
        max_body_bytes=args.max_body,
        fail_limit=args.fail_limit,
        safe_action=args.safe_action,
        allowed_hosts=hosts,
        allowed_origins=tuple(args.allow_origin),
        operators=operators,
        plan_in=args.plan_in,
    )


def _cmd_serve(args: argparse.Namespace) -> int:
    try:
        import uvicorn

        from swarmsearch.c2.app import create_app
    except ImportError as err:
        raise SwarmSearchError(
            f"the C2 server needs its extra dependencies ({err.name} is missing): "
            "reinstall swarmsearch (pip install swarmsearch)"
        ) from None
    settings = _settings(args)
    if not settings.auth and not is_loopback(args.host):
        token = secrets.token_urlsafe(24)
        where = _token_file(args.db)
        fd = os.open(where, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
        with os.fdopen(fd, "w") as f:
            f.write(token + "\n")
        settings = dataclasses.replace(settings, operators=(Operator("operator", token),))
        print(
            f"swarmsearch C2: {args.host} is not loopback: operator token {_shown(token)} "
            f"written to {where} (readable by you only)",
            flush=True,
        )
    app = create_app(
        args.db,
        speedup=args.speedup,
        demo_uavs=args.sim,
        settings=settings,
        basemap=args.basemap,
        tiles=args.tiles,
    )
    service = app.state.service
    scheme = "https" if args.certfile else "http"
    server = uvicorn.Server(
        uvicorn.Config(
            app,
            host=args.host,
            port=args.port,
            log_level="warning",
            ssl_certfile=None if args.certfile is None else str(args.certfile),
            ssl_keyfile=None if args.keyfile is None else str(args.keyfile),
        )
    )
    # A Ctrl-C (or a SIGTERM: systemd, docker stop) from here on only asks the server to
    # stop. Raised as KeyboardInterrupt inside uvicorn's start-up (e.g. half-way through
    # making its event loop) a Ctrl-C would leave "Exception ignored" tracebacks on
    # stderr, and SIGTERM's default action would end the process before the missions and
    # the database are closed. uvicorn takes both over while it serves and hands them
    # back to this handler when it has shut down.
    caught: list[int] = []

    def stop(signum: int, frame: Any) -> None:
        caught.append(signum)
        server.should_exit = True

    previous: dict[int, Any] = {}
    if threading.current_thread() is threading.main_thread():
        previous = {sig: signal.signal(sig, stop) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        print(  # after the handlers: a stop that follows this line is a graceful one
            f"swarmsearch C2 on {scheme}://{args.host}:{args.port}/ "
            f"({len(service.missions)} missions, database {service.store.url}, "
            f"speedup {args.speedup:g}, {len(settings.operators)} token(s))",
            flush=True,
        )
        server.run()
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        service.close()
        service.store.close()
    if signal.SIGINT in caught:
        raise KeyboardInterrupt
    if caught:
        print("swarmsearch C2: stopped (SIGTERM), missions and database closed", flush=True)
        return 0
    if not server.started:
        raise SwarmSearchError(f"the server did not start on {args.host}:{args.port}")
    return 0


def _token_file(db: str) -> Path:
    """Where a generated token is written: next to an SQLite database, else the cwd."""
    if "://" in db:
        return Path("swarmsearch-c2.token").resolve()
    return Path(f"{Path(db).expanduser().resolve()}.token")
