"""A real ``swarmsearch serve`` process for the C2 benchmarks, on a free loopback port.

Both C2 benchmarks measure the server as deployed (its own process, SQLite in a temporary
folder), so they share this start-and-wait-until-healthy step.
"""

from __future__ import annotations

import contextlib
import os
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

import httpx


def free_port() -> int:
    """A TCP port on 127.0.0.1 that nobody listens on right now."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@contextlib.contextmanager
def c2_server(
    *extra: str, src: str | None = None, start_timeout: float = 60.0
) -> Iterator[tuple[str, Path]]:
    """Run ``swarmsearch serve`` (no demo mission) until the block ends.

    Yields the base URL and the server's folder (its database is ``bench.db`` there).
    ``src`` runs another checkout's code (its ``src`` folder), e.g. a baseline.

    Raises
    ------
    RuntimeError
        If the server is not healthy within ``start_timeout`` seconds.
    """
    port = free_port()
    base = f"http://127.0.0.1:{port}"
    env = dict(os.environ)
    if src:
        env["PYTHONPATH"] = str(Path(src).resolve())
    with tempfile.TemporaryDirectory() as tmp:
        cmd = [sys.executable, "-m", "swarmsearch", "serve", "--port", str(port), "--sim", "0"]
        cmd += ["--db", str(Path(tmp) / "bench.db"), "--host", "127.0.0.1", *extra]
        proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, env=env, cwd=tmp)
        try:
            deadline = time.monotonic() + start_timeout
            while True:
                try:
                    if httpx.get(f"{base}/api/health", timeout=1).is_success:
                        break
                except httpx.TransportError:
                    pass
                if time.monotonic() > deadline or proc.poll() is not None:
                    raise RuntimeError("the server did not start")
                time.sleep(0.1)
            yield base, Path(tmp)
        finally:
            proc.terminate()
            try:
                proc.wait(10)
            except subprocess.TimeoutExpired:
                proc.kill()
