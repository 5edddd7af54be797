"""The search's moves against plain-Python references on the instance's own costs.

The kernels price insertions, relocations, replacements and 2-opt moves inline, from the
cost matrices and the state's running sums (issue 14: a call per priced place cost more
than the arithmetic). Here every candidate those moves may look at is enumerated again
in Python, priced by recomputing whole tours from ``Instance.cost_matrix``, and checked
against the kernels: the cheapest insertion is the kernel's, and where a move pass says
nothing applies (a local optimum) no improving move of its neighbourhood exists. The
fields have clusters (so the neighbour lists end with bridges, the source among them),
wind and waypoint time (asymmetric legs), mixed speeds (several cost classes) and UAVs
starting away from the source.
"""

from __future__ import annotations

import numpy as np
import pytest

from swarmsearch import Instance
from swarmsearch.planners import _swarm_kernels as kern
from swarmsearch.planners import swarm as sw


def field(seed: int) -> Instance:
    """Clustered nodes, 2-3 UAVs; by seed: wind and waypoint time, mixed speeds, starts."""
    rng = np.random.default_rng(seed)
    centres = rng.uniform(0, 2000, size=(5, 2))
    xy = np.vstack(
        [[-150.0, -150.0], centres[rng.integers(0, 5, 179)] + rng.normal(0, 60, (179, 2))]
    )
    n_uavs = 2 + seed % 2
    extra: dict = {}
    if seed % 3 == 1:
        extra = {"wind": [3.0, -2.0], "waypoint_time": 2.0}
    elif seed % 3 == 2:
        extra = {"speeds": [10.0, 14.0, 8.0][:n_uavs], "wind": [0.0, 4.0]}
    if seed % 4 == 3:
        extra["starts"] = [0, 5] + [0] * (n_uavs - 2)
    scores = rng.integers(1, 6, size=len(xy)).astype(float)
    budgets = [350.0 + 60.0 * k for k in range(n_uavs)]
    return Instance(xy, source=0, speed=10.0, budgets=budgets, scores=scores, **extra)


def setting(seed: int) -> tuple[Instance, sw._Context, sw.State]:
    """A field, its search context (bridges in the lists) and a greedy state."""
    inst = field(seed)
    ctx = sw._context(inst, sw._node_weights(inst, every_node=False), np.array(inst.budgets))
    st = sw._state(ctx, sw._empty_tours(inst))
    kern.insert_all(st, ctx.pb, 0.0, ctx.params[3])
    return inst, ctx, st


def flown(inst: Instance, k: int, tour: list[int]) -> float:
    """Tour ``tour``'s time for UAV ``k``, summed from the instance's own matrix."""
    cost = inst.cost_matrix(k)
    return float(cost[tour[:-1], tour[1:]].sum())


def places_next_to(ctx: sw._Context, tours: list[list[int]], u: int) -> list[tuple[int, int]]:
    """The places the insertion may look at for ``u``, in its order: the empty tours, then
    before and after each neighbour on a tour, a tour's last place for the source and its
    first place for its start node."""
    inst = ctx.instance
    where = {v: (k, p) for k, tour in enumerate(tours) for p, v in enumerate(tour[1:-1], 1)}
    out = [(k, 1) for k, tour in enumerate(tours) if len(tour) == 2]
    for w in ctx.pb[2][u]:
        w = int(w)
        if w in where:
            k, p = where[w]
            out += [(k, p), (k, p + 1)]
            continue
        for k, tour in enumerate(tours):
            if len(tour) > 2 and w == inst.source:
                out.append((k, len(tour) - 1))
            if len(tour) > 2 and w == inst.starts[k]:
                out.append((k, 1))
    return out


