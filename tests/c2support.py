"""What the server and vehicle tests share: a real ``swarmsearch serve`` process, a small
search area, free loopback ports and waiting for a condition."""

from __future__ import annotations

import contextlib
import os
import socket
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import httpx

#: A small generated mission for the API tests: a 6 x 6 grid, 3 UAVs.
GRID = {"generator": "grid", "rows": 6, "cols": 6, "width": 600, "height": 600, "n_uavs": 3}
#: A plain GeoJSON polygon of about 750 m x 1.1 km near Zurich (the API tests' area).
SQUARE_AREA = {
    "type": "Polygon",
    "coordinates": [[[8.54, 47.37], [8.55, 47.37], [8.55, 47.38], [8.54, 47.38], [8.54, 47.37]]],
}

#: A small area (about 150 m x 130 m) and its launch point for the MAVLink tests.
MAVLINK_AREA = {
    "type": "Polygon",
    "coordinates": [
        [[8.5400, 47.3700], [8.5420, 47.3700], [8.5420, 47.3712], [8.5400, 47.3712], [8.54, 47.37]]
    ],
}
MAVLINK_LAUNCH = (47.3695, 8.5395)

# about 800 m x 800 m near Zurich; the launch point just south-west of it
AREA = {
    "type": "Feature",
    "properties": {"name": "test area"},
    "geometry": {
        "type": "Polygon",
        "coordinates": [
            [
                [8.5390, 47.3690],
                [8.5495, 47.3690],
                [8.5495, 47.3762],
                [8.5440, 47.3770],
                [8.5390, 47.3762],
                [8.5390, 47.3690],
            ]
        ],
    },
}

#: A no-fly zone (lon/lat) across the middle of :data:`AREA`: waypoints on both sides of it.
ZONE = {
    "type": "Polygon",
    "coordinates": [
        [[8.543, 47.37], [8.545, 47.37], [8.545, 47.3745], [8.543, 47.3745], [8.543, 47.37]]
    ],
}


def free_port() -> int:
    """A TCP port on 127.0.0.1 that nothing listens on right now."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def free_udp_port() -> int:
    """A UDP port on 127.0.0.1 that nothing is bound to right now (for MAVLink peers)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def wait_for(
    condition: Callable[[], Any],
    timeout: float = 20.0,
    what: str = "the condition",
    show: Callable[[], str] | None = None,
    interval: float = 0.05,
) -> Any:
    """Poll ``condition`` until it returns something truthy (returned) or ``timeout`` s.

    On timeout the assertion names ``what`` and, with ``show``, what was seen instead.
    """
    deadline = time.monotonic() + timeout
    while True:
        value = condition()
        if value:
            return value
        if time.monotonic() > deadline:
            seen = f" (seen: {show()})" if show else ""
            raise AssertionError(f"timed out after {timeout:g} s waiting for {what}{seen}")
        time.sleep(interval)


@contextlib.contextmanager
def serve(
    db: Path | str, port: int, *extra: str, cwd: Path | None = None
) -> Iterator[subprocess.Popen[str]]:
    """Run ``swarmsearch serve`` on 127.0.0.1 until healthy; stop it afterwards.

    ``db`` is a SQLite file or any SQLAlchemy URL.
    """
    cmd = [sys.executable, "-m", "swarmsearch", "serve", "--port", str(port), "--db", str(db)]
    proc = subprocess.Popen(
        [*cmd, "--host", "127.0.0.1", *extra],
        cwd=cwd if cwd is not None else Path(db).parent,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )
    try:
        deadline = time.monotonic() + 60
        while True:
            if proc.poll() is not None:
                raise AssertionError(f"server exited: {proc.stdout.read() if proc.stdout else ''}")
            try:
                if httpx.get(f"http://127.0.0.1:{port}/api/health", timeout=1).is_success:
                    break
            except httpx.TransportError:
                pass
            if time.monotonic() > deadline:
                raise AssertionError("server did not come up in 60 s")
            time.sleep(0.1)
        yield proc
    finally:
        if proc.poll() is None:
            proc.terminate()
            try:
                proc.wait(10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(5)
        if proc.stdout:
            proc.stdout.close()


#: The same-origin proof a page sends with every mutating request (no-token servers).
CSRF = {"X-Swarmsearch-CSRF": "1"}


def local_client(app: Any, **kw: Any) -> Any:
    """FastAPI's TestClient as a page on the server's own loopback origin would call it."""
    from fastapi.testclient import TestClient

    headers = {**CSRF, **kw.pop("headers", {})}
    return TestClient(app, base_url="http://localhost", headers=headers, **kw)


def two_servers_refused(db: Path | str, cwd: Path) -> str:
    """Start a server on ``db``, then a second one: it must exit 2 with one line; return it."""
    with serve(db, free_port(), "--sim", "0", cwd=cwd):
        cmd = [sys.executable, "-m", "swarmsearch", "serve", "--db", str(db), "--sim", "0"]
        second = subprocess.run(
            [*cmd, "--port", str(free_port())],
            cwd=cwd,
            capture_output=True,
            text=True,
            timeout=60,
        )
    assert second.returncode == 2, (second.returncode, second.stdout, second.stderr)
    lines = [ln for ln in (second.stdout + second.stderr).splitlines() if ln.strip()]
    assert len(lines) == 1 and "Traceback" not in second.stderr, lines
    return lines[0]
