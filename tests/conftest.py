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
