from __future__ import annotations

import pytest

from swarmsearch import Instance, InvalidPlanError, Plan

INST = Instance.from_dict(
    {
        "nodes": [[0, 0], [30, 40], [60, 80], [0, 50]],
        "source": 0,
        "speed": 10.0,
        "budgets": [21.0, 10.0],
        "scores": [0, 1, 2, 4],
    }
)


def test_figures_are_computed_from_the_instance():
    plan = Plan(INST, [[0, 1, 2, 0], [0, 3, 0]], algorithm="hand")
    assert plan.tour_times.tolist() == [20.0, 10.0]
    assert plan.visited.tolist() == [0, 1, 2, 3]
    assert plan.coverage == 1.0
    assert plan.score == 7.0
    assert plan.total_time == 30.0 and plan.makespan == 20.0
    assert plan.is_feasible() and plan.violations() == []


def test_violations_name_the_uav_and_the_rule():
    plan = Plan(INST, [[1, 2, 0], [0, 3, 2]])
    text = "\n".join(plan.violations())
    assert "UAV 1: starts at node 1" in text
    assert "UAV 2: ends at node 2" in text
    assert "UAV 2: flies" in text and "over its budget" in text
    assert not plan.is_feasible()


def test_over_budget_by_rounding_only_is_feasible():
    inst = INST.replace(budgets=[20.0 * (1 - 1e-12), 10.0])
    assert Plan(inst, [[0, 1, 2, 0], [0, 3, 0]]).is_feasible()
    inst = INST.replace(budgets=[19.99, 10.0])
    assert not Plan(inst, [[0, 1, 2, 0], [0, 3, 0]]).is_feasible()


def test_repeated_nodes_count_once():
    plan = Plan(INST, [[0, 1, 0, 1, 0], [0, 1, 0]])
    assert plan.coverage == 0.5 and plan.score == 1.0


@pytest.mark.parametrize(
    ("tours", "message"),
    [
        ([[0, 1, 0]], "2 UAVs"),
        ([[0, 9, 0], [0, 0]], "unknown node 9"),
        ([[0, "a", 0], [0, 0]], "not a node index"),
        ([[], [0, 0]], "empty tour"),
        ("0,1", "list of tours"),
    ],
)
def test_malformed_plans_are_refused(tours, message):
    with pytest.raises(InvalidPlanError, match=message):
        Plan(INST, tours)


def test_json_round_trip_recomputes_figures(tmp_path):
    plan = Plan(INST, [[0, 1, 2, 0], [0, 3, 0]], algorithm="hand", runtime=0.5)
    path = tmp_path / "plan.json"
    plan.save(path)
    data = path.read_text()
    assert '"coverage": 1.0' in data
    tampered = data.replace('"coverage": 1.0', '"coverage": 0.1')
    path.write_text(tampered)
    back = Plan.load(path)
    assert back.coverage == 1.0 and back.tours == plan.tours and back.algorithm == "hand"
    assert Plan.load(path, INST).tours == plan.tours


def test_plan_for_another_instance_is_refused(tmp_path):
    plan = Plan(INST, [[0, 1, 2, 0], [0, 3, 0]])
    path = tmp_path / "plan.json"
    plan.save(path)
    other = INST.replace(speed=5.0)
    with pytest.raises(InvalidPlanError, match="another instance"):
        Plan.load(path, other)


def test_first_sight_latency_and_last_sight():
    plan = Plan(INST, [[0, 1, 2, 0], [0, 3, 0]])
    assert plan.first_sight.tolist() == [0.0, 5.0, 10.0, 5.0]
    assert plan.last_sight == 10.0 and plan.makespan == 20.0
    assert plan.latency == pytest.approx((1 * 5 + 2 * 10 + 4 * 5) / 7)
    assert Plan(INST, [[0, 0], [0, 0]]).last_sight == 0.0
    assert plan.figures()["latency"] == plan.latency
    assert Plan(INST, [[0, 0], [0, 0]]).figures()["latency"] is None


def test_first_sight_in_the_flight_model():
    """Take-off first, the wind triangle on every leg, the overhead of earlier waypoints."""
    from reference import leg_time

    inst = INST.replace(
        wind=(4.0, -2.0), takeoff_time=[3.0, 1.0], waypoint_time=2.0, speeds=[10.0, 8.0],
        budgets=[100.0, 100.0],
    )  # fmt: skip
    plan = Plan(inst, [[0, 1, 2, 0], [0, 3, 1, 0]])
    one = 3.0 + leg_time(inst, 0, 0, 1)
    two = one + 2.0 + leg_time(inst, 0, 1, 2)
    three = 1.0 + leg_time(inst, 1, 0, 3)
    one = min(one, three + 2.0 + leg_time(inst, 1, 3, 1))
    assert plan.first_sight.tolist() == pytest.approx([0.0, one, two, three], rel=1e-12)
    assert plan.latency == pytest.approx((one + 2 * two + 4 * three) / 7, rel=1e-12)
    assert plan.last_sight == pytest.approx(max(one, two, three), rel=1e-12)
