"""The ``swarmsearch area``, ``export`` and ``upload`` commands (real geography and drones)."""

from __future__ import annotations

import argparse
import logging
import math
import re
from pathlib import Path
from typing import TYPE_CHECKING

from swarmsearch.argtypes import nonneg_float, positive_float, positive_int
from swarmsearch.errors import SwarmSearchError
from swarmsearch.flightcli import add_flight_options, describe, with_flight_options

if TYPE_CHECKING:
    from swarmsearch.plan import Plan

logger = logging.getLogger("swarmsearch")


def _budgets(args: argparse.Namespace) -> list[float]:
    """Budgets in seconds from ``--budgets`` (minutes) or the ``--budget-min/max`` range."""
    if args.budgets is not None:
        try:
            minutes = [float(b) for b in args.budgets.split(",")]
        except ValueError:
            raise SwarmSearchError(
                f"--budgets {args.budgets!r}: expected minutes separated by commas, e.g. 25,30"
            ) from None
        if args.uavs is not None and args.uavs != len(minutes):
            raise SwarmSearchError(
                f"--budgets gives {len(minutes)} budgets but --uavs is {args.uavs}"
            )
        return [m * 60.0 for m in minutes]
    if args.uavs is None:
        raise SwarmSearchError("give --uavs K (and --budget-min/--budget-max), or --budgets")
    from swarmsearch.generators import draw_budgets

    return draw_budgets(args.uavs, args.budget_min, args.budget_max, args.seed)


def _spacing(args: argparse.Namespace) -> tuple[float, float | None, tuple[float, float] | None]:
    """``(spacing across, spacing along or None, footprint or None)`` from the options."""
    from swarmsearch import geo

    camera = [f"--{k}" for k in ("hfov", "vfov", "sensor") if getattr(args, k) is not None]
    if args.spacing is not None:
        if camera:
            raise SwarmSearchError(f"give either --spacing or {camera[0]}/--overlap, not both")
        return float(args.spacing), None, None
    if args.hfov is None:
        raise SwarmSearchError("give --spacing M, or the camera's --hfov DEG (and --overlap PCT)")
    if args.vfov is not None and args.sensor is not None:
        raise SwarmSearchError("give either --vfov or --sensor, not both")
    vfov = args.hfov
    if args.sensor is not None:
        vfov = geo.vfov_from_sensor(args.hfov, *args.sensor)
    elif args.vfov is not None:
        vfov = args.vfov
    else:
        logger.info("no --vfov or --sensor: assuming a square footprint")
    front = args.overlap if args.front_overlap is None else args.front_overlap
    for label, pct in (("--overlap", args.overlap), ("--front-overlap", front)):
        if not 0 <= pct < 100:
            raise SwarmSearchError(f"{label}: must be in [0, 100) percent, got {pct:g}")
    across, along = geo.camera_footprint(args.altitude, args.hfov, vfov)
    return across * (1 - args.overlap / 100), along * (1 - front / 100), (across, along)


