"""Writing a file so that it is either the old one or the complete new one.

The JSON files go through :func:`swarmsearch.instance.write_json_atomic`, the figures
through :func:`swarmsearch.plotting.tours.save_figure_atomic`; this is the same for text
(CSV tables, Markdown reports).
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

from swarmsearch.errors import SwarmSearchError


def write_text_atomic(path: str | Path, text: str) -> Path:
    """Write ``text`` (UTF-8) to a temporary file next to ``path``, then rename it there.

    Raises
    ------
    SwarmSearchError
        If the folder or the file cannot be written; ``path`` is then unchanged and no
        temporary file is left.
    """
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    except OSError as err:
        raise SwarmSearchError(f"{path}: cannot write: {err.strerror or err}") from None
    try:
        with os.fdopen(fd, "w", encoding="utf-8", newline="") as f:
            f.write(text)
        os.replace(tmp, path)
    except BaseException as err:
        Path(tmp).unlink(missing_ok=True)
        if isinstance(err, OSError):
            raise SwarmSearchError(f"{path}: cannot write: {err.strerror or err}") from None
        raise
    return path