@pytest.mark.parametrize("seed", range(8))
@pytest.mark.parametrize("lat", [0.0, 0.02])
def test_the_cheapest_insertion_is_the_plain_one(seed: int, lat: float) -> None:
    """For every unvisited node of a ruined greedy plan: the kernel's insertion is the first
    of the cheapest feasible places (added time, or added score-weighted arrival times),
    each place priced by flying the whole new tour in the instance's costs."""
    inst, ctx, st = setting(seed)
    rng = np.random.default_rng(seed)
    for v in rng.permutation(np.flatnonzero(st[4] >= 0))[:25]:
        kern._remove_span(st, ctx.pb, st[4][v], st[5][v], st[5][v])
    tours = sw._tours(st)
    scores = ctx.pb[3]
    checked = 0
    for node in np.flatnonzero((st[4] == -1) & (scores > 0)):
        u = int(node)
        best = (np.inf, -1, -1)
        for k, p in places_next_to(ctx, tours, u):
            old, new = tours[k], tours[k][:p] + [u] + tours[k][p:]
            added = flown(inst, k, new) - flown(inst, k, old)
            if flown(inst, k, new) > inst.budgets[k] + 1e-9:
                continue
            if lat > 0:
                cost = inst.cost_matrix(k)
                arrive = np.concatenate([[0.0], np.cumsum(cost[new[:-1], new[1:]])])
                before = np.concatenate([[0.0], np.cumsum(cost[old[:-1], old[1:]])])
                key = lat * (
                    float(np.dot(scores[new[1:-1]], arrive[1:-1]))
                    - float(np.dot(scores[old[1:-1]], before[1:-1]))
                )
            else:
                key = added
            if key < best[0] - 1e-7:
                best = (key, k, p)
        d, k, p = kern.best_insertion(st, ctx.pb, u, lat)
        if best[1] < 0:
            assert k < 0
            continue
        checked += 1
        assert (k, p) == best[1:] and d == pytest.approx(best[0], abs=1e-6)
    assert checked > 5


