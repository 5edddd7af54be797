"""The C2 server on PostgreSQL: kill it mid-mission, restart, nothing visited is lost.

Runs only when ``SWARMSEARCH_TEST_POSTGRES`` holds a SQLAlchemy URL of an empty
database, e.g. ``postgresql+psycopg://postgres@127.0.0.1:5432/c2`` (and psycopg is
installed); SQLite, the default, is tested in test_c2_server.py.
"""

from __future__ import annotations

import os
import signal

import httpx
import pytest

from c2support import CSRF, free_port, serve, two_servers_refused, wait_for

URL = os.environ.get("SWARMSEARCH_TEST_POSTGRES")
pytestmark = pytest.mark.skipif(not URL, reason="SWARMSEARCH_TEST_POSTGRES is not set")

MISSION = {
    "generator": "grid",
    "rows": 8,
    "cols": 8,
    "width": 800,
    "height": 800,
    "n_uavs": 3,
    "budget_min": 5,
    "budget_max": 6,
    "start": True,
}


def test_sigkill_and_restart_on_postgres(tmp_path):
    pytest.importorskip("psycopg")
    port = free_port()
    api = f"http://127.0.0.1:{port}/api"
    with serve(URL, port, "--sim", "0", "--speedup", "20", cwd=tmp_path) as proc:
        mid = httpx.post(f"{api}/missions", json=MISSION, headers=CSRF).json()["mission"]
        wait_for(lambda: len(httpx.get(f"{api}/missions/{mid}/visits").json()) >= 5, 30, "visits")
        before = {v["node"] for v in httpx.get(f"{api}/missions/{mid}/visits").json()}
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
    with serve(URL, port, "--sim", "0", cwd=tmp_path):
        after = {v["node"] for v in httpx.get(f"{api}/missions/{mid}/visits").json()}
        state = httpx.get(f"{api}/missions/{mid}").json()["state"]
    assert before and before <= after
    assert state == "running"


def test_a_second_server_on_the_same_postgres_database_refuses(tmp_path):
    pytest.importorskip("psycopg")
    line = two_servers_refused(URL, tmp_path)
    assert "in use by another swarmsearch serve" in line and "advisory lock" in line
