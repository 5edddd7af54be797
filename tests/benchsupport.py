"""The benchmark scripts for the tests that run or import them."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

#: The repository's ``benchmarks/`` folder (``conftest.py`` puts it on ``sys.path``, so its
#: modules import as top-level ones).
BENCH = Path(__file__).resolve().parents[1] / "benchmarks"


def run_bench(script: str, *argv: str, timeout: float = 600) -> subprocess.CompletedProcess:
    """Run ``benchmarks/<script>`` with ``argv`` in this interpreter; output captured."""
    return subprocess.run(
        [sys.executable, str(BENCH / script), *argv],
        capture_output=True,
        text=True,
        check=False,
        timeout=timeout,
    )


def committed_results(*names: str) -> dict[str, bytes]:
    """The bytes of the committed result files ``names`` that exist (to check that a refused
    ``--write`` left them alone)."""
    folder = BENCH / "results"
    return {name: (folder / name).read_bytes() for name in names if (folder / name).exists()}
