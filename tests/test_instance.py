from __future__ import annotations

import json
import math

import numpy as np
import pytest

from swarmsearch import Instance, InvalidInstanceError, SwarmSearchError, generators
from swarmsearch.top import read_top

BASE = {"nodes": [[0, 0], [30, 40], [60, 80]], "source": 0, "speed": 10.0, "budgets": [100.0, 50]}


def with_(**changes):
    data = {**BASE, **changes}
    return {k: v for k, v in data.items() if v is not ...}


def test_costs_are_distance_over_speed():
    inst = Instance.from_dict(BASE)
    assert inst.travel_time(0, 1) == 5.0
    assert inst.travel_times(2).tolist() == [10.0, 5.0, 0.0]
    assert inst.path_time([0, 2, 1, 0]) == 20.0
    assert np.array_equal(inst.cost_matrix()[1], inst.travel_times(1))
    assert inst.starts == (0, 0)
    assert inst.scores.tolist() == [1.0, 1.0, 1.0]


@pytest.mark.parametrize(
    ("change", "field"),
    [
        ({"budgets": [100.0, -1.0]}, "budgets[1]"),
        ({"budgets": [math.inf]}, "budgets[0]"),
        ({"budgets": []}, "budgets"),
        ({"budgets": "100"}, "budgets"),
        ({"source": 3}, "source"),
        ({"source": -1}, "source"),
        ({"source": 1.5}, "source"),
        ({"source": True}, "source"),
        ({"nodes": []}, "nodes"),
        ({"nodes": [[0, 0], [1]]}, "nodes[1]"),
        ({"nodes": [[0, 0], [1, "a"]]}, "nodes[1][1]"),
        ({"nodes": [[0, 0], [1, float("nan")]]}, "nodes[1][1]"),
        ({"speed": 0}, "speed"),
        ({"speed": -2}, "speed"),
        ({"scores": [1, 2]}, "scores"),
        ({"scores": [1, -2, 1]}, "scores[1]"),
        ({"starts": [0]}, "starts"),
        ({"starts": [0, 7]}, "starts[1]"),
        ({"name": 5}, "name"),
        ({"budget": [1]}, "unknown field 'budget'"),
        ({"speed": ...}, "speed: missing"),
    ],
)
def test_invalid_fields_are_named(change, field):
    with pytest.raises(InvalidInstanceError) as info:
        Instance.from_dict(with_(**change))
    assert field in str(info.value)


def test_duplicate_coordinates_are_fine():
    inst = Instance.from_dict(with_(nodes=[[0, 0], [0, 0], [1, 1]]))
    assert inst.travel_time(0, 1) == 0.0


def test_json_round_trip_keeps_everything(tmp_path):
    inst = Instance.from_dict(
        with_(scores=[0, 2.5, 1], starts=[1, 0], name="x", meta={"generator": "hand"})
    )
    path = tmp_path / "inst.json"
    inst.save(path)
    back = Instance.load(path)
    assert back.digest == inst.digest
    assert back.scores.tolist() == [0, 2.5, 1]
    assert back.starts == (1, 0)
    assert json.loads(path.read_text())["name"] == "x"


def test_instance_is_immutable():
    inst = Instance.from_dict(BASE)
    with pytest.raises((AttributeError, TypeError)):
        inst.source = 1  # type: ignore[misc]
    with pytest.raises(ValueError):
        inst.coords[0, 0] = 5.0
    changed = inst.replace(budgets=[1.0], starts=None)
    assert changed.n_uavs == 1 and inst.n_uavs == 2


def test_load_reports_bad_json_and_missing_file(tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text('{"nodes": [[0, 0]], ')
    with pytest.raises(SwarmSearchError, match="not valid JSON"):
        Instance.load(bad)
    with pytest.raises(SwarmSearchError, match="no such file"):
        Instance.load(tmp_path / "missing.json")


def test_grid_generator_matches_the_paper():
    inst = generators.grid(20, 30, 2000, 3000, n_uavs=5, rng=3)
    assert inst.n == 600
    assert inst.coords[inst.source].tolist() == [0.0, 0.0]
    assert inst.coords.min(axis=0).tolist() == [0.0, 0.0]
    # 100 m apart in both directions
    nearest = np.sort(inst.cost_matrix() * inst.speed, axis=1)[:, 1]
    assert np.allclose(nearest, 100.0)
    assert all(20 * 60 <= b <= 30 * 60 for b in inst.budgets)
    assert generators.grid(20, 30, 2000, 3000, n_uavs=5, rng=3).digest == inst.digest
    assert generators.grid(20, 30, 2000, 3000, n_uavs=5, rng=4).digest != inst.digest


def test_random_generator_is_seeded_and_inside_the_field():
    inst = generators.random(600, 2000, 3000, n_uavs=4, rng=7)
    assert inst.n == 600 and inst.source == 0
    assert inst.coords[0].tolist() == [0.0, 0.0]
    assert (inst.coords >= 0).all() and (inst.coords[:, 0] <= 2000).all()
    assert (inst.coords[:, 1] <= 3000).all()
    assert generators.random(600, 2000, 3000, n_uavs=4, rng=7).digest == inst.digest


def test_generators_reject_bad_parameters():
    with pytest.raises(InvalidInstanceError):
        generators.draw_budgets(2, 30, 20)
    with pytest.raises(InvalidInstanceError):
        generators.grid(0, 5)


def test_top_reader_maps_start_and_end(tmp_path):
    path = tmp_path / "p9.2.a.txt"
    path.write_text("n 4\nm 2\ntmax 7.5\n0 0 0\n3 4 10\n6 8 5\n1 1 0\n")
    inst = read_top(path)
    assert inst.n == 4 and inst.n_uavs == 2
    assert inst.source == 3 and inst.starts == (0, 0)
    assert inst.budgets == (7.5, 7.5) and inst.speed == 1.0
    assert inst.scores.tolist() == [0, 10, 5, 0]
    assert inst.travel_time(0, 1) == 5.0
    assert Instance.load(path).digest == inst.digest


@pytest.mark.parametrize(
    "text", ["n 4\nm 2\n0 0 0\n", "n 3\nm 1\ntmax 2\n0 0 0\n1 1 1\n", "n 1\nm 1\ntmax 2\n0 x 0\n"]
)
def test_top_reader_rejects_malformed_files(tmp_path, text):
    path = tmp_path / "bad.txt"
    path.write_text(text)
    with pytest.raises(InvalidInstanceError):
        read_top(path)


def test_top_reader_on_the_shared_benchmark(top_dir):
    inst = read_top(top_dir / "p1.2.b.txt")
    first_line = (top_dir / "p1.2.b.txt").read_text().split()
    assert inst.n == int(first_line[1])
    assert inst.scores[0] == 0 and inst.scores[-1] == 0
    assert inst.source == inst.n - 1
