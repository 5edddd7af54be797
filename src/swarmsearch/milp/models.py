r"""The paper's exact models P1, P2 and P3 as mixed-integer programs, solved with HiGHS.

Notation: nodes :math:`N = \{0, \dots, n-1\}` with source :math:`s`, UAVs
:math:`k = 1..K` with budget :math:`B(k)` and start node :math:`p_k` (the source
unless the UAV is already in flight), arc flight times :math:`c_{ij}` from
:meth:`~swarmsearch.instance.Instance.cost_matrix`, and

* :math:`x^k_{ij} \in \mathbb{Z}_{\ge 0}`: how many times UAV :math:`k` flies arc
  :math:`(i, j)`, :math:`i \ne j`;
* :math:`b^k_i = [i = p_k] - [i = s]`: the net outflow the walk of UAV :math:`k`
  needs at node :math:`i` (all zero when :math:`p_k = s`: a closed walk).

**P1** (minimum total flight time, full cover, MTZ)::

    (1)  min  sum_k sum_ij c_ij x^k_ij
    (2)  sum_ij c_ij x^k_ij <= B(k)                          for every UAV k
    (3)  sum_k sum_j x^k_ij >= 1                             for every node i != s
    (4)  sum_j x^k_ij - sum_j x^k_ji = b^k_i                 for every k and i
    (5)  u^k_i - u^k_j + (n-1) x^k_ij <= n-2                 for every k, i != j, i, j != s
         1 <= u^k_i <= n-1

(5) is Miller-Tucker-Zemlin on the arcs not touching :math:`s`: along any such arc the
potential rises by at least 1, so no cycle avoids :math:`s`, and an arc not touching
:math:`s` is flown at most once (``x = 2`` would need a rise of ``n``). A walk can still
pass a node twice on two different loops through :math:`s`. We also add
``(5b) x^k_ij + x^k_ji <= 1`` for i, j != s, which (5) implies for integer x (a
two-node loop avoiding s breaks (5)) but which tightens the LP relaxation.

**P2** (P1 with (5) replaced by the alternative subtour elimination constraints).
Visit indicators :math:`y^k_v \in \{0, 1\}` for :math:`v \ne s` say whether UAV
:math:`k` leaves :math:`v`::

    (1)-(4) as in P1, and also  sum_k y^k_v >= 1 for v != s   (cover (3) through y)
    (6)  sum_j x^k_sj >= y^k_v                              for every k with p_k = s, v != s
    (7)  y^k_v <= sum_j x^k_vj                               for every k, v != s
    (8)  sum_j x^k_vj <= M^k_v y^k_v                         for every k, v != s
    (9)  sum_{i in Q, j not in Q} x^k_ij >= y^k_v            for every k, Q ⊆ N \ {s}, v in Q

(9) is the ASEC: whenever UAV :math:`k` visits a node of :math:`Q` its flow must
leave :math:`Q`. Every walk from :math:`p_k` to :math:`s` satisfies it (after its
last visit to :math:`Q` it still has to reach :math:`s \notin Q`); conversely a
flow satisfying (4) and (9) is connected to :math:`s` (a support component avoiding
:math:`s` is balanced by (4) and has no arc leaving it, which (9) forbids), so it is
one walk, decoded by an Euler circuit. Unlike (5), (9) allows cycles that hang off
:math:`s` through another cycle (the paper's Fig. 2), so a node may be revisited. We
chose the indicator form of (9) -- rather than
:math:`x(\delta^+(Q)) \ge x^k_{ab} / M` -- because with (8) and the cover through
:math:`y` it is as strong as the usual cut constraints of prize-collecting tours in
the LP relaxation. (6) is (9) for :math:`Q = N \setminus \{s\}`, written at the
source: a UAV that flies at all leaves :math:`s`. The paper's literal form,
:math:`\sum_j x^k_{sj} \ge 1` (every UAV flies), is available as the option
``every_uav_flies``; by default it is off, because it would make P2's optimum
differ from P1's whenever P1 leaves a UAV at home. (9) has exponentially many rows:
they are added lazily (see :func:`solve`).

**P3** (maximum score within the budgets): binary :math:`z_i` ("node :math:`i` is
visited"), (2), (4) and (6)-(9) as in P2, no cover, and::

    (10) max  score_s + sum_{i != s} score_i z_i
    (11) z_i <= sum_k y^k_i        (with (7): z_i <= sum_k sum_j x^k_ij)      for i != s
    (12) y^k_i <= z_i              (with (8): sum_j x^k_ij <= M^k_i z_i)       for k, i != s

The source is always visited, so its score is a constant; with the default scores of
1 the objective is the number of distinct nodes visited, i.e. ``Plan.score``.

**Variable bounds.** All three models bound :math:`x` by what (2) and the triangle
inequality imply: flying arc :math:`(i, j)` :math:`m` times costs at least
:math:`c_{p_k i} + (2m - 1) c_{ij} + c_{js}` (between two passes the walk has to come
back from :math:`j` to :math:`i`), so :math:`x^k_{ij} \le \lfloor (B(k) - c_{p_k i} -
c_{js} + c_{ij}) / (2 c_{ij}) \rfloor`, and arcs and visits UAV :math:`k` cannot afford
are fixed to 0. Zero-length arcs (coincident nodes) are capped at ``n``, which keeps
an optimum (on a metric graph every walk can be shortcut to one flying each arc at
most once). :math:`M^k_v = \sum_j \bar x^k_{vj}`, the sum of those bounds.

**Start nodes.** A UAV in flight at :math:`p_k \ne s` has :math:`b^k_{p_k} = 1`,
:math:`b^k_s = -1` in (4), :math:`y^k_{p_k}` fixed to 1, and no row (6) (leaving
:math:`p_k` is implied by (4)). The cuts (9) stay valid and sufficient: they only
use :math:`Q \not\ni s`, and the component holding :math:`p_k` must contain
:math:`s` because it is not balanced.
"""

