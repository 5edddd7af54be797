"""Writing a file so that it is either the old one or the complete new one.

:func:`write_atomic` is the one implementation: the JSON files
(:func:`swarmsearch.instance.write_json_atomic`), the figures
(:func:`swarmsearch.plotting.tours.save_figure_atomic`) and text (CSV tables, Markdown
reports, :func:`write_text_atomic`) all go through it.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import IO, Any

from swarmsearch.errors import SwarmSearchError


def write_atomic(
    path: str | Path, write: Callable[[IO[Any]], object], binary: bool = False
) -> Path:
    """Call ``write`` on a temporary file next to ``path``, then rename it there.

    The folder is created if needed.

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
        if binary:
            with os.fdopen(fd, "wb") as f:
                write(f)
        else:
            with os.fdopen(fd, "w", encoding="utf-8", newline="") as f:
                write(f)
        os.replace(tmp, path)
    except BaseException as err:
        Path(tmp).unlink(missing_ok=True)
        if isinstance(err, OSError):
            raise SwarmSearchError(f"{path}: cannot write: {err.strerror or err}") from None
        raise
    return path


def write_text_atomic(path: str | Path, text: str) -> Path:
    """Write ``text`` (UTF-8) to a temporary file next to ``path``, then rename it there
    (see :func:`write_atomic`)."""
    return write_atomic(path, lambda f: f.write(text))
