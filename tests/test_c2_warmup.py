"""The C2 server warms the planners' kernels at start-up, in the background (issue 14).

A replan's time limit includes whatever its process has to compile or load first (a
compile: about a minute on a fresh install; a load from numba's cache: ~0.5 s in every new
worker process), so the server warms the processes that will plan, as it starts.
"""

from __future__ import annotations

import logging

import pytest

from c2support import local_client
from swarmsearch.c2 import service as service_module
from swarmsearch.c2.app import create_app
from swarmsearch.c2.settings import ServerSettings

#: What a planning worker reports of its own warm-up (read inside the worker).
_WORKER_STATE = (
    "(__import__('swarmsearch.c2.service', fromlist=['_'])._warm_seconds, "
    "__import__('swarmsearch.planners.swarm', fromlist=['_'])._READY)"
)


def test_each_planning_worker_warms_itself_as_it_starts(tmp_path):
    settings = ServerSettings(plan_in="process", plan_workers=1)
    app = create_app(str(tmp_path / "w.db"), run_engine=False, settings=settings)
    service = app.state.service
    try:
        jobs = service.warm_up()
        assert len(jobs) == 1
        assert jobs[0].result(timeout=300) >= 0.0
        # the worker's initializer warmed it (not the job): its own record says so
        seconds, ready = service._plan_processes().submit(eval, _WORKER_STATE).result(60)
        assert seconds is not None and seconds >= 0.0 and ready is True
    finally:
        service.close()


def test_planning_threads_warm_this_process(tmp_path):
    settings = ServerSettings(plan_in="thread")
    app = create_app(str(tmp_path / "t.db"), run_engine=False, settings=settings)
    service = app.state.service
    try:
        (job,) = service.warm_up()
        assert job.result(timeout=300) >= 0.0
        from swarmsearch.planners import swarm

        assert swarm._READY is True
    finally:
        service.close()


def test_a_failed_warm_up_is_logged_and_leaves_the_worker_usable(monkeypatch, caplog):
    import os

    def broken() -> float:
        raise RuntimeError("no compiler today")

    monkeypatch.setattr(service_module, "warm_kernels", broken)
    monkeypatch.setattr(service_module, "_warm_seconds", None)
    with caplog.at_level(logging.ERROR, logger="swarmsearch"):
        service_module.planning_worker(os.getppid())  # (its watch thread never fires)
    assert "warming the kernels failed" in caplog.text
    assert service_module._warm_seconds is None
    with pytest.raises(RuntimeError, match="no compiler"):
        service_module.warmed()  # a warm job says so: its callback logs it


def test_the_running_server_warms_up_at_start(tmp_path, monkeypatch):
    calls = []
    monkeypatch.setattr(service_module.C2Service, "warm_up", lambda self: calls.append(self))
    app = create_app(str(tmp_path / "s.db"), run_engine=True)
    with local_client(app) as c:
        assert c.get("/api/health").status_code == 200
    assert calls == [app.state.service]
