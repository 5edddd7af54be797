"""Hypothesis strategies for small instances (ties on purpose: integer coordinates)."""

from __future__ import annotations

from hypothesis import strategies as st

from swarmsearch import Instance


@st.composite
def instances(draw, max_nodes: int = 12, max_uavs: int = 3, with_starts: bool = True) -> Instance:
    n = draw(st.integers(2, max_nodes))
    integer = draw(st.booleans())
    coord = st.integers(0, 6).map(float) if integer else st.floats(0, 100, allow_nan=False)
    nodes = [[draw(coord), draw(coord)] for _ in range(n)]
    k = draw(st.integers(1, max_uavs))
    source = draw(st.integers(0, n - 1))
    speed = draw(st.sampled_from([1.0, 2.5, 10.0]))
    scale = 200.0 / speed if not integer else 24.0 / speed
    starts = None
    if with_starts and draw(st.booleans()):
        starts = [draw(st.integers(0, n - 1)) for _ in range(k)]
    inst = Instance(nodes, source=source, speed=speed, budgets=[0.0] * k, starts=starts)
    budgets = []
    for start in inst.starts:
        home = inst.travel_time(start, source)
        budgets.append(home + draw(st.floats(0, 1)) * scale)
    return inst.replace(budgets=budgets)
