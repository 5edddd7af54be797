from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))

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