from __future__ import annotations

import dataclasses
import itertools
import logging
import math
import os
import sys
import time
from collections.abc import Iterable, Sequence
from typing import Any

import highspy
import networkx as nx
import numpy as np

from swarmsearch.errors import InfeasibleError, SwarmSearchError, UnsupportedError
from swarmsearch.instance import BUDGET_RTOL, Instance

logger = logging.getLogger("swarmsearch")

#: The model names accepted by :func:`solve`.
MODELS = ("p1", "p2", "p3")

#: Default relative MIP gap at which HiGHS declares optimality (HiGHS' own is 1e-4).
DEFAULT_REL_GAP = 1e-6

_INF = highspy.kHighsInf
_EPS = 1e-6
_MAX_LP_ROUNDS = 60
_STALL_ROUNDS = 8
_LP_SHARE = 0.3
_banner_silenced = False

_Row = tuple[float, float, list[int], list[float]]  # lower, upper, columns, coefficients
_Key = tuple[int, frozenset[int], int]  # a row (9): UAV k, set Q, node v in Q
_Flows = dict[tuple[int, int], int]  # arc -> how many times a UAV flies it


@dataclasses.dataclass(frozen=True)
class MilpResult:
    """The outcome of one exact solve.

    Attributes
    ----------
    model
        ``p1``, ``p2`` or ``p3``.
    status
        ``optimal``, ``time limit`` (a solution, not proven optimal), ``feasible``
        (a solution, HiGHS stopped for another reason), ``infeasible`` or
        ``no solution`` (stopped before any solution was found).
    objective
        Total flight time in seconds (P1, P2) or score (P3) of the decoded tours.
    bound
        HiGHS' best bound on the objective (valid for the full model).
    gap
        ``|objective - bound| / |objective|``.
    runtime
        Wall-clock seconds.
    tours
        One walk per UAV from its start node to the source (``None`` without a solution).
    iterations
        Number of MIP solves (P2 and P3 re-solve after adding violated cuts).
    cuts
        Number of ASEC rows (9) added lazily.
    message
        Why there is no solution, when there is none.
    """

    model: str
    status: str
    objective: float | None
    bound: float | None
    gap: float | None
    runtime: float
    tours: list[list[int]] | None
    iterations: int = 0
    cuts: int = 0
    message: str = ""

    def info(self) -> dict[str, Any]:
        """The JSON-ready summary stored in a plan's ``info``."""
        return {
            "model": self.model,
            "status": self.status,
            "objective": _finite(self.objective),
            "bound": _finite(self.bound),
            "gap": _finite(self.gap),
            "solve_time": self.runtime,
            "iterations": self.iterations,
            "cuts": self.cuts,
        }


def _finite(value: float | None) -> float | None:
    """``value``, or ``None`` when unknown or infinite (plans are saved as strict JSON)."""
    return value if value is not None and math.isfinite(value) else None


