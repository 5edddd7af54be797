from __future__ import annotations

import os
import sys
from pathlib import Path
from typing import Any

import pytest
from hypothesis import settings

sys.path.insert(0, str(Path(__file__).parent))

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
WAITING_FIRST = (
    "test_c2_web.py",
    "test_c2_ardupilot.py",
    "test_c2_server.py",
    "test_c2_mavlink.py",
    "test_c2_hardening.py",
    "test_c2_incident.py",
    "test_upload.py",
)
_warmup: dict[str, Any] = {}


def pytest_collection_modifyitems(session: Any, config: Any, items: list[Any]) -> None:
    first = [i for i in items if i.path.name in WAITING_FIRST]
    if not first or len(first) == len(items):
        return  # a run of some files only: nothing to overlap
    import subprocess

    rest = [i for i in items if i.path.name not in WAITING_FIRST]
    items[:] = first + rest
    log = open(config.rootpath / ".pytest-warmup.log", "w")
    _warmup["log"] = log
    _warmup["proc"] = subprocess.Popen(
        [sys.executable, "-m", "swarmsearch", "warmup"], stdout=log, stderr=subprocess.STDOUT
    )


def pytest_runtest_setup(item: Any) -> None:
    proc = _warmup.get("proc")
    if proc is None or item.path.name in WAITING_FIRST:
        return
    code = proc.wait()
    _warmup.pop("proc")
    _warmup.pop("log").close()
    if code != 0:  # the tests compile what they need themselves; say why it is slow
        print(f"\nswarmsearch warmup failed (exit {code}): see .pytest-warmup.log", file=sys.stderr)


def pytest_sessionfinish(session: Any, exitstatus: int) -> None:
    proc = _warmup.pop("proc", None)
    if proc is not None:  # interrupted before the other tests: do not leave it behind
        proc.kill()
        proc.wait()
        _warmup.pop("log").close()
