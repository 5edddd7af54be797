from __future__ import annotations

import os
import sys
from pathlib import Path
from typing import Any

import pytest
from hypothesis import settings

sys.path.insert(0, str(Path(__file__).parent))
# the benchmark scripts' modules (``_results``, ``bench_*``), for the tests of the benchmarks
sys.path.insert(1, str(Path(__file__).resolve().parents[1] / "benchmarks"))

from needs import CI

# No per-example deadline anywhere (a loaded machine is not a failing test). Under CI the
# examples are derandomized: the same run every time, so CI never fails at random; an
# ordinary run draws new examples and may find new bugs (Hypothesis keeps them in its
# database and replays them first).
settings.register_profile("dev", deadline=None)
settings.register_profile("ci", deadline=None, derandomize=True, print_blob=True)
settings.load_profile("ci" if CI else "dev")

#: The shared TOP benchmark: $SWARMSEARCH_TOP_DIR (as for `experiment top`), else the
#: folder next to the repository.
TOP_DIR = Path(
    os.environ.get("SWARMSEARCH_TOP_DIR")
    or Path(__file__).resolve().parents[2] / "shared" / "benchmarks" / "top"
)


@pytest.fixture
def top_dir() -> Path:
    if not TOP_DIR.is_dir():
        pytest.skip(f"no TOP benchmark folder at {TOP_DIR} (set SWARMSEARCH_TOP_DIR)")
    return TOP_DIR


@pytest.fixture
def app(tmp_path: Path) -> Any:
    """A C2 app on a fresh SQLite database, without its ticker (tests tick it)."""
    from swarmsearch.c2.app import create_app

    return create_app(str(tmp_path / "c2.db"), run_engine=False)


@pytest.fixture
def client(app: Any) -> Any:
    """FastAPI's test client for ``app``, as the server's own page would call it."""
    from c2support import local_client

    with local_client(app) as c:
        yield c


# -- the numba kernels compile while the waiting tests run --------------------------------------
#: Test files that mostly wait (browser, servers, MAVLink links) and plan with GB/DP: they run
#: first, while a background ``swarmsearch warmup`` compiles the swarm and routing kernels into
#: numba's cache on the other core (about 45 s of CPU on a fresh clone). Every other test
#: waits for that process before it starts, so no kernel is compiled twice.
#:
#: The suite runs on two pytest-xdist workers (``addopts``) with whole files per worker, so
#: two waiting files overlap. Every worker collects (and orders) the same items, so all of
#: them agree whether a warm-up runs; the first worker (or the only process, without xdist)
#: starts it, and its wrapper writes the exit code to a file named after the run, which
#: every worker waits for.
WAITING_FIRST = (
    "test_c2_web.py",
    "test_c2_ardupilot.py",
    "test_c2_server.py",
    "test_c2_mavlink.py",
    "test_c2_hardening.py",
    "test_c2_incident.py",
    "test_upload.py",
)
#: Runs ``swarmsearch warmup`` and then writes its exit code to argv[1] (atomically).
_WARMUP = """
import os, subprocess, sys
code = subprocess.call([sys.executable, "-m", "swarmsearch", "warmup"])
with open(sys.argv[1] + ".tmp", "w") as fh:
    fh.write(str(code))
os.replace(sys.argv[1] + ".tmp", sys.argv[1])
"""
_warmup: dict[str, Any] = {}


def pytest_configure(config: Any) -> None:
    """Give the run an id its xdist workers share (they get the controller's ``testrunuid``)."""
    if getattr(config, "workerinput", None) is None:
        import uuid

        if getattr(config.option, "testrunuid", None) is None:
            config.option.testrunuid = uuid.uuid4().hex


def _done_file(config: Any) -> Path:
    import tempfile

    workerinput = getattr(config, "workerinput", None)
    run = config.option.testrunuid if workerinput is None else workerinput["testrunuid"]
    return Path(tempfile.gettempdir()) / f"swarmsearch-warmup-{run}.rc"


def _unique_node_ids(items: list[Any]) -> None:
    """Give every item its own node id: pytest-xdist schedules by node id, so items sharing
    one run once. Schemathesis's items (one per API operation) all carry the test's id; each
    gets its name's id instead, e.g. ``...::test_api_conforms_to_its_schema[GET /api/health]``.
    """
    from collections import Counter

    count = Counter(i.nodeid for i in items)
    for item in items:
        if count[item.nodeid] > 1:
            unique = f"{item.nodeid.rpartition('::')[0]}::{item.name}"
            # no public setter: pytest < 9.2 keeps the id in ``_nodeid``, 9.2 in ``_id`` (a
            # NodeId); the check below fails the run if a later pytest keeps it elsewhere
            if isinstance(getattr(item, "_id", None), str) or not hasattr(item, "_id"):
                item._nodeid = unique
            else:
                item._id = type(item._id).parse(unique)
    repeated = [n for n, k in Counter(i.nodeid for i in items).items() if k > 1]
    if repeated:
        raise pytest.UsageError(f"test items share a node id (xdist would run one): {repeated}")


def pytest_collection_modifyitems(session: Any, config: Any, items: list[Any]) -> None:
    _unique_node_ids(items)
    first = [i for i in items if i.path.name in WAITING_FIRST]
    if not first or len(first) == len(items):
        return  # a run of some files only: nothing to overlap
    import subprocess

    rest = [i for i in items if i.path.name not in WAITING_FIRST]
    items[:] = first + rest
    done = _done_file(config)
    _warmup["done"] = done
    workerinput = getattr(config, "workerinput", None)
    if workerinput is None or workerinput["workerid"] == "gw0":
        log = open(config.rootpath / ".pytest-warmup.log", "w")
        _warmup["log"] = log
        _warmup["proc"] = subprocess.Popen(
            [sys.executable, "-c", _WARMUP, str(done)], stdout=log, stderr=subprocess.STDOUT
        )


def pytest_runtest_setup(item: Any) -> None:
    done = _warmup.get("done")
    if done is None or item.path.name in WAITING_FIRST:
        return
    import time

    proc = _warmup.get("proc")
    give_up = time.monotonic() + 900  # a guard only: the warm-up takes about a minute
    while not done.exists() and time.monotonic() < give_up:
        if proc is not None and proc.poll() is not None and not done.exists():
            break  # the wrapper itself died: nothing more to wait for
        time.sleep(0.2)
    code = done.read_text() if done.exists() else "?"
    _warmup.pop("done")
    if code != "0":  # the tests compile what they need themselves; say why it is slow
        print(f"\nswarmsearch warmup failed (exit {code}): see .pytest-warmup.log", file=sys.stderr)


def pytest_sessionfinish(session: Any, exitstatus: int) -> None:
    proc = _warmup.pop("proc", None)
    if proc is not None:
        if exitstatus == pytest.ExitCode.INTERRUPTED:
            proc.kill()  # interrupted: do not leave it behind
        proc.wait()  # otherwise another worker may still be waiting for it
        _warmup.pop("log").close()
    if getattr(session.config, "workerinput", None) is None:  # the controller, or no xdist
        _done_file(session.config).unlink(missing_ok=True)
