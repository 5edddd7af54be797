"""Terrain from a DEM (``swarmsearch area --dem``): heights above the ground below.

Each test writes its own small GeoTIFF with rasterio: a Gaussian hill in UTM zone 32N
(EPSG:32632) under the test area near Zurich. Heights in the files are checked against
the hill's formula at the waypoints (independent of the package's sampling).
"""

from __future__ import annotations

import json
import math
import zipfile
from pathlib import Path

import numpy as np
import pyproj
import pytest
from lxml import etree

from swarmsearch import Instance, geo
from swarmsearch import plan as make_plan
from swarmsearch.cli import main
from swarmsearch.vehicles.mission import MAV_CMD_NAV_WAYPOINT, mission_points, uav_mission
from test_geo import AREA, write

rasterio = pytest.importorskip("rasterio")
from rasterio.transform import Affine  # noqa: E402

UTM = pyproj.Transformer.from_crs("EPSG:4326", "EPSG:32632", always_xy=True)
CENTRE = UTM.transform(8.548, 47.375)  # the middle of the area
BASE_M, HILL_M, SIGMA_M = 400.0, 120.0, 350.0


def hill(e: np.ndarray, n: np.ndarray) -> np.ndarray:
    r2 = (e - CENTRE[0]) ** 2 + (n - CENTRE[1]) ** 2
    return BASE_M + HILL_M * np.exp(-r2 / (2 * SIGMA_M**2))


def write_dem(path: Path, half: float = 2500.0, crs: str | None = "EPSG:32632") -> Path:
    cell = 5.0
    size = int(2 * half / cell)
    west, north = CENTRE[0] - half, CENTRE[1] + half
    e = west + cell * (np.arange(size) + 0.5)
    n = north - cell * (np.arange(size) + 0.5)
    grid = hill(e[None, :], n[:, None]).astype(np.float32)
    with rasterio.open(
        path,
        "w",
        driver="GTiff",
        height=size,
        width=size,
        count=1,
        dtype="float32",
        crs=crs,
        transform=Affine(cell, 0.0, west, 0.0, -cell, north),
        nodata=-9999.0,
    ) as ds:
        ds.write(grid, 1)
    return path


def make(tmp_path: Path, dem: Path, *extra: str) -> tuple[int, Path]:
    area = write(tmp_path / "a.geojson", AREA)
    out = tmp_path / "i.json"
    argv = ["area", str(area), "--launch", "47.369,8.539", "--uavs", "2", "--spacing", "120"]
    return main([*argv, "--altitude", "40", "--dem", str(dem), *extra, "-o", str(out)]), out


def test_heights_follow_the_ground(tmp_path):
    code, out = make(tmp_path, write_dem(tmp_path / "hill.tif"))
    assert code == 0
    inst = Instance.load(out)
    frame = geo.frame_of(inst)
    assert inst.frame["altitude_reference"] == "ground"
    launch_ground = float(hill(*map(np.array, UTM.transform(8.539, 47.369))))
    assert frame.terrain_model().launch == pytest.approx(launch_ground, abs=0.05)
    result = make_plan(inst, "gb")
    for k in range(2):
        items = [it for it in uav_mission(result, k) if it.command == MAV_CMD_NAV_WAYPOINT]
        points, _ = mission_points(result, k)
        lonlat = frame.to_lonlat(points)
        ground = hill(*map(np.asarray, UTM.transform(lonlat[:, 0], lonlat[:, 1])))
        # relative to the launch point: 40 m above the ground under each waypoint
        expected = 40.0 + ground - launch_ground
        assert np.allclose([it.alt for it in items], expected, atol=0.5)
        assert np.ptp([it.alt for it in items]) > 30.0  # the hill is really followed
    # QGC records the launch elevation; KML draws absolute heights
    result.save(tmp_path / "p.json")
    assert main(["export", str(tmp_path / "p.json"), "-f", "qgc", "-o", str(tmp_path / "q")]) == 0
    doc = json.loads((tmp_path / "q" / "p-uav1.plan").read_text())
    assert doc["mission"]["plannedHomePosition"][2] == pytest.approx(launch_ground, abs=0.05)
    assert main(["export", str(tmp_path / "p.json"), "-f", "kml", "-o", str(tmp_path / "k")]) == 0
    root = etree.parse(str(tmp_path / "k" / "p.kml")).getroot()
    ns = {"k": "http://www.opengis.net/kml/2.2"}
    assert {m.text for m in root.findall(".//k:LineString/k:altitudeMode", ns)} == {"absolute"}
    line = root.find(".//k:LineString/k:coordinates", ns).text.split()
    lon, lat, z = (float(v) for v in line[1].split(","))
    assert z == pytest.approx(40.0 + float(hill(*map(np.array, UTM.transform(lon, lat)))), abs=0.5)
    assert main(["export", str(tmp_path / "p.json"), "-f", "dji", "-o", str(tmp_path / "d")]) == 0
    with zipfile.ZipFile(tmp_path / "d" / "p-uav1.kmz") as archive:
        wpml = etree.fromstring(archive.read("wpmz/waylines.wpml"))
    heights = [float(h.text) for h in wpml.iter("{http://www.dji.com/wpmz/1.0.2}executeHeight")]
    items = [it for it in uav_mission(result, 0) if it.command == MAV_CMD_NAV_WAYPOINT]
    assert np.allclose(heights, [it.alt for it in items], atol=0.01)


def test_low_legs_are_reported(tmp_path, caplog):
    # a 40 m altitude over a 120 m hill: legs between waypoints on either side of the
    # top cut into it, and the export says so
    code, out = make(tmp_path, write_dem(tmp_path / "hill.tif"), "--clearance", "39")
    assert code == 0
    make_plan(Instance.load(out), "gb").save(tmp_path / "p.json")
    assert main(["export", str(tmp_path / "p.json"), "-f", "wpl", "-o", str(tmp_path)]) == 0
    warnings = [r.getMessage() for r in caplog.records if r.levelname == "WARNING"]
    assert any("closer than --clearance 39 m to the ground" in w for w in warnings)


@pytest.mark.parametrize(
    ("kind", "message"),
    [("small", "does not cover the area"), ("nocrs", "has no coordinate reference system")],
)
def test_bad_dem(tmp_path, capsys, kind, message):
    if kind == "small":
        dem = write_dem(tmp_path / "d.tif", half=300.0)
    else:
        dem = write_dem(tmp_path / "d.tif", crs=None)
    code, out = make(tmp_path, dem)
    err = capsys.readouterr().err
    assert code == 2 and message in err and err.count("\n") == 1, err
    assert not out.exists()


def test_no_dem_says_heights_are_above_launch(tmp_path, capsys):
    area = write(tmp_path / "a.geojson", AREA)
    argv = ["area", str(area), "--launch", "47.369,8.539", "--uavs", "2", "--spacing", "120"]
    assert main([*argv, "-o", str(tmp_path / "i.json")]) == 0
    assert "heights are above the launch point" in capsys.readouterr().out
    assert math.isfinite(geo.frame_of(Instance.load(tmp_path / "i.json")).altitude)