# -- HiGHS plumbing ------------------------------------------------------------------------------
def _new_highs() -> highspy.Highs:
    """A quiet HiGHS instance (its one-off banner goes to C stdout, so it is muted once)."""
    global _banner_silenced
    if _banner_silenced:
        h = highspy.Highs()
    else:
        sys.stdout.flush()
        saved = os.dup(1)
        try:
            with open(os.devnull, "w") as null:
                os.dup2(null.fileno(), 1)
                h = highspy.Highs()
        finally:
            os.dup2(saved, 1)
            os.close(saved)
        _banner_silenced = True
    h.setOptionValue("output_flag", False)
    h.setOptionValue("log_to_console", False)
    h.setOptionValue("threads", 1)
    h.setOptionValue("parallel", "off")
    h.setOptionValue("mip_feasibility_tolerance", 1e-9)
    h.setOptionValue("primal_feasibility_tolerance", 1e-9)
    return h


class _Builder:
    """Columns and rows collected in Python, then handed to HiGHS in one go."""

    def __init__(self) -> None:
        self.lb: list[float] = []
        self.ub: list[float] = []
        self.cost: list[float] = []
        self.integer: list[bool] = []
        self.rows: list[_Row] = []

    def cols(
        self, count: int, lb: float, ub: Any, cost: Any = 0.0, integer: bool = True
    ) -> np.ndarray:
        start = len(self.lb)
        self.lb.extend([lb] * count)
        self.ub.extend(np.broadcast_to(np.asarray(ub, dtype=float), (count,)).tolist())
        self.cost.extend(np.broadcast_to(np.asarray(cost, dtype=float), (count,)).tolist())
        self.integer.extend([integer] * count)
        return np.arange(start, start + count)

    def row(self, lo: float, hi: float, idx: Iterable[int], val: Iterable[float]) -> None:
        self.rows.append((lo, hi, [int(i) for i in idx], [float(v) for v in val]))

    def highs(self, maximise: bool, offset: float = 0.0) -> highspy.Highs:
        h = _new_highs()
        n = len(self.lb)
        h.addVars(n, np.array(self.lb), np.array(self.ub))
        h.changeColsCost(n, np.arange(n, dtype=np.int32), np.array(self.cost))
        _add_rows(h, self.rows)
        _set_integrality(h, np.flatnonzero(self.integer), integer=True)
        if offset:
            h.changeObjectiveOffset(offset)
        if maximise:
            h.changeObjectiveSense(highspy.ObjSense.kMaximize)
        return h


def _add_rows(h: highspy.Highs, rows: Sequence[_Row]) -> None:
    if not rows:
        return
    starts = np.cumsum([0] + [len(r[2]) for r in rows[:-1]]).astype(np.int32)
    idx = np.array([i for r in rows for i in r[2]], dtype=np.int32)
    val = np.array([v for r in rows for v in r[3]], dtype=np.float64)
    lo = np.array([r[0] for r in rows], dtype=np.float64)
    hi = np.array([r[1] for r in rows], dtype=np.float64)
    h.addRows(len(rows), lo, hi, len(idx), starts, idx, val)


def _set_integrality(h: highspy.Highs, cols: np.ndarray, integer: bool) -> None:
    kind = highspy.HighsVarType.kInteger if integer else highspy.HighsVarType.kContinuous
    values = np.full(len(cols), int(kind), dtype=np.uint8)
    h.changeColsIntegrality(len(cols), cols.astype(np.int32), values)


# -- the model -----------------------------------------------------------------------------------
def allowance(budget: float) -> float:
    """The flight time a budget allows, with the tolerance :class:`~swarmsearch.plan.Plan`
    checks use (:meth:`~swarmsearch.instance.Instance.within_budget`)."""
    return budget + BUDGET_RTOL * max(budget, 1.0)


def arc_bounds(instance: Instance) -> np.ndarray:
    """Upper bounds ``ub[k, i, j]`` on :math:`x^k_{ij}` implied by (2) and the triangle
    inequality (see the module docstring); 0 on the diagonal and on unaffordable arcs."""
    n, s = instance.n, instance.source
    ub = np.zeros((instance.n_uavs, n, n), dtype=np.int64)
    for k, (p, budget) in enumerate(zip(instance.starts, instance.budgets)):
        c = instance.cost_matrix(k)
        slack = allowance(budget)
        ends = c[p][:, None] + c[:, s][None, :]  # c(p, i) + c(j, s)
        # Flying (i, j) m times means flying back from j to i m - 1 times, each at
        # least c(j, i) (the costs obey the triangle inequality, in wind too).
        with np.errstate(divide="ignore", invalid="ignore"):
            times = np.floor((slack - ends + c.T) / (c + c.T) + 1e-7)
        times = np.where(c > 0, np.minimum(times, n), n)
        times = np.where(ends + c <= slack, times, 0)
        np.fill_diagonal(times, 0)
        ub[k] = times.astype(np.int64)
    return ub