def local_optimum(seed: int) -> tuple[Instance, sw._Context, sw.State]:
    """A greedy plan shuffled inside its tours (cut back to the budgets), the local search
    to its end, then relocation, replacement and 2-opt with every node examined (the local
    search examines only the nodes near its last changes) until none applies."""
    inst, ctx, st = setting(seed)
    rng = np.random.default_rng(seed + 100)
    tours = sw._tours(st)
    for tour in tours:
        inner = tour[1:-1]
        for _ in range(len(inner) // 4):  # a few random swaps inside the tour
            i, j = rng.integers(0, len(inner), 2)
            inner[i], inner[j] = inner[j], inner[i]
        tour[1:-1] = inner
    st = sw._state(ctx, tours)
    kern.repair(st, ctx.pb)
    kern.mark_all(ctx.pb)
    assert kern.local_search(st, ctx.pb, ctx.buf, ctx.params[3], 200) == 0
    for _ in range(200):
        ctx.pb[6][:] = 1  # every node examined
        moves = kern.relocate(st, ctx.pb, ctx.buf) + kern.replace_pass(st, ctx.pb)
        for k in range(inst.n_uavs):
            ctx.pb[6][:] = 1
            moves += kern.two_opt(st, ctx.pb, k)
        if moves == 0:
            return inst, ctx, st
    raise AssertionError("the moves did not settle")


def feasible(inst: Instance, tours: list[list[int]]) -> bool:
    return all(flown(inst, k, t) <= inst.budgets[k] + 1e-9 for k, t in enumerate(tours))


def total(inst: Instance, tours: list[list[int]]) -> float:
    return sum(flown(inst, k, t) for k, t in enumerate(tours))


@pytest.mark.parametrize("seed", range(8))
def test_no_relocation_improves_a_local_optimum(seed: int) -> None:
    """Where the local search ends, no segment of 1-3 nodes moved (forwards or backwards)
    before or after a neighbour, or to a tour's end next to the source or its start, makes
    the tours shorter within their budgets (the neighbours of segments of 2-3 nodes: the
    first SEGMENT_NEIGHBOURS and the bridges)."""
    inst, ctx, st = local_optimum(seed)
    tours = sw._tours(st)
    base = total(inst, tours)
    assert feasible(inst, tours)
    nb = ctx.pb[2]
    tried = 0
    for a, tour in enumerate(tours):
        for i in range(1, len(tour) - 1):
            v = tour[i]
            for m in (1, 2, 3):
                if i + m - 1 > len(tour) - 2:
                    break
                seg = tour[i : i + m]
                rest = tour[:i] + tour[i + m :]
                for c, w in enumerate(nb[v]):
                    w = int(w)
                    if m > 1 and kern.SEGMENT_NEIGHBOURS <= c < kern.LIST_NEIGHBOURS:
                        continue
                    for b, other in enumerate(tours):
                        target = rest if a == b else other
                        spots = []
                        if w in target[1:-1]:
                            j = target.index(w)
                            spots = [j, j + 1]
                        else:
                            if w == inst.source:
                                spots.append(len(target) - 1)
                            if w == inst.starts[b]:
                                spots.append(1)
                        for j in spots:
                            for piece in (seg, seg[::-1]):
                                new = target[:j] + piece + target[j:]
                                trial = [list(t) for t in tours]
                                trial[b] = new
                                if a != b:
                                    trial[a] = rest
                                tried += 1
                                if feasible(inst, trial):
                                    assert total(inst, trial) >= base - 1e-6, (v, m, w, b, j)
    assert tried > 100


@pytest.mark.parametrize("seed", range(8))
def test_no_replacement_or_reversal_improves_a_local_optimum(seed: int) -> None:
    """Where the local search ends: no unvisited node takes the place of a visit next to
    one of its neighbours and scores more, or as much in less time, within the budget; and
    no 2-opt reversal that joins a node to one of its neighbours shortens a tour."""
    inst, ctx, st = local_optimum(seed)
    tours = sw._tours(st)
    scores, nb = ctx.pb[3], ctx.pb[2]
    visited = {v: (k, p) for k, tour in enumerate(tours) for p, v in enumerate(tour[1:-1], 1)}
    for u in np.flatnonzero((st[4] == -1) & (scores > 0)):
        for w in nb[u]:
            if int(w) not in visited:
                continue
            k, p0 = visited[int(w)]
            for p in (p0 - 1, p0, p0 + 1):
                if not 1 <= p <= len(tours[k]) - 2 or scores[u] < scores[tours[k][p]]:
                    continue
                new = tours[k][:p] + [int(u)] + tours[k][p + 1 :]
                if flown(inst, k, new) > inst.budgets[k] + 1e-9:
                    continue
                assert scores[u] == scores[tours[k][p]]
                assert flown(inst, k, new) >= flown(inst, k, tours[k]) - 1e-6
    for k, tour in enumerate(tours):
        here = {v: p for p, v in enumerate(tour[:-1])}  # the start at 0, as the kernel
        for i in range(len(tour) - 2):
            for c in nb[tour[i]]:
                j = here.get(int(c))
                if j is None or j == i:
                    continue
                lo, hi = (i + 1, j) if j > i + 1 else (j + 1, i)
                if hi <= lo or hi > len(tour) - 2:
                    continue
                new = tour[:lo] + tour[lo : hi + 1][::-1] + tour[hi + 1 :]
                assert flown(inst, k, new) >= flown(inst, k, tour) - 1e-6, (k, i, j)


def shuffled(seed: int) -> tuple[Instance, sw._Context, sw.State]:
    """A greedy plan with its tours' nodes shuffled a little, cut back to the budgets."""
    inst, ctx, st = setting(seed)
    rng = np.random.default_rng(seed + 200)
    tours = sw._tours(st)
    for tour in tours:
        inner = tour[1:-1]
        for _ in range(len(inner) // 3):
            i, j = rng.integers(0, len(inner), 2)
            inner[i], inner[j] = inner[j], inner[i]
        tour[1:-1] = inner
    st = sw._state(ctx, tours)
    kern.repair(st, ctx.pb)
    return inst, ctx, st


def reference_relocate(inst: Instance, ctx: sw._Context, tours: list[list[int]]) -> int:
    """One relocation pass over every node in index order, in plain Python: each visited
    node takes, for its segment of 1, 2 or 3 nodes (the first length with a move), the
    move that shortens the tours most (forwards unless backwards is shorter; the first of
    equals in the kernel's order of neighbours and places), priced by flying the tours
    again; ``tours`` is changed in place, the moves are counted."""
    nb = ctx.pb[2]
    count = 0
    for v in range(inst.n):
        for m in (1, 2, 3):
            at = [(k, t.index(v)) for k, t in enumerate(tours) if v in t[1:-1]]
            if not at:
                break
            a, i = at[0]
            if i + m - 1 > len(tours[a]) - 2:
                break
            seg = tours[a][i : i + m]
            rest = tours[a][:i] + tours[a][i + m :]
            before = flown(inst, a, tours[a])
            best: tuple[float, list[list[int]] | None] = (-1e-9, None)
            for c, w in enumerate(nb[v]):
                w = int(w)
                if m > 1 and kern.SEGMENT_NEIGHBOURS <= c < kern.LIST_NEIGHBOURS:
                    continue
                if c > 0 and w == nb[v][c - 1]:
                    continue  # a repeated bridge
                for b, other in enumerate(tours):
                    spots = []
                    if w in other[1:-1]:
                        spots = [other.index(w), other.index(w) + 1]
                    elif w in (inst.source, inst.starts[b]):
                        if w == inst.source:
                            spots.append(len(other) - 1)
                        if w == inst.starts[b]:
                            spots.append(1)
                    else:
                        continue
                    for j in spots:
                        if j < 1 or j > len(other) - 1 or (a == b and i <= j <= i + m):
                            continue
                        if a == b:
                            at_j = j if j < i else j - m
                            pieces = [rest[:at_j] + p + rest[at_j:] for p in (seg, seg[::-1])]
                            deltas = [flown(inst, a, t) - before for t in pieces]
                        else:
                            pieces = [other[:j] + p + other[j:] for p in (seg, seg[::-1])]
                            deltas = [
                                flown(inst, b, t) - flown(inst, b, other)
                                + flown(inst, a, rest) - before
                                for t in pieces
                            ]  # fmt: skip
                        back = deltas[1] < deltas[0] - 1e-12
                        delta, new = deltas[back], pieces[back]
                        if delta >= best[0] - 1e-12:
                            continue
                        if flown(inst, b, new) > inst.budgets[b] + 1e-9:
                            continue
                        trial = [list(t) for t in tours]
                        trial[b] = new
                        if a != b:
                            trial[a] = rest
                        best = (delta, trial)
            if best[1] is not None:
                tours[:] = best[1]
                count += 1
                break
    return count


@pytest.mark.parametrize("seed", range(8))
def test_a_relocation_pass_is_the_plain_one(seed: int) -> None:
    """From shuffled tours, one pass of relocate with every node examined moves exactly
    the segments, to exactly the places, of the plain-Python pass."""
    inst, ctx, st = shuffled(seed)
    tours = sw._tours(st)
    ctx.pb[6][:] = 1
    got = kern.relocate(st, ctx.pb, ctx.buf)
    want = reference_relocate(inst, ctx, tours)
    assert got == want > 0
    assert sw._tours(st) == tours


def reference_replace(inst: Instance, ctx: sw._Context, tours: list[list[int]]) -> int:
    """One replacement sweep in plain Python: each unvisited node in index order takes the
    first visit next to one of its neighbours (before, at, after it) that it outscores, or
    matches in less time, within the budget; a node freed after its turn is swept too."""
    scores = ctx.pb[3]
    count = 0
    for u in range(inst.n):
        if any(u in t for t in tours) or scores[u] <= 0:
            continue
        found = first_replacement(inst, ctx, tours, u)
        if found is not None:
            k, new = found
            tours[k] = new
            count += 1
    return count


def first_replacement(
    inst: Instance, ctx: sw._Context, tours: list[list[int]], u: int
) -> tuple[int, list[int]] | None:
    """The first replacement :func:`reference_replace` finds for ``u``: (tour, new tour)."""
    scores, nb = ctx.pb[3], ctx.pb[2]
    for w0 in nb[u]:
        at = [(k, t.index(int(w0))) for k, t in enumerate(tours) if int(w0) in t[1:-1]]
        if not at:
            continue
        k, p0 = at[0]
        for p in (p0 - 1, p0, p0 + 1):
            if not 1 <= p <= len(tours[k]) - 2 or scores[u] < scores[tours[k][p]]:
                continue
            new = tours[k][:p] + [u] + tours[k][p + 1 :]
            if flown(inst, k, new) > inst.budgets[k] + 1e-9:
                continue
            if (
                scores[u] > scores[tours[k][p]]
                or flown(inst, k, new) < flown(inst, k, tours[k]) - 1e-9
            ):
                return k, new
    return None


def reference_two_opt(inst: Instance, ctx: sw._Context, k: int, tour: list[int]) -> int:
    """One 2-opt pass over tour ``k`` in plain Python: each arc (a, b) in order takes the
    first reversal that joins ``a`` to a neighbour ``c`` (the start node, a visit or the
    source) and shortens the tour; ``tour`` is changed in place."""
    nb = ctx.pb[2]
    count = 0
    i = 0
    while i < len(tour) - 2:
        for c in nb[tour[i]]:
            c = int(c)
            if c in tour[1:-1]:
                j = tour.index(c, 1)
            elif c == inst.starts[k]:
                j = 0
            elif c == inst.source:
                j = len(tour) - 1
            else:
                continue
            if i + 1 < j <= len(tour) - 2:
                lo, hi = i + 1, j
            elif j + 1 < i:
                lo, hi = j + 1, i
            else:
                continue
            new = tour[:lo] + tour[lo : hi + 1][::-1] + tour[hi + 1 :]
            if flown(inst, k, new) < flown(inst, k, tour) - 1e-9:
                tour[:] = new
                count += 1
                break
        i += 1
    return count


def replace_then_two_opt(seed: int) -> tuple[int, int]:
    """From shuffled tours with some nodes taken out: one replacement sweep, then one
    2-opt pass per tour with every node examined, checked against the plain-Python passes
    (the same tours); returns the replacements and reversals made."""
    inst, ctx, st = shuffled(seed)
    rng = np.random.default_rng(seed + 300)
    for v in rng.permutation(np.flatnonzero(st[4] >= 0))[:20]:
        kern._remove_span(st, ctx.pb, st[4][v], st[5][v], st[5][v])
    tours = sw._tours(st)
    replaced = kern.replace_pass(st, ctx.pb)
    assert replaced == reference_replace(inst, ctx, tours)
    assert sw._tours(st) == tours
    reversed_ = 0
    for k in range(inst.n_uavs):
        ctx.pb[6][:] = 1
        got = kern.two_opt(st, ctx.pb, k)
        assert got == reference_two_opt(inst, ctx, k, tours[k])
        reversed_ += got
    assert sw._tours(st) == tours
    return replaced, reversed_


@pytest.mark.parametrize("seed", range(8))
def test_a_replacement_sweep_and_a_2opt_pass_are_the_plain_ones(seed: int) -> None:
    """The passes of :func:`replace_then_two_opt` are the plain ones on every seed."""
    replace_then_two_opt(seed)


def test_the_plain_passes_are_compared_where_moves_apply() -> None:
    """The fields leave replacements and reversals to make (the comparison is not empty)."""
    made = [replace_then_two_opt(seed) for seed in range(8)]
    assert sum(r for r, _ in made) > 5 and sum(t for _, t in made) > 5