def _sensor(text: str) -> tuple[float, float]:
    """``WxH`` (e.g. ``4x3`` or ``6000x4000``): the sensor's aspect."""
    try:
        width, height = (float(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected WIDTHxHEIGHT, e.g. 4x3: {text!r}") from None
    if not (width > 0 and height > 0 and math.isfinite(width) and math.isfinite(height)):
        raise argparse.ArgumentTypeError(f"width and height must be positive: {text!r}")
    return width, height


def _grid_angle(text: str) -> float | str:
    """``auto`` or a bearing in degrees."""
    if text.strip().lower() == "auto":
        return "auto"
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected degrees or 'auto': {text!r}") from None
    if not (math.isfinite(value) and -360 <= value <= 360):
        raise argparse.ArgumentTypeError(f"must be within [-360, 360] degrees: {text!r}")
    return value


def _margin(text: str) -> float:
    value = nonneg_float(text)
    if not math.isfinite(value) or value > 10_000:
        raise argparse.ArgumentTypeError(f"must be at most 10000 m: {text!r}")
    return value


def _cmd_area(args: argparse.Namespace) -> int:
    from swarmsearch import geo

    out = Path(args.output)
    if out.suffix.lower() != ".json":
        raise SwarmSearchError(f"{out}: the file name must end in .json")
    area = geo.read_area(args.area, "area")
    exclusions = geo.read_area(args.exclude, "exclusions") if args.exclude else None
    spacing, along, footprint = _spacing(args)
    inst = geo.area_instance(
        area,
        geo.parse_latlon(args.launch),
        _budgets(args),
        spacing=spacing,
        altitude=args.altitude,
        speed=args.speed,
        exclusions=exclusions,
        spacing_along=along,
        footprint=footprint,
        grid_angle=args.grid_angle,
        zone_margin=args.zone_margin,
        fence_margin=args.fence_margin,
        edge_margin=args.edge_margin,
        dem=args.dem,
        clearance=args.clearance,
        max_waypoints=args.max_waypoints,
        max_launch_distance=args.max_launch_distance,
        name=Path(args.area).stem,
        meta={"generator": "area", "area_file": Path(args.area).name, "seed": args.seed},
    )
    inst = with_flight_options(inst, args)
    inst.save(out)
    frame = geo.frame_of(inst)
    apart = f"{spacing:.1f} m" if along is None else f"{spacing:.1f} x {along:.1f} m"
    print(
        f"wrote {out}: {inst.n - 1} waypoints {apart} apart (rows at {frame.grid_angle:g}°) "
        "+ launch point, "
        f"{inst.n_uavs} UAVs, budgets "
        + ", ".join(f"{b / 60:.1f}" for b in inst.budgets)
        + f" min, altitude {args.altitude:g} m above "
        + ("the ground (DEM)" if frame.terrain is not None else "the launch point")
        + (f"; {describe(inst)}" if inst.has_flight_model else "")
    )
    if frame.terrain is None:
        print("(no --dem: heights are above the launch point, not above the ground below)")
    return 0


def _cmd_export(args: argparse.Namespace) -> int:
    from swarmsearch import export
    from swarmsearch.plan import Plan
    from swarmsearch.vehicles.mission import flying_uavs

    plan = Plan.load(args.plan)
    stem = args.name or Path(args.plan).stem
    paths = export.export(plan, args.format, args.output, stem)
    idle = len(plan.tours) - len(flying_uavs(plan)) if args.format in _PER_UAV else 0
    for path in paths:
        print(f"wrote {path}")
    if idle:
        print(f"({idle} UAV(s) stay home in this plan: no mission file for them)")
    warn_crossings(plan, None)
    warn_terrain(plan, None)
    return 0


def warn_terrain(plan: Plan, uav: int | None = None) -> None:
    """Warn about legs (of every UAV, or of UAV ``uav``) closer to the ground than the
    frame's clearance (instances made with ``--dem`` only)."""
    if plan.instance.frame is None or plan.instance.frame.get("terrain") is None:
        return
    import numpy as np

    from swarmsearch import geo, terrain
    from swarmsearch.vehicles.mission import flying_uavs, mission_points

    frame = geo.frame_of(plan.instance)
    model = frame.terrain_model()
    assert model is not None
    minimum = frame.clearance if frame.clearance is not None else 0.0
    low = []
    for k in flying_uavs(plan):
        if uav is not None and k != uav:
            continue
        inner = mission_points(plan, k)[0]
        points = np.vstack([[0.0, 0.0], inner, [0.0, 0.0]])
        heights = model.launch + np.r_[frame.altitude, frame.heights(inner), frame.altitude]
        low += terrain.clearance(model, points, heights, k, minimum)
    if low:
        worst = min(low, key=lambda leg: leg.clearance)
        logger.warning(
            "%d leg(s) pass closer than --clearance %g m to the ground between waypoints "
            "(worst: UAV %d, %.1f m above it, between mission points %d and %d): raise "
            "--altitude or check the terrain before flying",
            len(low),
            minimum,
            worst.uav + 1,
            worst.clearance,
            worst.a,
            worst.b,
        )


def warn_crossings(plan: Plan, uav: int | None = None) -> None:
    """Warn about legs (of every UAV, or of UAV ``uav`` only) across exclusion zones."""
    if plan.instance.frame is None:
        return
    from swarmsearch import geo

    found = geo.crossings(plan.instance, dict(enumerate(plan.tours)))
    found = [c for c in found if uav is None or c.uav == uav]
    if found:
        logger.warning(geo.describe_crossings(found))


_PER_UAV = ("qgc", "wpl", "dji")

#: The names of :data:`swarmsearch.export.FORMATS`, here so that building the parser does
#: not import shapely and pyproj (a test keeps the two equal).
EXPORT_FORMATS = ("qgc", "wpl", "kml", "geojson", "dji")


def _cmd_upload(args: argparse.Namespace) -> int:
    from swarmsearch import vehicles
    from swarmsearch.geo import frame_of
    from swarmsearch.plan import Plan
    from swarmsearch.vehicles.mission import with_home

    plan = Plan.load(args.plan)
    k = args.uav - 1
    items = vehicles.uav_mission(plan, k)
    warn_crossings(plan, k)
    warn_terrain(plan, k)
    vehicle = vehicles.connect(args.connection, args.timeout)
    try:
        if getattr(vehicle, "is_ardupilot", False):
            items = with_home(items, frame_of(plan.instance))
        vehicle.upload_mission(items)
        print(
            f"uploaded UAV {args.uav}'s mission ({len(items)} items) to system "
            f"{vehicle.system_id} on {args.connection}"
        )
    finally:
        vehicle.close()
    return 0


def add_parsers(sub: argparse._SubParsersAction) -> None:
    """Add the ``area``, ``export`` and ``upload`` commands."""
    ar = sub.add_parser("area", help="make an instance from a GeoJSON search area")
    ar.add_argument("area", help="AREA.geojson: Polygon/MultiPolygon in longitude/latitude")
    ar.add_argument(
        "--launch",
        required=True,
        metavar="LAT,LON",
        help="launch point (source); southern/western ones as --launch -16.8,179.99 work",
    )
    # argparse takes "-16.8,179.99" for an option (its negative-number pattern has no
    # comma): let this command's parser read a negative LAT,LON pair as a value.
    ar._negative_number_matcher = re.compile(
        r"^-\d+$|^-\d*\.\d+$|^-\d*\.?\d+\s*[,;]\s*-?\d*\.?\d+$"
    )
    ar.add_argument("--uavs", type=positive_int, help="number of UAVs")
    ar.add_argument("--budgets", metavar="M1,M2,...", help="budget of each UAV in minutes")
    ar.add_argument("--budget-min", type=nonneg_float, default=20.0, help="minutes (default 20)")
    ar.add_argument("--budget-max", type=nonneg_float, default=30.0, help="minutes (default 30)")
    ar.add_argument(
        "--altitude", type=positive_float, default=40.0, help="m above launch (default 40)"
    )
    ar.add_argument("--spacing", type=positive_float, help="waypoint spacing in metres")
    ar.add_argument("--hfov", type=positive_float, help="camera horizontal field of view, degrees")
    ar.add_argument("--vfov", type=positive_float, help="camera vertical field of view, degrees")
    ar.add_argument(
        "--sensor", type=_sensor, metavar="WxH", help="sensor aspect instead of --vfov (4x3)"
    )
    ar.add_argument(
        "--overlap", type=nonneg_float, default=20.0, help="side overlap across track %% (20)"
    )
    ar.add_argument(
        "--front-overlap", type=nonneg_float, help="overlap along track %% (default --overlap)"
    )
    ar.add_argument(
        "--grid-angle",
        type=_grid_angle,
        default=0.0,
        metavar="DEG|auto",
        help="bearing of the grid rows, degrees from north, or auto (fewest waypoints)",
    )
    ar.add_argument("--exclude", metavar="ZONES.geojson", help="no-fly zones (legs go around)")
    ar.add_argument(
        "--zone-margin", type=_margin, default=20.0, help="metres legs keep from zones (20)"
    )
    ar.add_argument(
        "--fence-margin", type=_margin, default=30.0, help="geofence margin in metres (30)"
    )
    ar.add_argument(
        "--edge-margin",
        type=_margin,
        help="metres waypoints keep from the area edge and zones (half the footprint, >= 5)",
    )
    ar.add_argument(
        "--dem",
        metavar="FILE.tif",
        help="GeoTIFF elevation model (any CRS): --altitude is then above the ground below",
    )
    ar.add_argument(
        "--clearance", type=_margin, default=20.0, help="metres above ground between waypoints"
    )
    ar.add_argument("--speed", type=positive_float, default=10.0, help="m/s (default 10)")
    ar.add_argument("--max-waypoints", type=positive_int, default=5000, help="default 5000")
    ar.add_argument(
        "--max-launch-distance", type=positive_float, default=5000.0, help="metres (default 5000)"
    )
    ar.add_argument("--seed", type=int, default=0, help="seed for drawn budgets (default 0)")
    ar.add_argument("-o", "--output", required=True, help="INSTANCE.json to write")
    add_flight_options(ar, geographic=True)
    ar.set_defaults(func=_cmd_area)

    ex = sub.add_parser("export", help="write mission files of a geographic plan")
    ex.add_argument("plan", help="PLAN.json (of an instance made by `area`)")
    ex.add_argument("--format", "-f", required=True, choices=EXPORT_FORMATS)
    ex.add_argument("--name", help="file name stem (default: the plan's)")
    ex.add_argument("-o", "--output", required=True, metavar="OUTDIR", help="folder to write to")
    ex.set_defaults(func=_cmd_export)

    up = sub.add_parser("upload", help="upload one UAV's mission to a vehicle over MAVLink")
    up.add_argument("plan", help="PLAN.json (of an instance made by `area`)")
    up.add_argument(
        "--uav", type=positive_int, required=True, metavar="K", help="UAV number, from 1"
    )
    up.add_argument(
        "--connection",
        default="udpin://0.0.0.0:14540",
        help="MAVSDK connection URL (default udpin://0.0.0.0:14540)",
    )
    up.add_argument("--timeout", type=positive_float, default=10.0, help="seconds (default 10)")
    up.set_defaults(func=_cmd_upload)