@dataclasses.dataclass
class _Model:
    """Column indices of one built model (``-1`` where a variable does not exist)."""

    kind: str
    instance: Instance
    ub: np.ndarray  # (K, n, n) arc bounds
    x: np.ndarray  # (K, n, n) column of x^k_ij
    y: np.ndarray  # (K, n) column of y^k_v
    z: np.ndarray  # (n,) column of z_v
    integer: np.ndarray  # every integer column
    builder: _Builder

    def arcs(self, k: int) -> list[tuple[int, int]]:
        """Arcs UAV ``k`` may fly (positive bound)."""
        return [(int(i), int(j)) for i, j in zip(*np.nonzero(self.ub[k]))]


def _reach(instance: Instance) -> np.ndarray:
    """``reach[k, v]``: UAV ``k`` can afford to visit ``v`` (start -> v -> source)."""
    out = np.zeros((instance.n_uavs, instance.n), dtype=bool)
    for k, (p, budget) in enumerate(zip(instance.starts, instance.budgets)):
        c = instance.cost_matrix(k)
        out[k] = c[p] + c[:, instance.source] <= allowance(budget)
    return out


def build(
    instance: Instance, kind: str, *, every_uav_flies: bool = False, strengthen: bool = True
) -> _Model:
    """Build P1, P2 or P3 (without any lazy row (9)) for ``instance``.

    With ``strengthen``, P1 also gets the visit indicators (7)-(8) so that rows (9)
    can be added to it as cutting planes (see :func:`solve`).
    """
    if kind not in MODELS:
        raise UnsupportedError(f"unknown model {kind!r} (choose from: {', '.join(MODELS)})")
    n, n_uavs = instance.n, instance.n_uavs
    ub = arc_bounds(instance)
    b = _Builder()
    x = np.full((n_uavs, n, n), -1, dtype=np.int64)
    for k in range(n_uavs):
        c = instance.cost_matrix(k)
        for i, j in zip(*np.nonzero(ub[k])):
            cost = c[i, j] if kind != "p3" else 0.0
            x[k, i, j] = b.cols(1, 0.0, ub[k, i, j], cost)[0]
    y = np.full((n_uavs, n), -1, dtype=np.int64)
    z = np.full(n, -1, dtype=np.int64)
    model = _Model(kind, instance, ub, x, y, z, np.array([], dtype=np.int64), b)
    _budget_rows(model)  # (2)
    _flow_rows(model)  # (4)
    if kind == "p1":
        if strengthen:
            _visit_rows(model, every_uav_flies=False)  # (7)-(8), valid for P1 too
        _cover_rows(model)  # (3)
        _mtz_rows(model)  # (5)
    else:
        _visit_rows(model, every_uav_flies)  # (6)-(8)
        if kind == "p2":
            _cover_rows(model)  # (3), and through y
        else:
            _score_rows(model)  # (10)-(12)
    model.integer = np.array([i for i, integer in enumerate(b.integer) if integer], dtype=np.int64)
    return model


def _out_cols(model: _Model, k: int, v: int) -> list[int]:
    return [int(col) for col in model.x[k, v] if col >= 0]


def _in_cols(model: _Model, k: int, v: int) -> list[int]:
    return [int(col) for col in model.x[k, :, v] if col >= 0]


def _budget_rows(model: _Model) -> None:
    for k, budget in enumerate(model.instance.budgets):
        c = model.instance.cost_matrix(k)
        arcs = model.arcs(k)
        model.builder.row(
            -_INF, budget, [model.x[k, i, j] for i, j in arcs], [c[i, j] for i, j in arcs]
        )


def _flow_rows(model: _Model) -> None:
    inst = model.instance
    for k, p in enumerate(inst.starts):
        for i in range(inst.n):
            net = float((i == p) - (i == inst.source)) if p != inst.source else 0.0
            out, into = _out_cols(model, k, i), _in_cols(model, k, i)
            if not out and not into:
                if net != 0.0:
                    raise InfeasibleError(
                        f"UAV {k + 1} cannot fly from its start {p} to the source"
                    )
                continue
            model.builder.row(net, net, out + into, [1.0] * len(out) + [-1.0] * len(into))


