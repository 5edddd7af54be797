"""The README's walkthrough, run as written on the inputs shipped in ``examples/``."""

from __future__ import annotations

import json
import re
import shlex
import shutil
from pathlib import Path

import shapely
from shapely.geometry import Point, shape

from swarmsearch import Plan
from swarmsearch.cli import main

ROOT = Path(__file__).resolve().parents[1]


def walkthrough() -> list[list[str]]:
    """The ``swarmsearch`` commands of the README's block that starts with ``area``."""
    blocks = re.findall(r"```bash\n(.*?)```", (ROOT / "README.md").read_text(), re.S)
    block = next(b for b in blocks if "swarmsearch area examples/" in b)
    commands = []
    for line in block.replace("\\\n", " ").splitlines():
        argv = shlex.split(line, comments=True)
        if argv and argv[0] == "swarmsearch" and argv[1] != "serve":
            commands.append(argv[1:])
    return commands


def test_the_readme_walkthrough_runs_on_the_examples(tmp_path, monkeypatch, capsys):
    shutil.copytree(ROOT / "examples", tmp_path / "examples")
    monkeypatch.chdir(tmp_path)
    commands = walkthrough()
    assert [c[0] for c in commands] == ["area", "plan", "export"]
    for argv in commands:
        assert main(argv) == 0, capsys.readouterr().err
    assert capsys.readouterr().err == ""  # no warning either (no leg crosses the zone)

    plan = Plan.load("area-plan.json")
    assert plan.is_feasible() and plan.instance.n > 100
    zones = json.loads(Path("examples/exclusions.geojson").read_text())
    zone = shape(zones["features"][0]["geometry"])
    assert shapely.area(zone) > 0
    flying = [k for k, tour in enumerate(plan.tours) if len(set(tour)) > 1]
    files = sorted(p.name for p in Path("missions").iterdir())
    assert files == [f"area-plan-uav{k + 1}.plan" for k in flying]  # numbered from 1
    for name in files:
        mission = json.loads((Path("missions") / name).read_text())
        items = mission["mission"]["items"]
        points = [it["params"][4:6] for it in items if it.get("command") == 16]  # waypoints
        assert points, name
        # checked against the zone file itself, not through swarmsearch.geo
        assert not any(zone.contains(Point(lon, lat)) for lat, lon in points), name
