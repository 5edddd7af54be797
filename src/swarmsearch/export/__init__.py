"""Mission files for ground stations, autopilots and GIS tools, from geographic plans.

Each format is a module with ``render(plan, stem) -> {file name: bytes}``;
:data:`FORMATS` maps the format names of ``swarmsearch export --format`` to them, and
:func:`export` renders everything in memory before it writes a file, so an error
leaves no partial export behind.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from swarmsearch.errors import SwarmSearchError
from swarmsearch.export import dji, geojson, kml, qgc, wpl
from swarmsearch.export._common import geo_frame, write_files
from swarmsearch.plan import Plan

Renderer = Callable[[Plan, str], dict[str, bytes]]

#: Format name -> renderer.
FORMATS: dict[str, Renderer] = {
    "qgc": qgc.render,
    "wpl": wpl.render,
    "kml": kml.render,
    "geojson": geojson.render,
    "dji": dji.render,
}


def render(plan: Plan, fmt: str, stem: str = "plan") -> dict[str, bytes]:
    """The files of one format, in memory.

    Raises
    ------
    SwarmSearchError
        For an unknown format or a plan without a geographic frame.
    """
    if fmt not in FORMATS:
        raise SwarmSearchError(f"unknown export format {fmt!r} (known: {', '.join(FORMATS)})")
    geo_frame(plan)
    return FORMATS[fmt](plan, stem)


def export(plan: Plan, fmt: str, outdir: str | Path, stem: str = "plan") -> list[Path]:
    """Write the files of one format into ``outdir``; returns their paths."""
    return write_files(outdir, render(plan, fmt, stem))


__all__ = ["FORMATS", "export", "render"]