def _cover_rows(model: _Model) -> None:
    inst = model.instance
    for v in range(inst.n):
        if v == inst.source:
            continue
        cols = [col for k in range(inst.n_uavs) for col in _out_cols(model, k, v)]
        if not cols:
            raise InfeasibleError(
                f"no UAV can reach node {v} and fly home within its budget, so not every "
                "node can be covered"
            )
        model.builder.row(1.0, _INF, cols, [1.0] * len(cols))  # (3)
        ys = [int(col) for col in model.y[:, v] if col >= 0]
        if ys:
            model.builder.row(1.0, _INF, ys, [1.0] * len(ys))  # (3) through y


def _mtz_rows(model: _Model) -> None:
    inst = model.instance
    n, s = inst.n, inst.source
    b = model.builder
    for k in range(inst.n_uavs):
        u = b.cols(n, 1.0, float(n - 1), integer=False)
        for i, j in model.arcs(k):
            if s in (i, j):
                continue
            back = int(model.x[k, j, i])
            if back >= 0:  # (5) lifted by Desrochers & Laporte (1991) with the reverse arc
                cols = [u[i], u[j], model.x[k, i, j], back]
                b.row(-_INF, float(n - 2), cols, [1.0, -1.0, float(n - 1), float(n - 3)])
            else:
                cols = [u[i], u[j], model.x[k, i, j]]
                b.row(-_INF, float(n - 2), cols, [1.0, -1.0, float(n - 1)])
            if i < j and back >= 0:  # (5b), implied by (5) for integer x
                b.row(-_INF, 1.0, [model.x[k, i, j], back], [1.0, 1.0])


def _visit_rows(model: _Model, every_uav_flies: bool) -> None:
    inst = model.instance
    s = inst.source
    b = model.builder
    reach = _reach(inst)
    for k, p in enumerate(inst.starts):
        for v in range(inst.n):
            out = _out_cols(model, k, v)
            if v == s or not out or not reach[k, v]:
                continue
            col = int(b.cols(1, 1.0 if v == p else 0.0, 1.0)[0])
            model.y[k, v] = col
            bound = float(sum(model.ub[k, v]))
            b.row(-_INF, 0.0, [col, *out], [1.0] + [-1.0] * len(out))  # (7)
            b.row(-_INF, 0.0, [*out, col], [1.0] * len(out) + [-bound])  # (8)
        if p != s:
            continue
        leave = _out_cols(model, k, s)
        for col in model.y[k][model.y[k] >= 0]:
            b.row(0.0, _INF, [*leave, int(col)], [1.0] * len(leave) + [-1.0])  # (6)
        if every_uav_flies:
            if not leave:
                raise InfeasibleError(f"UAV {k + 1} cannot afford to visit any node")
            b.row(1.0, _INF, leave, [1.0] * len(leave))  # the paper's literal (6)


def _score_rows(model: _Model) -> None:
    inst = model.instance
    b = model.builder
    for v in range(inst.n):
        ys = [int(col) for col in model.y[:, v] if col >= 0]
        if v == inst.source or not ys:
            continue
        col = int(b.cols(1, 0.0, 1.0, cost=inst.scores[v])[0])
        model.z[v] = col
        b.row(-_INF, 0.0, [col, *ys], [1.0] + [-1.0] * len(ys))  # (11)
        for y in ys:
            b.row(-_INF, 0.0, [y, col], [1.0, -1.0])  # (12)


# -- cuts (9) ------------------------------------------------------------------------------------
def _cut_row(model: _Model, k: int, q: frozenset[int], v: int) -> _Row:
    """Row (9) for UAV ``k``, set ``q`` and node ``v`` in ``q``."""
    cols = [
        int(model.x[k, i, j]) for i in q for j in np.flatnonzero(model.x[k, i] >= 0) if j not in q
    ]
    return (0.0, _INF, [*cols, int(model.y[k, v])], [1.0] * len(cols) + [-1.0])


def _flows(model: _Model, values: np.ndarray, k: int) -> dict[tuple[int, int], float]:
    return {
        (i, j): float(values[model.x[k, i, j]])
        for i, j in model.arcs(k)
        if values[model.x[k, i, j]] > _EPS
    }


