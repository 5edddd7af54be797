from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))

TOP_DIR = Path(__file__).resolve().parents[2] / "shared" / "benchmarks" / "top"


@pytest.fixture
def top_dir() -> Path:
    if not TOP_DIR.is_dir():
        pytest.skip("the shared TOP benchmark folder is not next to the repository")
    return TOP_DIR
