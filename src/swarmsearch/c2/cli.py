"""``swarmsearch serve``: run the C2 server (FastAPI + uvicorn)."""

from __future__ import annotations

import argparse
import ipaddress
import secrets

from swarmsearch.argtypes import nonneg_int, port, positive_float
from swarmsearch.errors import SwarmSearchError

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
        "--token", help="bearer token for the API (generated if binding a non-loopback address)"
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


def _cmd_serve(args: argparse.Namespace) -> int:
    try:
        import uvicorn

        from swarmsearch.c2.app import create_app
    except ImportError as err:
        raise SwarmSearchError(
            f"the C2 server needs its extra dependencies ({err.name} is missing): "
            "reinstall swarmsearch (pip install swarmsearch)"
        ) from None
    token = args.token
    if token is not None and len(token) < 8:
        raise SwarmSearchError("--token: use at least 8 characters")
    if token is None and not is_loopback(args.host):
        token = secrets.token_urlsafe(24)
        print(f"swarmsearch C2: {args.host} is not loopback, API token: {token}", flush=True)
    app = create_app(
        args.db,
        token=token,
        speedup=args.speedup,
        demo_uavs=args.sim,
        basemap=args.basemap,
        tiles=args.tiles,
    )
    service = app.state.service
    print(
        f"swarmsearch C2 on http://{args.host}:{args.port}/ "
        f"({len(service.missions)} missions, database {service.store.url}, "
        f"speedup {args.speedup:g})",
        flush=True,
    )
    uvicorn.run(app, host=args.host, port=args.port, log_level="warning")
    return 0