def _fractional_cuts(model: _Model, values: np.ndarray, seen: set[_Key]) -> list[_Key]:
    """Rows (9) violated by an LP solution: a minimum cut from each visited node to ``s``."""
    s = model.instance.source
    found = []
    for k in range(model.instance.n_uavs):
        graph = nx.DiGraph()
        graph.add_node(s)
        for (i, j), flow in _flows(model, values, k).items():
            graph.add_edge(i, j, capacity=flow)
        for v in np.flatnonzero(model.y[k] >= 0):
            need = float(values[model.y[k, v]])
            if need <= 1e-4 or v not in graph:
                continue
            cut, (side, _) = nx.minimum_cut(graph, int(v), s)
            if cut < need - 1e-4:
                q = frozenset(int(i) for i in side)
                for w in q:
                    if model.y[k, w] >= 0 and (k, q, w) not in seen:
                        if values[model.y[k, w]] > cut + 1e-4:
                            found.append((k, q, w))
                            seen.add((k, q, w))
    return found


def _subtours(model: _Model, counts: list[_Flows]) -> list[frozenset[int]]:
    """Node sets of flow components (of any UAV) that do not contain the source."""
    s = model.instance.source
    out = []
    for flows in counts:
        graph = nx.Graph()
        graph.add_edges_from(flows)
        for comp in nx.connected_components(graph):
            if s not in comp:
                out.append(frozenset(int(i) for i in comp))
    return out


def _integer_cuts(model: _Model, subtours: list[frozenset[int]], seen: set[_Key]) -> list[_Key]:
    """Rows (9) for each subtour set, for every UAV (the same set is a valid cut for all)."""
    found = []
    for q in subtours:
        for k in range(model.instance.n_uavs):
            for w in q:
                if model.y[k, w] >= 0 and (k, q, w) not in seen:
                    found.append((k, q, w))
                    seen.add((k, q, w))
    return found


# -- decoding ------------------------------------------------------------------------------------
def _counts(model: _Model, values: np.ndarray) -> list[_Flows]:
    out = []
    for k in range(model.instance.n_uavs):
        flows = {arc: round(v) for arc, v in _flows(model, values, k).items()}
        out.append({arc: m for arc, m in flows.items() if m > 0})
    return out


def decode_walk(flows: _Flows, start: int, source: int) -> list[int]:
    """The walk of one UAV from ``start`` to ``source`` using each arc as often as its flow.

    ``flows`` must satisfy flow conservation (out - in = 1 at ``start``, -1 at
    ``source``, 0 elsewhere; all 0 when ``start == source``) and be connected.
    """
    if not flows:
        if start != source:
            raise SwarmSearchError(f"no flow from the start node {start} to the source")
        return [source, source]
    graph = nx.MultiDiGraph()
    for (i, j), m in flows.items():
        graph.add_edges_from([(i, j)] * m)
    if start == source:
        edges = list(nx.eulerian_circuit(graph, source=source))
    else:
        edges = list(nx.eulerian_path(graph, source=start))
    walk = [start] + [j for _, j in edges]
    if walk[-1] != source:
        raise SwarmSearchError(f"the flow of a UAV starting at {start} does not end at the source")
    return walk


def _drop_subtours(model: _Model, counts: list[_Flows]) -> list[_Flows]:
    """Keep only each UAV's flow component through the source (a P3 repair)."""
    s = model.instance.source
    kept = []
    for flows in counts:
        graph = nx.Graph()
        graph.add_node(s)
        graph.add_edges_from(flows)
        comp = nx.node_connected_component(graph, s)
        kept.append({arc: m for arc, m in flows.items() if arc[0] in comp})
    return kept


def _score(model: _Model, counts: list[_Flows]) -> float:
    """P3's objective for some flows: the score of the source, the starts and every node left."""
    inst = model.instance
    seen = {inst.source, *inst.starts, *(i for flows in counts for i, _ in flows)}
    return float(inst.scores[sorted(seen)].sum())


def _objective(model: _Model, tours: list[list[int]]) -> float:
    inst = model.instance
    if model.kind == "p3":
        visited = np.unique(np.concatenate([np.asarray(t) for t in tours]))
        return float(inst.scores[visited].sum())
    return float(sum(_walk_cost(inst, k, t) for k, t in enumerate(tours)))


def _walk_cost(inst: Instance, k: int, tour: list[int]) -> float:
    """The model's cost of a walk: its arc costs (legs plus waypoint overheads)."""
    c = inst.cost_matrix(k)
    return float(sum(c[i, j] for i, j in itertools.pairwise(tour)))


