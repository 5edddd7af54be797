"""Plans that score above the published Chao reference, verified independently.

The plans are committed without their instance (the benchmark data stays in
../shared); each is checked against the instance read from the shared file.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from reference import independent_violations
from swarmsearch import Instance, InvalidPlanError, Plan

PLANS = sorted(
    (Path(__file__).parents[1] / "benchmarks/results/top-above-reference").glob("*.json")
)


def references(top_dir: Path) -> dict[str, float]:
    rows = (line.split() for line in (top_dir / "reference-scores.txt").read_text().splitlines())
    return {row[0]: float(row[1]) for row in rows if len(row) == 2}


@pytest.mark.parametrize("path", PLANS, ids=[p.stem for p in PLANS])
def test_plan_above_reference_is_feasible(top_dir, path):
    name = path.stem.rsplit("-", 1)[0] + ".txt"
    inst = Instance.load(top_dir / name)
    plan = Plan.load(path, inst)  # the digest check ties the plan to the shared file
    assert plan.is_feasible(), plan.violations()
    assert independent_violations(inst, plan.tours) == []
    assert plan.score > references(top_dir)[name]


def test_a_plan_without_its_instance_must_match_the_digest():
    assert PLANS, "no committed plans above the reference"
    other = Instance.load(Path(__file__).parent / "data" / "tiny.2.a.txt")  # not its instance
    with pytest.raises(InvalidPlanError, match="another instance"):
        Plan.load(PLANS[0], other)