# -- solving -------------------------------------------------------------------------------------
def _status_name(status: highspy.HighsModelStatus) -> str:
    if status == highspy.HighsModelStatus.kOptimal:
        return "optimal"
    if status == highspy.HighsModelStatus.kTimeLimit:
        return "time limit"
    if status in (
        highspy.HighsModelStatus.kInfeasible,
        highspy.HighsModelStatus.kUnboundedOrInfeasible,
    ):
        return "infeasible"
    return "feasible"


def _gap(objective: float, bound: float) -> float:
    if objective == bound:
        return 0.0
    return abs(objective - bound) / abs(objective) if objective != 0 else math.inf


class _Clock:
    def __init__(self, time_limit: float | None) -> None:
        self.began = time.perf_counter()
        self.deadline = math.inf if time_limit is None else self.began + time_limit

    def left(self) -> float:
        return self.deadline - time.perf_counter()

    def elapsed(self) -> float:
        return time.perf_counter() - self.began


def _run(h: highspy.Highs, clock: _Clock) -> highspy.HighsModelStatus:
    """Run HiGHS for the time left (at least a moment, so its answer is never stale)."""
    left = clock.left()
    h.setOptionValue("time_limit", float(max(left, 0.01)) if math.isfinite(left) else _INF)
    h.run()
    return h.getModelStatus()


def _solution(h: highspy.Highs, clock: _Clock) -> tuple[np.ndarray, Any]:
    """The column values and info of the last run, checked against the objective HiGHS reports.

    Guards against a stale solution vector (seen with HiGHS 1.16 when presolve solves a
    model outright after a user solution was set): on a mismatch the model is solved
    again without presolve.
    """
    for presolve in ("choose", "off"):
        info = h.getInfo()
        values = np.asarray(h.getSolution().col_value)
        if info.primal_solution_status != highspy.kSolutionStatusFeasible:
            break
        lp = h.getLp()
        claimed = float(info.objective_function_value)
        actual = float(np.dot(lp.col_cost_, values)) + float(lp.offset_)
        if abs(actual - claimed) <= 1e-6 * max(1.0, abs(claimed)) or presolve == "off":
            break
        logger.warning("HiGHS returned a solution off its objective; solving again")
        h.setOptionValue("presolve", "off")
        _run(h, clock)
        h.setOptionValue("presolve", "choose")
    return values, info


def _add_cuts(h: highspy.Highs, model: _Model, cuts: list[_Key]) -> None:
    _add_rows(h, [_cut_row(model, k, q, w) for k, q, w in cuts])


def _lp_rounds(
    h: highspy.Highs, model: _Model, clock: _Clock, seen: set[_Key]
) -> tuple[int, float | None]:
    """Strengthen the root: solve the LP relaxation and add violated rows (9) until none.

    Stops early when the LP bound has not moved for :data:`_STALL_ROUNDS` rounds or
    :data:`_LP_SHARE` of the time left is spent. Returns the rows added and the last
    LP bound (valid for the full model).
    """
    _set_integrality(h, model.integer, integer=False)
    stop = time.perf_counter() + _LP_SHARE * clock.left()
    added, bound, history = 0, None, []
    for _ in range(_MAX_LP_ROUNDS):
        if time.perf_counter() >= stop or _run(h, clock) != highspy.HighsModelStatus.kOptimal:
            break
        bound = float(h.getInfo().objective_function_value)
        history.append(bound)
        cuts = _fractional_cuts(model, np.asarray(h.getSolution().col_value), seen)
        logger.debug("%s: LP bound %.6g, %d cuts", model.kind, bound, len(cuts))
        if not cuts:
            break
        _add_cuts(h, model, cuts)
        added += len(cuts)
        if len(history) > _STALL_ROUNDS:
            old = history[-1 - _STALL_ROUNDS]
            if abs(old - bound) <= 1e-9 * max(1.0, abs(bound)):
                break
    _set_integrality(h, model.integer, integer=True)
    return added, bound


def _tighter(kind: str, *bounds: float | None) -> float:
    """The tightest of some valid bounds (lowest for P3's maximum, highest otherwise)."""
    known = [b for b in bounds if b is not None and math.isfinite(b)]
    if not known:
        return math.inf if kind == "p3" else -math.inf
    return min(known) if kind == "p3" else max(known)


def solve(
    instance: Instance,
    kind: str,
    *,
    time_limit: float | None = None,
    mip_rel_gap: float = DEFAULT_REL_GAP,
    every_uav_flies: bool = False,
    strengthen: bool = True,
    seed: int = 0,
) -> MilpResult:
    """Solve P1, P2 or P3 exactly (within ``time_limit`` seconds).

    P1 is one MIP solve. For P2 and P3 the rows (9) are added lazily: first to the LP
    relaxation (a minimum cut from every visited node to the source finds the most
    violated set), then the MIP is solved, every flow component not connected to the
    source becomes a new set ``Q`` (for every UAV), and the MIP is solved again until
    the solution has no such component. The bound of each solve is valid for the
    full model, since the solved model is a relaxation of it.

    Parameters
    ----------
    instance
        The problem (every UAV's start must be able to fly home).
    kind
        ``p1``, ``p2`` or ``p3``.
    time_limit
        Seconds for the whole solve (``None``: no limit).
    mip_rel_gap
        Relative gap at which HiGHS stops as optimal.
    every_uav_flies
        P2/P3: impose the paper's literal (6), every UAV leaves the source.
    strengthen
        P1: add rows (7)-(9) as cutting planes at the root. They are valid for every
        walk from the start to the source, so P1's feasible set (MTZ still in force)
        and optimum do not change, but its LP bound does: MTZ alone left a 12-node,
        2-UAV instance at a 19 % gap after 60 s. ``False`` solves the paper's form.
    seed
        HiGHS' random seed.

    Returns
    -------
    MilpResult
        Status, objective, bound, gap, the decoded tours and cut statistics.
    """
    clock = _Clock(time_limit)
    model = build(instance, kind, every_uav_flies=every_uav_flies, strengthen=strengthen)
    offset = float(instance.scores[instance.source]) if kind == "p3" else 0.0
    if not model.builder.lb:  # no UAV can afford any arc: everyone stays home
        tours = [[instance.source, instance.source] for _ in instance.starts]
        objective = _objective(model, tours)
        return MilpResult(kind, "optimal", objective, objective, 0.0, clock.elapsed(), tours)
    h = model.builder.highs(maximise=kind == "p3", offset=offset)
    h.setOptionValue("mip_rel_gap", float(mip_rel_gap))
    h.setOptionValue("random_seed", int(seed))
    seen: set[_Key] = set()
    with_cuts = kind != "p1" or strengthen
    cuts, lp_bound = _lp_rounds(h, model, clock, seen) if with_cuts else (0, None)
    iterations, best, best_score = 0, None, -math.inf
    if kind == "p3":  # a first incumbent: every UAV flies straight home
        best = [{(p, instance.source): 1} if p != instance.source else {} for p in instance.starts]
        best_score = _score(model, best)
    while True:
        iterations += 1
        status = _status_name(_run(h, clock))
        values, info = _solution(h, clock)
        if status == "infeasible":
            return MilpResult(
                kind, status, None, None, None, clock.elapsed(), None, iterations, cuts
            )
        found = info.primal_solution_status == highspy.kSolutionStatusFeasible
        counts = _counts(model, values) if found else []
        subtours = _subtours(model, counts)
        if found and kind == "p3":  # keep the best connected part seen so far
            repaired = _drop_subtours(model, counts)
            if _score(model, repaired) > best_score:
                best, best_score = repaired, _score(model, repaired)
        new = _integer_cuts(model, subtours, seen) if status == "optimal" else []
        if not new:
            break
        _add_cuts(h, model, new)
        more, again = _lp_rounds(h, model, clock, seen)
        cuts += len(new) + more
        lp_bound = _tighter(kind, lp_bound, again)
        logger.info(
            "%s: solve %d, subtours of %s nodes, %d cuts added",
            kind,
            iterations,
            [len(q) for q in subtours],
            len(new),
        )
    if kind == "p3" and best is not None:
        counts = best
        status = "time limit" if subtours and status == "optimal" else status
    elif not found or subtours:
        stopped = h.modelStatusToString(h.getModelStatus())
        message = (
            f"HiGHS stopped ({stopped}) before finding any solution"
            if not found
            else "the time limit was reached before a solution without subtours was found"
        )
        return MilpResult(
            kind, "no solution", None, None, None, clock.elapsed(), None, iterations, cuts, message
        )
    tours = [decode_walk(f, p, instance.source) for f, p in zip(counts, instance.starts)]
    objective = _objective(model, tours)
    bound = _tighter(kind, float(info.mip_dual_bound), lp_bound)
    return MilpResult(
        kind,
        status,
        objective,
        bound,
        _gap(objective, bound),
        clock.elapsed(),
        tours,
        iterations,
        cuts,
    )
