"""``swarm``: an anytime ruin-and-recreate local search for the multi-UAV coverage problem.

The problem is the Team Orienteering Problem with one budget per UAV and optional start
nodes: K paths, path ``k`` from ``starts[k]`` to the source within ``B(k)`` seconds,
maximising the total score of the distinct nodes visited. Costs are the instance's
flight model (:meth:`~swarmsearch.instance.Instance.cost_matrix`): per-UAV airspeeds (one
matrix per class of UAVs with the same speed) and wind (legs asymmetric), waypoint
overheads in the arc costs; take-off and landing come off the budgets at the front door.

Design
------
1. **Construction.** Three seeds are built and each is improved by the local search
   below: the paper's GB and DP tours, and a greedy insertion from empty tours
   (repeatedly insert the unvisited node with the best score per added second) up to
   ``INSERTION_SEED_NODES`` nodes; above that, with one UAV, *tour-then-drop* instead: a
   greedy-edge tour through every reachable node that counts, shortened by the
   local search without a budget, then cut down to the budget by removing the node or
   the run of one cluster's nodes of least score per second saved (the saving counted
   up to the excess, :func:`~swarmsearch.planners._swarm_kernels.drop_to_budget`). On
   fields of clusters the full tour orders them well and the cut keeps that order: on
   TSPLIB's fl1400 (gen2 scores, budget half the optimal tour) the search from GB/DP
   stayed at ~40,300 whatever the seed or the time (out to the far clusters and back),
   from this seed it reaches ~55,500 @20 s (a loop through every corner pad;
   ``benchmarks/results/tsplib-op.md``). With several UAVs, all from the source, on a
   field of clusters (6. below) of up to ``ROUTE_FIRST_NODES`` nodes, *route-first*
   instead: the same giant tour split into at most one contiguous run per UAV (runs in
   tour order, each flown from the source and back within its budget, the stretches
   between them unvisited), the runs of most score by an exact dynamic programme over
   (UAV, position) (:func:`~swarmsearch.planners._swarm_kernels.split_runs`, a
   Prins-style split with the budgets; ~20 ms at 600 nodes). The best seed starts the
   search (tour-then-drop only if ``TOUR_DROP_MARGIN`` ahead, route-first only if
   ``ROUTE_FIRST_MARGIN`` ahead), so ``swarm`` is never worse than the best of GB and DP.
   On clustered 600-node fields with 3 UAVs the search from GB/DP falls, seed after
   seed, into the poorer of two arrangements of the clusters, and from this seed not:
   @300 iterations, 3 seeds each, 425.7 / 459.0 / 459.7 -> 525.0 / 525.3 / 524.7 nodes
   and 426.0 / 426.7 -> 480.7 / 481.3 (two fields, seed groups 0-2, 3-5, 6-8). Where it
   was only a few per cent ahead of GB/DP it went either way (5.5 % ahead on
   ``bench_hard``'s gauss-3: +2.3 nodes on seeds 0-2, -14.7 on seeds 3-5; 8 % ahead on
   corridor-S-4, not a field of clusters: -32 on seeds 0-2), hence the margin (8 %) and
   the clusters: ``bench_hard``'s 12 fields keep the seed they had. @1 s, old and new
   interleaved, 4 seeds, load 4.9-5.1: 427.0 -> 524.2 and 425.5 -> 482.0 on the two
   fields; on three clustered fields where it is computed but not taken (~20 ms of the
   call) 437.5 / 510.8 / 538.0 -> 431.5 / 506.2 / 531.5 (within the 1 s noise). On the
   held-out fields (``benchmarks/bench_heldout.py``, run once, not tuned on) it is taken
   on 2 of 8, @300 iterations, seeds 0-5: ring-3 387.3 -> 387.7 (376-395 -> 384-391),
   zipf-4 455.3 -> 452.7.
2. **Local search** (:func:`~swarmsearch.planners._swarm_kernels.local_search`), repeated
   until no move applies: greedy insertion of unvisited nodes; *replace* (an unvisited
   node takes a visited one's place when it scores more, or as much for less time);
   intra-tour 2-opt; or-opt of segments of 1-3 nodes within and between tours (segments
   of 2-3 nodes next to their 12 nearest neighbours only: 25 % more iterations);
   inter-tour swap; and 2-opt* (two tours exchange their tails, which is always valid
   since all tours end at the source). The shortening moves minimise total flight time,
   which frees budget for the next insertions. In the search's iterations (3. below) a
   local optimum of these moves is followed by the *2-for-1 exchange*
   (:func:`~swarmsearch.planners._swarm_kernels.exchange_pass`): a tour drops one of its
   6 nodes of least score per second saved and takes two of the 8 unvisited nodes of
   most score per second of detour into it, when they gain score and fit only together (every
   budget full: neither fits alone, and neither replaces the dropped node at its place);
   if it applies, the moves run again. 10 extra 600-node fields x 2 seeds @300
   iterations: 8,598 -> 8,637 nodes, at 9 % more CPU. (An *ejection* too, a tour taking
   an unvisited node by passing one of its own to a tour with time to spare, gave 8,623
   at 7 % more CPU, and less @1 s: not kept.) Every move is priced in the costs of the
   UAV that flies the result, with reversed segments flown backwards (prefix sums of the
   forward and of the backward arc costs keep that O(1) in wind).
3. **Iterated local search.** Each iteration ruins the current solution and recreates
   it, then runs the local search. Ruin (1 to ``min(max(40, longest tour / 10),
   max(8, n/4))`` nodes, at most 40 % of the visited ones, at least 8: a long tour is
   ruined in proportion to its length; 40 rather than 30: 10 extra 600-node fields x 6
   seeds @1 s, interleaved, load 2.6-4.9: 25,795 -> 25,949 nodes, 15 was worse, 55 level
   with 40): strings of consecutive nodes near a random node
   (SISR-style), random nodes, the worst nodes (least score per second saved, noisy), or
   a whole tour. Recreate: on weighted instances often first one random unvisited node
   at its cheapest position on any tour (which leads tours into regions the greedy
   ratio avoids), then greedy insertion by ``score ** a`` per added second with ``a``
   uniform in [1, 2] and multiplicative noise (each unvisited node's best insertion is
   cached and re-priced only when an insertion can change it: the same greedy, 2-3
   times the iterations per second on 600 nodes, where recreate was ~90 % of an
   iteration; the local search after it skips its first insertion pass). Half of the
   iterations *overfill*: recreate and the local search run with every budget raised by
   a random share of up to ``OVERFILL`` (10 %, at most ``OVERFILL_FLIGHTS``
   nearest-neighbour flights), then each tour left over its budget drops its nodes of
   least score per second saved until it fits (:func:`~swarmsearch.planners.
   _swarm_kernels.repair`) and the local search runs again. Tight budgets are where
   this counts: a node that fits only once its tour is re-ordered, or that is worth
   more than the poorer node it pushes out, is otherwise never inserted, since every
   move of the search is feasible (PyVRP's penalised search crosses the budget the same
   way). Hard 600-node fields (``benchmarks/bench_hard.py``, 12 instances x 3 seeds
   @1 s, same run): 4,956 nodes before, 5,002 with the cache, 5,061 with the overfill
   too; TOP p4.3/p4.4 @3 s: mean gap 0.965 -> 0.838 %. On clustered fields (6. below) an
   iteration is sometimes a *cluster move* instead: drop a whole visited cluster from
   one tour (a random one of its clusters or its poorest, of up to half the longest
   tour; where tours share clusters the others keep theirs), open another by
   inserting one of its nodes at its cheapest detour from any tour position (picked by
   its cluster's unvisited score per second of detour), then recreate as above.
   A candidate that beats the best solution (more score, or as much in less time)
   becomes the best and the current solution, whatever its extra flight time. Any other
   replaces the current solution under a simulated-annealing test on
   ``weight * score - time`` (a node of mean score is worth two nearest-neighbour
   flights); after ``RESTART`` iterations without a new best the search restarts from
   the best. The best solution, ranked by score then time, is what is returned.
4. **Anytime schedule.** The temperature depends on the iteration count only: it falls
   linearly from ``TEMPERATURE`` (higher for unequal scores) to 0 over ``CYCLE``
   iterations, then reheats. Nothing in the search depends on the time limit, so the
   best-so-far after ``i`` iterations is the same whatever limit was given; the limit
   only says when to stop. ``info["trace"]`` lists ``[seconds, score, latency]`` at every
   new best (seconds since the call began; latency as below, in the planner's view), and
   the ``progress`` option, a callable, is called with the same three numbers.
5. **Neighbour lists.** Every move joins a node to one of its ``k`` nearest neighbours (k
   = 20; 30 up to 200 nodes; by the round-trip cost ``c(i, j) + c(j, i)`` of the first UAV
   class), and every move is evaluated in O(1) from prefix times, so a pass costs O(n k). Up
   to ``GRANULAR_NODES`` (1,000) nodes so does an iteration: recreate, the replace move and
   the 2-for-1 exchange look at every unvisited node. Above, they look only at the unvisited
   nodes next to the tours changed since they last ran, and at the nodes freed since
   (granular candidate sets, from reverse neighbour lists:
   :func:`~swarmsearch.planners._swarm_kernels.candidates`; from a local optimum no other
   unvisited node can fit), so an iteration costs about O(ruin x k) plus a few O(n) scans of
   flags: CPU per iteration on 10,000 Gaussian nodes 246 -> 22 ms, on 2,000 uniform ones
   11.6 -> 5.6 ms (``benchmarks/results/scale.md``). (``k = 30`` before: 20 gives 25-35 %
   more iterations at about the same quality per iteration; 10 extra 600-node fields x 3 seeds @1 s,
   interleaved, load 3.7-4.3: 12,831 -> 12,884 nodes; with the 2-for-1 exchange too, x 6
   seeds: 25,628 -> 25,738; 15 was no better than 20 and worse on some fields.) The kernels
   (:mod:`swarmsearch.planners._swarm_kernels`) are numba-compiled with ``cache=True``: the
   first call in a fresh environment compiles them (tens of seconds, once); ``swarmsearch
   warmup`` does it ahead of use. A call that has to compile logs a warning and reports
   ``info["compile_time"]``; that time counts against its ``time_limit`` like any other
   set-up. The warm-up compiles every type a call passes (read-only matrices too); a
   kernel that still gains a specialization inside a later call is named in a warning
   and in ``info["late_kernels"]``.
6. **Clusters.** The nodes' clusters are the components of the neighbour graph (10
   nearest) cut at arcs longer than 2.5 times the shorter local spacing of their two
   ends (the cost to the 3rd nearest neighbour). Where some cluster is larger than the
   neighbour lists, they confine the moves to it: a cluster with no visited node could
   never be entered, and the clusters of a long tour never reordered (issue 19). There
   every node also neighbours its nearest node in each of its 6 nearest other clusters
   (so the arcs between clusters join neighbours too), and the cluster move is on (15 %
   of the iterations with unequal scores, 5 % with equal ones). With more than one UAV
   the restart after ``RESTART`` iterations without a new best is then a kick (a single
   tour rebuilt from nothing would be a restart from scratch, and a long iteration that
   the clock's estimate does not expect): one tour of the best is
   emptied whatever its length and rebuilt around the others (two UAVs crowding the
   same clusters was a trap: 2,000 Gaussian nodes @20 s, seeds 1 and 3: 36,689 and
   35,804 without, 42,180 and 44,328 with). Elsewhere (a uniform field is one cluster)
   none of this applies and the search is the one it was, but for the kick with equal
   scores (:data:`KICK_EVEN`; on every field, after 150 iterations without a new best:
   a field with holes and 3 UAVs had the same trap) and their short lists above 1,000
   nodes (:func:`_large_even`).
7. **Parallel chains.** The numba kernels release the GIL; with ``workers`` > 1 (default:
   the CPUs this process may use, at most ``DEFAULT_WORKERS``; 1 with ``iterations``)
   every iterated local search (3. above; the latency, makespan and total-time phases
   too) runs as that many chains in threads (:func:`_improve_chains`), each with its own
   state and writable arrays (the matrices and lists are shared) and its own seeds, drawn
   from ``rng`` in chain order.
   Every ``SYNC`` iterations of each chain (with a time limit alone: rounds of about as
   many at the slowest chain's recent pace, so a chain slowed by the machine's load does
   not hold the others back) the chains meet at a barrier: the best of them becomes the
   best of all, and every chain whose best is worse continues from it (``ADOPT``; the
   chain that found it goes on from where it is). Measured on the hard 600-node fields at
   fixed iterations (12 fields, seed 0, load 4.8; ``benchmarks/bench_workers.py``): one
   chain of 200 iterations 5,284 nodes, of 400 5,321; two chains of 200 5,311 (two of 100:
   5,227; two of 200 that only swap their bests and meet again at their ``RESTART``:
   5,264), so two cores buy most of the gain of twice the iterations. The trace and
   ``progress`` are told at the barriers,
   in the calling thread. ``iterations`` counts per chain (``info["iterations"]`` is the
   total); ``workers=1`` is one chain in the calling thread, no thread started.

Objectives: ``latency`` (default) maximises score, then minimises the score-weighted mean
arrival time (with scores as the probability that the person is there, the expected time
to find them): a coverage search until every node a UAV can reach is visited, then the
work is spread (a short makespan bisection at that score) and a latency search keeps the
score with every tour capped near the spread plan's longest (recreate inserts by added
score-weighted arrival time, candidates rank by latency), so no UAV idles while another
flies a long tour. The planner's latency starts at take-off (the front door takes take-off
times off the budgets; with equal take-off times that is a constant shift). Where the
budgets are too tight to visit every reachable node (``info["latency_phase"]`` false), the
coverage search stops at ``COVERAGE_SHARE`` (80 %) of the limit and a latency search at
its score runs for the rest with the budgets as they are (a plan that scores more is still
taken). Last, every tour from the source is flown the way round that sees its score sooner
(``info["reversed"]`` counts them; no search move reverses a whole tour). On 10 tight
fields of 300-600 nodes, 2 seeds, against ``coverage`` in the same run
(``benchmarks/bench_latency_tight.py``, load 3-6): mean latency -2.8 % at 1 s and -4.2 %
at 5 s (per run -16 % to +7 %), the score +0.2 % and -0.6 % (single runs differ by up to
19 nodes of 600 either way, as two coverage runs do). ``coverage`` maximises score, ties
broken by total time. ``total-time`` and ``makespan`` must cover every node: a coverage
search with unit scores runs until it visits every node, then ``total-time`` keeps
searching on total time with full coverage required, and ``makespan`` bisects on a common
cap on the tour times (each probe warm-starts from the best plan cut down to the cap). If
no plan covering everything is found — provably impossible when some node is out of every
UAV's reach — they raise :class:`~swarmsearch.errors.InfeasibleError`, or with
``fallback=True`` return the maximum-coverage plan and say so in ``info``.

Time limit: it bounds the whole call, set-up included (kernel compile or cache load, cost
matrices, neighbour lists, GB/DP, polishing the seeds): wall time at most the limit
plus 5 % or 50 ms (issues 14/19; ``benchmarks/bench_clock.py``). The kernels read the clock
themselves, every few thousand units of work (~1-15 ms apart,
:data:`~swarmsearch.planners._swarm_kernels.CHECK_UNITS`): a local search, an ILS batch,
the greedy-edge tour or the drop to the budget stops at the deadline with a valid state,
and an iteration cut short is dropped. (Before, one uninterruptible call on the long
single tour of tour-then-drop ran 1-2 s past a 0.2-1 s limit.) The set-up checks the clock
between its steps and inside the neighbour lists and bridges (blocks of rows, the pace
measured on the way); the cost matrices' time is estimated from a few rows first, and a
matrix (computed in blocks of rows) still not done at ``MATRIX_SHARE`` of the time left
when it began is given up (the machine slowed down after the estimate). When the matrices
or the lists would not be ready in time (e.g. 5,000 nodes in 1 s, 2,000 in 0.2 s), the
plan is GB's, built with the k-d tree, and ``info["set_up"]`` says why (a warning is
logged). Between batches the iterations are sized to about a fifth of the time left from a
cautious per-iteration estimate. The cover-all objectives split the limit between their
phases (0.4 for the coverage phase; makespan probes share the rest).

Large instances: above :data:`~swarmsearch.planners._swarm_large.LARGE_NODES` (10,000)
nodes, where n x n matrices would not fit (80 GB at 100,000), the plan is made region by
region (:mod:`swarmsearch.planners._swarm_large`): GB on the whole instance with the k-d
tree (the floor); where every UAV starts at the source, the nodes cut into one angular
sector per UAV seen from the source (shares by range), neighbouring sectors grouped into
regions of up to a few thousand nodes (else regions from GB's tours: every other node to
the UAV whose GB tour passes nearest, UAVs with neighbouring tours grouped); the dense
search above on each region, ``workers`` regions at once in threads (one search chain
each), on a share of the time left; GB's plan if the regions' union is below it, so the
plan is never below GB's. From :data:`~swarmsearch.planners._swarm_large.SECTOR_NODES`
(2,000) nodes on, with every UAV at the source and objective ``coverage`` or ``latency``,
the plan is made by sectors too whenever the limit makes regions smaller than the
instance (:func:`~swarmsearch.planners._swarm_large.decomposes`: e.g. 5,000 nodes @10 s,
10,000 @30 s): measured ahead of the dense search by 1-8 %.
``info["decomposed"]`` is the number of regions, ``info["regions_from"]`` how they were
drawn (``"sectors"`` or ``"gb"``), ``info["regions"]`` says per region its UAVs (from 1),
nodes, time slice, iterations and whether it was searched. Objectives
``coverage`` and ``latency`` (each region searched with it); the cover-all ones raise
:class:`~swarmsearch.errors.UnsupportedError` there. The registry takes up to
:data:`~swarmsearch.planners._swarm_large.MAX_NODES` (100,000) nodes. Measured
(``benchmarks/bench_large.py``, 50 UAVs, source at a corner, GB covering 37-70 %, two
regions at once on a 2-core machine shared with one other job, load 2.3-2.9;
``benchmarks/results/large.md``): swarm / GB coverage 1.42 and 2.10 (uniform, clustered)
at 20,000 nodes @30 s; 1.46 / 1.47 (uniform @30 / 60 s) and 1.55 / 1.55 (clustered) at
50,000; 1.36 / 1.37 / 1.38 (uniform @30 / 60 / 120 s) and 1.42 / 1.42 / 1.42 (clustered,
98.6-98.9 % of the nodes) at 100,000, where GB takes 0.3 s. Every plan feasible, every
call within its limit (wall / limit <= 0.988), peak RSS 0.29 GiB. With an airspace
(8 no-fly zones) at 100,000 nodes GB on the k-d tree took 28 of 30 s: the plan is GB's.

Determinism: with ``iterations`` the search runs exactly that many iterations (per search
phase and chain) in fixed batches whose random seeds come from ``rng``, and the chains
meet at fixed iteration counts, so the plan depends only on the seed and ``workers``,
never on the threads' timing; with a time limit alone it depends on the machine's speed.
"""

from __future__ import annotations

import dataclasses
import itertools
import logging
import os
import threading
import time
from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor
from typing import Any

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components

from swarmsearch._matrix_kernel import still_air_rows
from swarmsearch._matrix_kernel import warm as warm_matrix
from swarmsearch.errors import InfeasibleError, UnsupportedError
from swarmsearch.instance import Instance
from swarmsearch.planners import _swarm_kernels as kern
from swarmsearch.planners import _swarm_large as large
from swarmsearch.planners.greedy import dual_path, greedy_best
from swarmsearch.planners.registry import Output, register

logger = logging.getLogger("swarmsearch")

OBJECTIVES = ("latency", "coverage", "total-time", "makespan")

#: Neighbour-list length, and on instances of at most ``INSERTION_SEED_NODES`` nodes (30: 60
#: before made an iteration on TOP's 100-node set 4 three times as slow for about the same
#: plan per iteration: TOP sets 4-6, 18 instances x 2 seeds, 1,500 iterations, total score
#: 36,860 with 60, 36,892 with 30, 36,848 with 20; at 5 s, 1,915 / 4,081 / 6,384 iterations
#: and a mean gap of 0.553 / 0.280 / 0.303 %; issue 14, ``benchmarks/results/top.md``).
NEIGHBOURS, SMALL_NEIGHBOURS = 20, 30
#: Equal scores on more than KICK_NODES nodes (:func:`_large_even`): neighbour lists of
#: LARGE_NEIGHBOURS, and the restart is the kick of clustered fields (issue 14,
#: ``benchmarks/bench_scale.py``: an iteration cost O(n k) there before the granular
#: sets, and the search was short of iterations and stuck in the arrangement of its
#: seed's tours).
#: (Not :data:`~swarmsearch.planners._swarm_large.LARGE_NODES`, where the decomposition
#: begins.)
KICK_NODES, LARGE_NEIGHBOURS = 1000, 20
#: Above this many nodes insertion, replacement and the 2-for-1 exchange examine only the
#: unvisited nodes next to the tours changed since they last ran (granular candidate sets,
#: :func:`~swarmsearch.planners._swarm_kernels.candidates`): an iteration then costs
#: O(ruin x list length) rather than O(unvisited x list length) (:func:`_reverse_lists`).
GRANULAR_NODES = 1000
#: A node in more than HUB_LISTS x k neighbour lists is a hub (at most MAX_HUBS of them):
#: the granular sets take from its reverse list only the nodes that fit next to it.
HUB_LISTS, MAX_HUBS = 8, 256
#: Iterations per numba call when ``iterations`` is given (the determinism unit).
BATCH = 8
#: Largest number of nodes removed by one ruin step, and the longest removed string.
MAX_REMOVE, MAX_STRING = 40, 10
#: Largest share of the visited nodes removed by one ruin step.
RUIN_FRACTION = 0.4
#: Probabilities of random and of worst removal (else string removal) in a ruin step.
P_RANDOM, P_WORST = 0.25, 0.15
#: Probability that a ruin step empties a whole tour instead (equal scores, unequal
#: scores), and the longest tour so emptied (in multiples of the largest ruin size).
P_TOUR, TOUR_RUIN = (0.0, 0.3), 3.0
#: Ruins grow with the tours: up to this share of the longest tour (if above MAX_REMOVE).
RUIN_SCALE = 0.1
#: Probability of the cluster move (drop a whole cluster, open another with a detour) in
#: an iteration, for equal and for unequal scores (only with a cluster larger than the
#: neighbour lists, :func:`_confined`).
P_CLUSTER = (0.05, 0.15)
#: The cluster move drops clusters of up to max(TOUR_RUIN * max_remove, this share of
#: the longest tour) visited nodes.
CLUSTER_RUIN = 0.5
#: Where clusters confine the neighbour lists, each node also neighbours its nearest node
#: in this many nearest other clusters (:func:`_bridges`).
BRIDGES = 6
#: Clusters: arcs to this many nearest neighbours, cut when longer than this many times
#: the local spacing (:func:`_clusters`).
CLUSTER_LINKS, CLUSTER_GAP = 10, 2.5
#: Probability that an iteration recreates with overfilled budgets (then repairs), the
#: largest overfill (a share of the budgets), and at most this many nearest-neighbour
#: flights of the longest budget (a long tour is not overfilled by hundreds of nodes).
P_OVERFILL, OVERFILL, OVERFILL_FLIGHTS = 0.5, 0.1, 20.0
#: Whether the local search of an iteration ends with the 2-for-1 exchange
#: (:func:`~swarmsearch.planners._swarm_kernels.exchange_pass`).
EXCHANGE = True
#: Iterations without a new best after which the search restarts from the best (equal
#: scores, unequal scores).
RESTART = (150, 300)
#: Whether the restart is a kick (one tour of the best emptied and rebuilt around the
#: others) on fields of equal scores that no cluster confines, as on clustered fields and
#: large even ones (:func:`_large_even`). 12 tuning fields of 600 nodes (uniform, Gaussian,
#: corridors, holes, grid; 3-4 UAVs; other seeds than ``benchmarks/bench_hard.py``'s) x 6
#: seeds @1 s, interleaved, load 1.9-2.0: 30,721 nodes without, 30,752 with, 30,809 and
#: 30,785 (two runs) with RESTART 150 (75: 30,753; 150 without the kick: 30,737); the
#: fields with holes and 3 UAVs gained most (2,672 -> 2,739 / 2,726): two tours crowding
#: one region, as on clustered fields.
KICK_EVEN = True
#: Probability that recreate starts by inserting a random unvisited node (equal scores,
#: unequal scores): on weighted instances it leads the tours into new regions.
P_SEED = (0.0, 0.6)
#: Range of the score exponent of the recreate step's insertion ratio (score**a / time).
ALPHA = (1.0, 2.0)
#: Random spread of the insertion ratios during recreate.
NOISE = 0.2
#: Starting temperature of the acceptance test, in nearest-neighbour flights, for equal
#: scores and for unequal scores (weighted instances need more diversification), and in
#: the latency phase (on the mean latency).
TEMPERATURE = (0.5, 4.0)
LATENCY_TEMPERATURE = 0.5
#: Iterations over which the temperature falls from its start to 0 before it reheats.
CYCLE = 2000
#: Largest number of local-search rounds after a ruin step.
MAX_ROUNDS = 50
#: Greedy insertion from empty tours is a seed up to this many nodes (it costs O(n^2 k)).
INSERTION_SEED_NODES = 200
#: The tour-then-drop seed starts the search only if it scores this share more than the
#: best other seed: where it is level with them, the search from GB/DP went further
#: (TSPLIB d1291-gen3 @20 s, seeds 0-2: 38,112 / 37,392 / 37,074 from it, 2 % ahead of
#: GB/DP after polishing; 38,748 / 38,306 / 38,999 from DP). Elsewhere it won by 24-92 %.
TOUR_DROP_MARGIN = 0.05
#: Several UAVs from the source get the route-first seed (:func:`_route_first`) on up to
#: this many nodes (its split costs O(n x longest run) per UAV).
ROUTE_FIRST_NODES = 2000
#: The route-first seed starts the search only if it scores this share more than the best
#: other seed after polishing (where it was a few per cent ahead, the search from it went
#: either way: gauss-3 of ``benchmarks/bench_hard.py`` @300 iterations, 5.5 % ahead,
#: +2.3 nodes on seeds 0-2, -14.7 on seeds 3-5).
ROUTE_FIRST_MARGIN = 0.08
#: Makespan bisection: at most this many probes.
MAKESPAN_PROBES = 8
#: The latency objective's spreading bisection: at most this many probes of at most this
#: many iterations each, and the cap on every tour of its latency search (times the
#: longest tour of the plan it starts from).
LATENCY_PROBES, PROBE_ITERATIONS, LATENCY_SLACK = 4, 25, 1.15
#: The latency objective's coverage search stops at this share of the time limit when it
#: has not visited every reachable node by then: the rest goes to a latency search at
#: its score (:func:`_latency_at_score`; with ``iterations``, each phase runs them all).
COVERAGE_SHARE = 0.8
#: Set-up in blocks of about this many matrix entries between two looks at the clock
#: (:func:`_neighbours`: ~10-30 ms a block).
ROW_BLOCK = 1_000_000
#: The cost matrices' time is estimated from this many entries (scaled up above
#: MATRIX_SCALE nodes, :func:`_matrix_seconds`); the search falls back to GB's plan when
#: the estimate is over SETUP_SHARE of the time left.
SAMPLE_ENTRIES, MATRIX_SCALE, SETUP_SHARE = 50_000, 1500, 0.45
#: A cost matrix still not done at this share of the time left when it began is given up
#: (the estimate fell far short: the machine slowed down), and the plan is GB's.
MATRIX_SHARE = 0.7
#: The time-limit contract's slack: a call ends within the limit plus this share of it
#: or these seconds, whichever is larger (the fallback plan may use half of it).
SLACK_SHARE, SLACK_SECONDS = 0.05, 0.05
#: Longest best-so-far trace kept in ``info`` (older points are thinned out).
TRACE_POINTS = 1000
#: Parallel search chains (the ``workers`` option): at most MAX_WORKERS; by default the
#: CPUs this process may use, at most DEFAULT_WORKERS (:func:`default_workers`).
MAX_WORKERS, DEFAULT_WORKERS = 64, 2
#: The chains exchange their best solutions every SYNC iterations of each chain (with
#: ``iterations``: the determinism unit; with a time limit alone, rounds of about SYNC
#: iterations of the slowest chain's recent pace).
SYNC = 32
#: At a sync, whether a chain whose best is worse than the global best also continues
#: from it (else only its best is replaced: it restarts from it at its next RESTART).
#: Hard 600-node fields (``benchmarks/bench_hard.py``, 12 x seed 0, 2 chains of 200
#: iterations, load 4.8): 5,311 nodes with, 5,264 without; one chain of 200: 5,284, of
#: 400: 5,321. (SYNC 8 / 32 / 128 with it: 5,300 / 5,311 / 5,287.)
ADOPT = True
#: The per-chain arrays of the problem tuple that the kernels write (the budgets, scratch
#: flags and marks, the clock, the granular sets' change flags and slots); the rest is
#: read-only and shared.
_CHAIN_OWNED = (1, 6, 7, 10, 13, 14, 15)

State = tuple[
    np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray,
    np.ndarray, np.ndarray, np.ndarray, np.ndarray,
]  # fmt: skip
Progress = Callable[[float, float, float], Any]


@dataclasses.dataclass
class _Context:
    """The numba problem tuple plus the scales the search needs."""

    instance: Instance
    budgets: np.ndarray
    weights: np.ndarray
    pb: tuple[Any, ...]
    buf: np.ndarray
    nn: float
    weight: float
    params: np.ndarray
    stats: np.ndarray
    cls: np.ndarray

    @property
    def weighted(self) -> bool:
        """Whether the nodes that count have unequal scores."""
        counted = self.weights[self.weights > 0]
        return bool(counted.size and counted.min() < counted.max())

    @property
    def full(self) -> float:
        """Score of visiting every node that counts."""
        return float(self.weights.sum())

    def arc_time(self, k: int, tour: list[int]) -> float:
        """UAV ``k``'s sum of arc costs along ``tour`` (what the kernels call its time)."""
        idx = np.asarray(tour, dtype=np.intp)
        return float(self.pb[0][self.cls[k]][idx[:-1], idx[1:]].sum()) if len(idx) > 1 else 0.0

    def uav_cost(self, k: int) -> np.ndarray:
        """UAV ``k``'s arc-cost matrix."""
        return self.pb[0][self.cls[k]]


@dataclasses.dataclass
class _Run:
    """One call: its clock, its best-so-far trace and the caller's progress callback."""

    began: float
    time_limit: float | None
    progress: Progress | None
    counted: bool = False  # an iteration count rules, not the clock
    workers: int = 1  # search chains run in parallel threads (:func:`_improve`)
    trace: list[list[float]] = dataclasses.field(default_factory=list)

    @property
    def clock(self) -> float | None:
        """The deadline when the clock rules (a time limit and no iteration count)."""
        return self.deadline() if self.time_limit is not None and not self.counted else None

    def deadline(self, share: float = 1.0) -> float:
        """When the share ``share`` of the time limit has passed since the call began."""
        return self.began + share * (self.time_limit if self.time_limit is not None else 0.0)

    def record(self, ctx: _Context, st: State) -> None:
        """Note the best-so-far: ``[seconds, score, latency]``, and tell the caller."""
        score = kern.score_of(st, ctx.pb)
        latency = kern.latency_of(st, ctx.pb, ctx.params[16])
        if self.trace and self.trace[-1][1:] == [score, latency]:
            return
        point = [time.perf_counter() - self.began, score, latency]
        self.trace.append(point)
        if len(self.trace) > TRACE_POINTS:
            del self.trace[1:-1:2]
        if self.progress is not None:
            self.progress(*point)


class _OutOfTime(Exception):
    """A set-up step could not finish before the deadline (the call falls back to GB)."""


def _check(deadline: float | None, began: float = 0.0, done: int = 0, total: int = 0) -> None:
    """:class:`_OutOfTime` past the ``deadline``, or if at the pace since ``began`` the
    ``total`` blocks (``done`` so far) would end after it."""
    if deadline is None:
        return
    now = time.perf_counter()
    if now >= deadline or (done and now + (now - began) * (total - done) / done > deadline):
        raise _OutOfTime


def _neighbours(cost: np.ndarray, k: int, deadline: float | None = None) -> np.ndarray:
    """The ``k`` nearest other nodes of every node, nearest first (ties by index).

    In blocks of rows (each row on its own, so the same lists as at once), the
    ``deadline`` checked after each: :class:`_OutOfTime` when it has passed.
    """
    n = len(cost)
    if k == 0:
        return np.zeros((n, 0), dtype=np.int64)
    out = np.empty((n, k), dtype=np.int64)
    step = max(1, ROW_BLOCK // n)
    began = time.perf_counter()
    blocks = -(-n // step)
    for lo in range(0, n, step):
        _check(deadline, began, lo // step, blocks)
        hi = min(n, lo + step)
        if n > GRANULAR_NODES:
            # one pass over each row in numba (10,000 nodes: ~0.15 s, 0.6-1.8 s in numpy);
            # ties at the k-th place go to the lower index (numpy's partition: either)
            kern.nearest_rows(cost, k, lo, hi, out[lo:hi])
            continue
        masked = cost[lo:hi].copy()
        masked[np.arange(hi - lo), np.arange(lo, hi)] = np.inf
        cand = np.argpartition(masked, k - 1, axis=1)[:, :k]
        rows = np.arange(hi - lo)[:, None]
        order = np.lexsort((cand, masked[rows, cand]), axis=1)
        out[lo:hi] = cand[rows, order]
    return out


def _clusters(near: np.ndarray, nb: np.ndarray) -> np.ndarray:
    """Each node's cluster: the components of the neighbour graph cut at its long arcs.

    Node ``i`` keeps the arcs to its ``CLUSTER_LINKS`` nearest neighbours that are at most
    ``CLUSTER_GAP`` times the shorter of the two ends' local scales (the round-trip cost
    to their 3rd nearest neighbour): a gap much wider than both ends' spacing separates
    two clusters, whatever the density on either side. A uniform field is one cluster.
    """
    n = len(near)
    links = nb[:, : min(CLUSTER_LINKS, nb.shape[1])]
    if links.shape[1] == 0:
        return np.zeros(n, dtype=np.int64)
    rows = np.repeat(np.arange(n), links.shape[1])
    cols = links.ravel()
    local = near[np.arange(n), nb[:, min(2, nb.shape[1] - 1)]]
    keep = near[rows, cols] <= CLUSTER_GAP * np.minimum(local[rows], local[cols])
    graph = csr_matrix((np.ones(int(keep.sum())), (rows[keep], cols[keep])), shape=(n, n))
    _, label = connected_components(graph, directed=False)
    return np.asarray(label, dtype=np.int64)


def _bridges(
    near: np.ndarray, label: np.ndarray, count: int, deadline: float | None = None
) -> np.ndarray:
    """For every node, its nearest node in each of its ``count`` nearest other clusters.

    Appended to the neighbour lists where clusters confine them (:func:`_confined`): the
    arcs between clusters then join neighbours too, so 2-opt, or-opt and 2-opt* can
    reorder the clusters of a long tour, and insertion can reach into the next cluster.
    (Nearest first, repeated where there are fewer other clusters.) Chunks of rows keep
    the memory at O(n) rows of cluster minima; the ``deadline`` is checked after each
    (:class:`_OutOfTime`). One pass over each row in numba
    (:func:`~swarmsearch.planners._swarm_kernels.nearest_in_clusters`; 10,000 nodes:
    ~0.2 s, 2-6 s with a copy of every row in cluster order in numpy; the same lists).
    """
    n = len(near)
    n_lab = int(label.max()) + 1
    take = min(count, n_lab - 1)
    out = np.empty((n, count), dtype=np.int64)
    step = max(1, ROW_BLOCK // n)
    began = time.perf_counter()
    for lo in range(0, n, step):
        _check(deadline, began, lo // step, -(-n // step))
        hi = min(n, lo + step)
        kern.nearest_in_clusters(near, label, n_lab, take, lo, hi, out[lo:hi])
    out[:, take:] = out[:, take - 1 : take]
    return out


def _confined(label: np.ndarray, k: int) -> bool:
    """Whether some cluster is larger than the neighbour lists (and is not the only one).

    Then moves along the neighbour lists may never leave (or enter) it, and the cluster
    move is needed; elsewhere it would only take iterations from the others.
    """
    sizes = np.bincount(label)
    return len(sizes) > 1 and int(sizes.max()) > k


def _cost_stack(instance: Instance, deadline: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The arc-cost matrices of the UAV classes, stacked, and each UAV's class index.

    The matrices give up at the ``deadline`` (:class:`_OutOfTime`): their time is
    estimated beforehand (:func:`_setup`), and this stops one that runs far longer
    (the machine slowed down meanwhile).
    """
    firsts = instance.uav_classes()
    heads = sorted(set(firsts))
    cls = np.array([heads.index(f) for f in firsts], dtype=np.int64)
    give_up = None if deadline is None else lambda: time.perf_counter() >= deadline
    try:
        matrices = [instance.cost_matrix(h, give_up=give_up) for h in heads]
    except TimeoutError as exc:
        raise _OutOfTime(str(exc)) from None
    if len(heads) == 1:
        # a read-only view of the instance's own matrix: no n x n copy
        cost = matrices[0][None]
    else:
        cost = np.stack(matrices)
        cost.flags.writeable = False  # the same numba type as the view (one compile)
    return cost, cls


def _context(
    instance: Instance,
    weights: np.ndarray,
    budgets: np.ndarray,
    base: _Context | None = None,
    deadline: float | None = None,
) -> _Context:
    """The search's view of ``instance`` with these weights and budgets.

    With ``base`` (a context of the same instance), its cost matrices and neighbour
    lists are shared (they do not depend on the budgets or weights' values). The set-up
    checks ``deadline`` (:class:`_OutOfTime`).
    """
    large = _large_even(instance, weights)
    k = _neighbour_count(instance, weights)
    if base is not None:
        cost, cls, nb, label = base.pb[0], base.cls, base.pb[2], base.pb[9]
        confined = _confined(label, k)
    else:
        cost, cls = _cost_stack(instance, _matrix_deadline(deadline))
        _check(deadline)
        # with symmetric legs c + c.T orders every row like c (the waypoint overhead adds the
        # same to every other node but the source), so calm instances keep the one-matrix lists
        near = cost[0] if instance.symmetric else cost[0] + cost[0].T
        nb = _neighbours(near, k, deadline)
        label = _clusters(near, nb)
        confined = _confined(label, k)
        if confined:
            nb = np.hstack([nb, _bridges(near, label, BRIDGES, deadline)])
        _check(deadline)
    starts = np.array(instance.starts, dtype=np.int64)
    flags = np.ones(instance.n, dtype=np.uint8)
    if base is not None:
        rptr, ridx, home, hubs, hub_cols = base.pb[11], base.pb[12], *base.pb[16:19]
    else:
        rptr, ridx = _reverse_lists(nb, instance.n > GRANULAR_NODES)
        # each class's column of arcs into the source, contiguous (the granular sets price
        # every tour's last place with it: kern._end_places), and the hubs' columns
        home = np.array(cost[:, :, instance.source] if len(rptr) else np.zeros((len(cost), 0)))
        hubs, hub_cols = _hubs(cost, rptr, nb.shape[1])
    pb = (
        cost, budgets, nb, weights, starts, np.int64(instance.source), flags, flags.copy(), cls,
        label, kern.new_clock(), rptr, ridx, np.ones((3, instance.n_uavs), dtype=np.uint8),
        np.zeros((3, instance.n), dtype=np.uint8), np.full(instance.n, -1, dtype=np.int64), home,
        hubs, hub_cols,
    )  # fmt: skip
    first = cost[0]
    nearest = first[np.arange(instance.n), nb[:, 0]] if nb.shape[1] else np.zeros(1)
    sample = first[: min(instance.n, 64)]  # a scale for the degenerate case, from a few rows
    positive = sample[sample > 0]
    nn = float(max(np.median(nearest), 1e-3 * (positive.mean() if positive.size else 1.0), 1e-9))
    counted = weights[weights > 0]
    mean_weight = float(counted.mean()) if counted.size else 1.0
    weighted = int(bool(counted.size and counted.min() < counted.max()))
    max_remove = min(MAX_REMOVE, max(8, instance.n // 4))
    params = np.array(
        [max_remove, MAX_STRING, NOISE, 1e-3 * nn, MAX_ROUNDS, RUIN_FRACTION, P_RANDOM, P_WORST,
         RESTART[weighted], ALPHA[0], ALPHA[1], P_TOUR[weighted], TOUR_RUIN * max_remove,
         P_SEED[weighted], CYCLE, 0, instance.waypoint_time, 1.0 / mean_weight, RUIN_SCALE,
         P_CLUSTER[weighted] if confined or large else 0.0, CLUSTER_RUIN, P_OVERFILL,
         min(OVERFILL, OVERFILL_FLIGHTS * nn / max(float(budgets.max()), 1e-9)),
         float(EXCHANGE), float(confined or large or (KICK_EVEN and not weighted))],
        dtype=np.float64,
    )  # fmt: skip
    m = instance.n + 2
    return _Context(
        instance=instance,
        budgets=budgets,
        weights=weights,
        pb=pb,
        buf=np.zeros(m, dtype=np.int64),
        nn=nn,
        weight=2.0 * nn / mean_weight,
        params=params,
        stats=np.zeros(2, dtype=np.int64),
        cls=cls,
    )


def _reverse_lists(nb: np.ndarray, granular: bool) -> tuple[np.ndarray, np.ndarray]:
    """The reverse neighbour lists in CSR form: ``ridx[rptr[v]:rptr[v + 1]]`` are the nodes
    with ``v`` in their list (ascending); empty arrays when not ``granular`` (the kernels
    then examine every unvisited node)."""
    if not granular or nb.shape[1] == 0:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    n, k = nb.shape
    flat = nb.ravel()
    order = np.argsort(flat, kind="stable")
    ridx = (order // k).astype(np.int64)
    rptr = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(np.bincount(flat, minlength=n), out=rptr[1:])
    return rptr, ridx


def _hubs(cost: np.ndarray, rptr: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    """The nodes in more than ``HUB_LISTS`` times ``k`` lists (at most ``MAX_HUBS``, the most
    listed) and their columns: ``hubs[v]`` is ``v``'s index in ``cols[c]`` (-1: none),
    ``cols[c, i, u] = cost[c, u, hub i]``. (On a field whose source sits in a cluster of
    a few nodes, the nearest of them is every other node's bridge.)"""
    n = cost.shape[1]
    hubs = np.full(n, -1, dtype=np.int64)
    if len(rptr) == 0:
        return hubs, np.zeros((len(cost), 0, 0))
    degree = np.diff(rptr)
    many = np.flatnonzero(degree > HUB_LISTS * k)
    many = many[np.argsort(-degree[many], kind="stable")][:MAX_HUBS]
    hubs[many] = np.arange(len(many))
    return hubs, np.ascontiguousarray(cost[:, :, many].transpose(0, 2, 1))


def _large_even(instance: Instance, weights: np.ndarray) -> bool:
    """Whether the nodes that count have equal scores and there are more than KICK_NODES.

    There the neighbour lists are LARGE_NEIGHBOURS long (iterations cost O(n k) then, and the
    search at 2,000 nodes and 30 s was short of them; measured as 20 against the 30 that
    NEIGHBOURS was then, now 20 everywhere) and the restart is the kick
    (one tour emptied and rebuilt, as on clustered fields: the search kept its seed's
    arrangement of the tours). ``benchmarks/bench_scale.py``'s 2,000-node fields (4 UAVs,
    unit scores, ~60 % coverage) at 30 s, same machine and load: holes from 1,255 to
    1,277 nodes on average (9 and 7 runs, seeds 0-5), uniform from 1,218 to 1,235 (7
    runs each, seeds 0-5; it was a clustered field already, the kick was on); PyVRP@30 s
    1,291 and 1,202. With a probability above 0 the cluster move is tried too, but where
    no cluster confines the lists it finds no cluster to drop but a tour of at most
    ``max(TOUR_RUIN * max_remove, CLUSTER_RUIN * longest tour)`` visits (emptied).
    """
    counted = weights[weights > 0]
    return instance.n > KICK_NODES and bool(counted.size) and counted.min() == counted.max()


def _neighbour_count(instance: Instance, weights: np.ndarray) -> int:
    """Length of the neighbour lists of ``instance`` with these weights."""
    if instance.n <= INSERTION_SEED_NODES:
        k = SMALL_NEIGHBOURS
    else:
        k = LARGE_NEIGHBOURS if _large_even(instance, weights) else NEIGHBOURS
    return min(k, instance.n - 1)


def _matrix_seconds(instance: Instance) -> float:
    """Estimated seconds to compute the cost matrices the instance does not have yet.

    Timed on ``SAMPLE_ENTRIES`` entries (a few rows, so a few ms; the faster of two
    samples, a pause of the process in one is not the matrix's pace), scaled to n^2 and
    by ``n / MATRIX_SCALE`` (between 1 and 2): the whole matrix and its temporaries do
    not stay in the caches as the rows do (1.0-1.2 times the estimate up to 1,500 nodes,
    0.9-2.5 on 2,000-5,000).
    """
    missing = [h for h in sorted(set(instance.uav_classes())) if not instance.has_cost_matrix(h)]
    if not missing:
        return 0.0
    n = instance.n
    rows = max(1, min(n, SAMPLE_ENTRIES // n))
    sample = np.inf
    coords = np.ascontiguousarray(instance.coords, dtype=np.float64)
    for _ in range(2):
        began = time.perf_counter()
        if instance.still_air_matrix:  # the kernel the matrix is built with
            still_air_rows(coords, float(instance.speeds[missing[0]]), 0, rows, np.empty((rows, n)))
        else:
            instance.leg_times(coords[:rows, None, :], coords[None, :, :], missing[0])
        sample = min(sample, time.perf_counter() - began)
    return float(sample * n / rows * len(missing) * np.clip(n / MATRIX_SCALE, 1.0, 2.0))


def _matrix_deadline(deadline: float | None) -> float | None:
    """When the cost matrices give up: ``MATRIX_SHARE`` of the time left to the ``deadline``,
    so that GB's plan, the fallback, still has the rest."""
    if deadline is None:
        return None
    now = time.perf_counter()
    return now + MATRIX_SHARE * max(0.0, deadline - now)


def _load_factor() -> float:
    """How many times longer than its CPU time a long computation takes on this machine now.

    The 1-minute load average per core, at least 1 (where it is unknown: 1): the cost
    matrices take ms to sample but up to seconds to build, and on a shared machine the
    process gets about one core in ``load / cores`` meanwhile (5,000 nodes at 3 s, load
    average ~7 on 2 cores: the matrix estimated at ~1 s took ~5 s).
    """
    try:
        load = os.getloadavg()[0]
    except (AttributeError, OSError):
        return 1.0
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    return max(1.0, load / max(1, cores or 1))


def _setup(
    instance: Instance, weights: np.ndarray, budgets: np.ndarray, deadline: float | None
) -> _Context | None:
    """The search's context, or ``None`` if it would not be ready by the ``deadline``.

    ``None`` when the cost matrices are estimated (:func:`_matrix_seconds`, times
    :func:`_load_factor`) to take more than ``SETUP_SHARE`` of the time left, when they
    are still not done at ``MATRIX_SHARE`` of it (:func:`_matrix_deadline`), or when
    the neighbour lists would end after the deadline (they are built in blocks, the
    pace measured on the way).
    """
    if deadline is not None:
        left = deadline - time.perf_counter()
        if _matrix_seconds(instance) * _load_factor() > SETUP_SHARE * left:
            return None
    try:
        return _context(instance, weights, budgets, deadline=deadline)
    except _OutOfTime:
        return None


def _quick_plan(
    instance: Instance, rng: np.random.Generator, objective: str, fallback: bool, run: _Run
) -> Output:
    """GB's plan, for a time limit too short for the search's set-up (:func:`_setup`).

    Built from the cost matrices where they are ready (a few ms: it runs to its end, even
    when a slow matrix has taken the call past its deadline), else with the k-d tree
    (the same plan; 5,000-10,000 nodes and 3 UAVs took it 0.1-0.5 s): then at the
    deadline plus half the contract's slack its tours stop growing and fly home
    (``info["cut_short"]``). A cover-all objective raises :class:`InfeasibleError` if
    it does not cover every node (or, with ``fallback``, returns it and says so).
    """
    dense = all(instance.has_cost_matrix(h) for h in set(instance.uav_classes()))
    limit = run.time_limit
    assert limit is not None  # only a timed call falls back
    grace = 0.5 * max(SLACK_SHARE * limit, SLACK_SECONDS)
    deadline = None if dense else run.deadline() + grace
    gb = greedy_best(instance, rng=rng, time_limit=None, dense=dense, deadline=deadline)
    tours = gb.tours
    why = f"the time limit ({limit:g} s) is too short for the search's set-up on {instance.n} nodes"
    logger.warning("swarm: %s: the plan is GB's", why)
    info: dict[str, Any] = {"objective": objective, "seed": "gb", "iterations": 0, "set_up": why}
    info.update(gb.info or {})
    if objective == "latency":
        info["latency_phase"] = False
    if objective in ("total-time", "makespan"):
        visited = {v for tour in tours for v in tour}
        missing = sum(1 for v in range(instance.n) if v not in visited)
        if missing:
            if not fallback:
                raise InfeasibleError(
                    f"{objective}: no plan covers every node: {why} (GB's plan misses {missing} "
                    f"of {instance.n} nodes; pass fallback=True for maximum coverage)"
                )
            info.update(fallback=True, status=f"{why}; GB's plan (maximum coverage not searched)")
        elif objective == "makespan":
            info["makespan"] = max(
                sum(instance.arc_cost(k, a, b) for a, b in itertools.pairwise(t))
                for k, t in enumerate(tours)
            )
    return Output(tours, info)


def _node_weights(instance: Instance, every_node: bool) -> np.ndarray:
    weights = np.ones(instance.n) if every_node else np.array(instance.scores, dtype=np.float64)
    weights[instance.source] = 0.0
    weights[list(instance.starts)] = 0.0
    return weights


# -- state <-> tours ----------------------------------------------------------------------
def _state(ctx: _Context, tours: list[list[int]]) -> State:
    inst = ctx.instance
    k, m = inst.n_uavs, inst.n + 2
    classes = ctx.pb[0].shape[0]
    st: State = (
        np.zeros((k, m), dtype=np.int64),
        np.zeros(k, dtype=np.int64),
        np.zeros(k, dtype=np.float64),
        np.zeros((k, m), dtype=np.float64),
        np.full(inst.n, -1, dtype=np.int64),
        np.zeros(inst.n, dtype=np.int64),
        np.zeros((k, m), dtype=np.float64),
        np.zeros((k, m), dtype=np.float64),
        np.zeros((classes if classes > 1 else 0, k, m), dtype=np.float64),
    )
    st[4][inst.source] = -2
    st[4][list(inst.starts)] = -2
    for q, tour in enumerate(tours):
        st[0][q, : len(tour)] = tour
        st[1][q] = len(tour)
        kern.refresh(st, ctx.pb, q)
    return st


def _empty_tours(instance: Instance) -> list[list[int]]:
    return [[start, instance.source] for start in instance.starts]


def _tours(st: State) -> list[list[int]]:
    return [st[0][k, : st[1][k]].tolist() for k in range(len(st[1]))]


def _copy(st: State) -> State:
    return tuple(a.copy() for a in st)  # type: ignore[return-value]


def _rank(ctx: _Context, st: State) -> tuple[float, float]:
    return kern.score_of(st, ctx.pb), kern.time_of(st)


# -- search ---------------------------------------------------------------------------------
def _settle(ctx: _Context, st: State, deadline: float | None) -> None:
    """Local search on every node of ``st``; it stops at the ``deadline`` (inside a round).

    Every move keeps ``st`` valid, so a search cut short leaves a valid, shorter or
    fuller, state.
    """
    kern.mark_all(ctx.pb)
    _arm(ctx.pb[10], deadline)
    kern.local_search(st, ctx.pb, ctx.buf, ctx.params[3], MAX_ROUNDS)


def _arm(clock: np.ndarray, deadline: float | None) -> None:
    """Have the kernels stop at ``deadline`` (this module's clock; ``None``: never)."""
    kern.arm(clock, None if deadline is None else deadline - time.perf_counter())


def _polish(ctx: _Context, tours: list[list[int]], deadline: float | None) -> State:
    st = _state(ctx, tours)
    _settle(ctx, st, deadline)
    return st


@dataclasses.dataclass
class _Budget:
    """When a search phase stops: after ``iterations``, and (if ``timed``) at ``deadline``.

    By default the deadline rules only when no iteration count is given (a fixed
    iteration count makes the run deterministic).
    """

    iterations: int | None
    deadline: float
    timed: bool | None = None

    def __post_init__(self) -> None:
        if self.timed is None:
            self.timed = self.iterations is None

    @property
    def clock(self) -> float | None:
        """The deadline when the clock rules, else ``None``."""
        return self.deadline if self.timed else None

    def over(self) -> bool:
        """Whether the clock rules and the deadline has passed."""
        return bool(self.timed) and time.perf_counter() >= self.deadline


def _giant_tour(ctx: _Context, deadline: float | None) -> np.ndarray | None:
    """UAV 1's greedy-edge tour through every node that counts and it can reach, shortened
    by the local search without a budget; ``None`` if the ``deadline`` cut it short."""
    inst = ctx.instance
    start, s = inst.starts[0], inst.source
    cost = ctx.uav_cost(0)
    take = (ctx.weights > 0) & (cost[start] + cost[:, s] <= ctx.budgets[0])
    clock = ctx.pb[10]
    _arm(clock, deadline)
    tour = kern.greedy_edge_tour(cost, ctx.pb[2], start, s, take, clock)
    if not len(tour):
        return None  # out of time
    free = dataclasses.replace(ctx, budgets=np.full(1, np.inf))
    free.pb = (ctx.pb[0], free.budgets, *ctx.pb[2:])
    st = _state(free, [tour.tolist()])
    _settle(free, st, deadline)
    if clock[kern.STOPPED]:
        return None  # the shortening was cut short: a poor seed, not worth the cut
    return st[0][0, : st[1][0]].copy()


def _route_first(ctx: _Context, deadline: float | None) -> list[list[int]] | None:
    """Several UAVs from the source: the giant tour split into one run per UAV.

    The giant tour (:func:`_giant_tour`) is cut into at most one contiguous run of its
    nodes per UAV, each flown from the source and back within its budget, runs in tour
    order taken by the UAVs in turn (UAV ``k`` flies the ``k``-th run), skipped stretches
    left unvisited: the runs of most score
    (:func:`~swarmsearch.planners._swarm_kernels.split_runs`, a Prins-style split with the
    budgets, exact over these choices). ``None`` if the ``deadline`` passed first.
    """
    giant = _giant_tour(ctx, deadline)
    if giant is None:
        return None
    inner = giant[1:-1]
    lo, hi = kern.split_runs(
        inner, ctx.pb[0], ctx.cls, ctx.budgets, ctx.weights, ctx.instance.source, ctx.pb[10]
    )
    if not len(lo):
        return None  # out of time
    s = ctx.instance.source
    return [[s, *inner[a:b].tolist(), s] for a, b in zip(lo, hi, strict=True)]


def _tour_then_drop(ctx: _Context, deadline: float | None) -> list[int] | None:
    """One UAV's tour through every node that counts, cut down to its budget.

    A greedy-edge tour through every node with a positive weight that the UAV can
    reach, shortened by the local search without a budget (2-opt and or-opt on one long
    tour; its insertion adds the nodes out of reach, which the cut removes first), then
    cut by :func:`~swarmsearch.planners._swarm_kernels.drop_to_budget` (nodes or whole
    cluster runs of least score per second saved). On a field of
    clusters the full tour visits them in a good order, and the cut keeps the order: a
    loop around the clusters that insertion from the source does not find (fl1400, issue
    19). ``None`` if the cut tour is still over budget, or if the ``deadline`` passed
    before it was done (every step checks it).
    """
    giant = _giant_tour(ctx, deadline)
    if giant is None:
        return None
    clock = ctx.pb[10]
    cost = ctx.uav_cost(0)
    cut = kern.drop_to_budget(giant, cost, ctx.weights, ctx.pb[9], ctx.budgets[0], clock)
    cut_list = cut.tolist()
    if len(cut_list) < 2:
        return None  # out of time
    return cut_list if ctx.arc_time(0, cut_list) <= ctx.budgets[0] else None


def _seeded(ctx: _Context, rng: np.random.Generator, stop: _Budget, run: _Run) -> tuple[State, str]:
    """The best of GB, DP and greedy insertion (small instances), tour-then-drop (one UAV)
    or route-first (several UAVs from the source, clustered fields).

    The seeds are polished best first, whatever the limit (the schedule must not depend on
    it); with a time limit alone, the clock is checked after every set-up step and
    local-search round, and past the deadline the best seed so far is returned as it is.
    """
    inst = ctx.instance
    view = inst if tuple(ctx.budgets) == inst.budgets else inst.replace(budgets=ctx.budgets)
    # from the cost matrices the search has anyway (the k-d tree above 4,000 nodes was
    # slower: 0.2 s on 5,000 nodes and 3 UAVs; the same tours)
    dense = True if view is inst else None
    seeds = {"gb": _state(ctx, greedy_best(view, rng=rng, time_limit=None, dense=dense).tours)}
    if not stop.over():
        seeds["dp"] = _state(ctx, dual_path(view, rng=rng, time_limit=None, dense=dense).tours)
    if inst.n <= INSERTION_SEED_NODES:
        seeds["insertion"] = _state(ctx, _empty_tours(inst))
    elif inst.n_uavs == 1 and not stop.over():
        tour = _tour_then_drop(ctx, stop.clock)
        if tour is not None:
            seeds["tour-drop"] = _state(ctx, [tour])
    elif (
        inst.n <= ROUTE_FIRST_NODES
        and all(v == inst.source for v in inst.starts)
        and _confined(ctx.pb[9], _neighbour_count(inst, ctx.weights))
        and not stop.over()
    ):
        split = _route_first(ctx, stop.clock)
        if split is not None:
            seeds["route-first"] = _state(ctx, split)
    order = sorted(seeds, key=lambda s: (-kern.score_of(seeds[s], ctx.pb), kern.time_of(seeds[s])))
    best: State | None = None
    name = ""
    best_rank = (0.0, 0.0)
    for label in order:
        if best is not None and stop.over():
            break
        st = seeds[label]
        _settle(ctx, st, stop.clock)
        score, spent = _rank(ctx, st)
        if label == "tour-drop":  # taken only when clearly ahead (TOUR_DROP_MARGIN)
            score /= 1.0 + TOUR_DROP_MARGIN
        elif label == "route-first":  # likewise (ROUTE_FIRST_MARGIN)
            score /= 1.0 + ROUTE_FIRST_MARGIN
        if best is None or kern.better(score, spent, *best_rank):
            best, name, best_rank = st, label, (score, spent)
    assert best is not None
    run.record(ctx, best)
    return best, name


def _improve(
    ctx: _Context,
    best: State,
    rng: np.random.Generator,
    stop: _Budget,
    run: _Run,
    *,
    need: float = -np.inf,
    temp0: float | None = None,
    target: float | None = None,
    mode: int = 0,
) -> int:
    """Iterated local search from ``best`` (updated in place); returns the iterations run.

    ``mode`` 1 ranks equal scores by latency instead of total time and recreates by
    added latency. With ``run.workers`` > 1 the search runs as that many chains in
    parallel threads (:func:`_improve_chains`; ``stop.iterations`` per chain, the total
    returned).
    """
    ctx.params[15] = mode
    if temp0 is None:
        temp0 = (LATENCY_TEMPERATURE if mode == 1 else TEMPERATURE[ctx.weighted]) * ctx.nn
    # the kernels sum the scores in tour order, the target is summed otherwise: with
    # fractional scores (probabilities) an exact test never held, and the coverage phase
    # of the latency objective ran to the deadline (issue 14, benchmarks/bench_latency.py)
    goal = np.inf if target is None else target - 1e-9 * max(1.0, abs(target))
    if run.workers > 1:
        try:
            return _improve_chains(ctx, best, rng, stop, run, need, temp0, goal)
        finally:
            ctx.params[15] = 0
    cur, cand = _copy(best), _copy(best)
    ctx.stats[:] = 0
    done, per_iter = 0, 0.0
    while kern.score_of(best, ctx.pb) < goal:
        if stop.iterations is not None and done >= stop.iterations:
            break
        if stop.timed:
            left = stop.deadline - time.perf_counter()
            # stop when the next iteration would probably end after the deadline
            if left <= 0.5 * per_iter or left <= 0:
                break
            batch = 1 if per_iter <= 0 else int(np.clip(0.2 * left / per_iter, 1, 64))
            if stop.iterations is not None:
                batch = min(batch, stop.iterations - done)
        else:
            assert stop.iterations is not None
            batch = min(BATCH, stop.iterations - done)
        seed = int(rng.integers(0, 2**32 - 1))
        tick = time.perf_counter()
        _arm(ctx.pb[10], stop.clock)
        gains = kern.ils_batch(
            cur, best, cand, ctx.pb, ctx.buf, batch, seed,
            temp0, ctx.weight, need, ctx.params, ctx.stats,
        )  # fmt: skip
        # a cautious estimate: the slowest recent iterations count most
        per_iter = max((time.perf_counter() - tick) / batch, 0.7 * per_iter)
        done = int(ctx.stats[1])  # an iteration the deadline cut short is not counted
        if gains:
            run.record(ctx, best)
        if ctx.pb[10][kern.STOPPED]:
            break
    ctx.params[15] = 0
    return done


@dataclasses.dataclass
class _Chain:
    """One search chain of :func:`_improve_chains`: its own state, arrays and seeds."""

    ctx: _Context
    cur: State
    best: State
    cand: State
    seeds: np.random.Generator
    per_iter: float = 0.0
    stopped: bool = False  # the deadline cut a batch short

    @property
    def done(self) -> int:
        """Iterations run (an iteration the deadline cut short is not counted)."""
        return int(self.ctx.stats[1])


def _chain(ctx: _Context, best: State, seed: int) -> _Chain:
    """A chain from ``best`` with its own copies of the arrays the kernels write."""
    pb = list(ctx.pb)
    for i in _CHAIN_OWNED:
        pb[i] = ctx.pb[i].copy()
    own = dataclasses.replace(
        ctx,
        budgets=pb[1],
        pb=tuple(pb),
        buf=ctx.buf.copy(),
        params=ctx.params.copy(),
        stats=np.zeros_like(ctx.stats),
    )
    return _Chain(own, _copy(best), _copy(best), _copy(best), np.random.default_rng(seed))


def _round(
    ch: _Chain,
    stop: _Budget,
    need: float,
    temp0: float,
    until: int | float,
    goal: float,
    abort: threading.Event,
) -> None:
    """One chain's share of a round: up to iteration ``until`` (no time limit) or, with the
    clock, until about the time ``until`` (an iteration is not begun that would probably
    end after it); every batch stops at the deadline. Ends early when the chain's best
    reaches ``goal`` or ``abort`` is set (an error elsewhere)."""
    ctx = ch.ctx
    clock = ctx.pb[10]
    while not abort.is_set():
        done = ch.done
        if stop.timed:
            if stop.iterations is not None and done >= stop.iterations:
                return
            left = min(float(until), stop.deadline) - time.perf_counter()
            if stop.deadline <= time.perf_counter():
                return
            if ch.per_iter <= 0:
                batch = 1  # the first round: one iteration, to learn the pace
            elif left <= 0.5 * ch.per_iter:
                return
            else:
                batch = int(np.clip(0.5 * left / ch.per_iter, 1, 64))
            if stop.iterations is not None:
                batch = min(batch, stop.iterations - done)
        else:
            if done >= until:
                return
            batch = min(BATCH, int(until) - done)
        seed = int(ch.seeds.integers(0, 2**32 - 1))
        tick = time.perf_counter()
        _arm(clock, stop.clock)
        if abort.is_set():  # set before a stop written into the clock that arm() cleared
            return
        gains = kern.ils_batch(
            ch.cur, ch.best, ch.cand, ctx.pb, ctx.buf, batch, seed,
            temp0, ctx.weight, need, ctx.params, ctx.stats,
        )  # fmt: skip
        ch.per_iter = max((time.perf_counter() - tick) / batch, 0.7 * ch.per_iter)
        if clock[kern.STOPPED]:
            ch.stopped = True
            return
        if gains and kern.score_of(ch.best, ctx.pb) >= goal:
            return


def _improve_chains(
    ctx: _Context,
    best: State,
    rng: np.random.Generator,
    stop: _Budget,
    run: _Run,
    need: float,
    temp0: float,
    goal: float,
) -> int:
    """:func:`_improve` as ``run.workers`` chains in parallel threads; the iterations run.

    The numba kernels release the GIL, so the chains use as many cores. Each chain has
    its own state and writable arrays (:data:`_CHAIN_OWNED`; the matrices are shared),
    and its own batch seeds from a generator seeded from ``rng`` in chain order. Rounds
    of SYNC iterations per chain (with a time limit alone: of about SYNC iterations at the
    slowest chain's pace) end at a barrier where the best of the chains (ties to the
    first) becomes the best of all; every chain whose best is worse takes it as its best
    and, with ADOPT, continues from it (else it restarts from it at its next RESTART).
    With ``iterations`` the rounds are fixed, so the plan depends only on the seed and
    the number of workers, not on the threads' timing. The trace and the ``progress``
    callback are told in the calling thread only, at the barriers; an error in a chain
    stops the others (their clocks) and is raised here once they have all ended.
    """
    workers = run.workers
    chains = [_chain(ctx, best, int(seed)) for seed in rng.integers(0, 2**63 - 1, size=workers)]
    abort = threading.Event()
    best_rank = (
        kern.score_of(best, ctx.pb),
        kern.secondary_of(best, ctx.pb, int(ctx.params[15]), ctx.params[16]),
    )
    with ThreadPoolExecutor(workers - 1, thread_name_prefix="swarm-chain") as pool:
        try:
            while best_rank[0] < goal:
                if stop.timed:
                    if (
                        stop.iterations is not None
                        and min(c.done for c in chains) >= stop.iterations
                    ):
                        break
                    pace = max(c.per_iter for c in chains)
                    now = time.perf_counter()
                    left = stop.deadline - now
                    if left <= 0.5 * pace or left <= 0:
                        break
                    until: int | float = now + SYNC * pace  # the first round: one iteration
                else:
                    assert stop.iterations is not None
                    if chains[0].done >= stop.iterations:
                        break
                    until = min(chains[0].done + SYNC, stop.iterations)
                args = (stop, need, temp0, until, goal, abort)
                futures: list[Future[None]] = [
                    pool.submit(_guarded, chains, c, *args) for c in chains[1:]
                ]
                _round(chains[0], *args)
                errors = [f.exception() for f in futures]  # waits for every chain
                for err in errors:
                    if err is not None:
                        raise err
                best_rank = _sync(ctx, chains, best, best_rank, run)
                if any(c.stopped for c in chains):
                    break
        except BaseException:
            _halt(chains, abort)  # then leaving the pool waits for every chain's end
            raise
    return sum(c.done for c in chains)


def _halt(chains: list[_Chain], abort: threading.Event) -> None:
    """Stop every chain at its next look at the clock (an error or an interrupt)."""
    abort.set()  # before the clocks: a chain that re-arms its clock after sees it
    for c in chains:
        c.ctx.pb[10][kern.STOPPED] = 1.0


def _guarded(chains: list[_Chain], ch: _Chain, *args: Any) -> None:
    """A worker thread's :func:`_round`: an error in it stops the other chains at once."""
    try:
        _round(ch, *args)
    except BaseException:
        _halt(chains, args[-1])
        raise


def _sync(
    ctx: _Context, chains: list[_Chain], best: State, best_rank: tuple[float, float], run: _Run
) -> tuple[float, float]:
    """The barrier of :func:`_improve_chains`: the best of the chains into ``best`` (told to
    the trace), and into every chain whose best is worse. Returns ``best``'s rank."""
    mode, overhead = int(ctx.params[15]), ctx.params[16]
    ranks = [
        (kern.score_of(c.best, ctx.pb), kern.secondary_of(c.best, ctx.pb, mode, overhead))
        for c in chains
    ]
    top = 0
    for i in range(1, len(chains)):
        if kern.better(*ranks[i], *ranks[top]):
            top = i
    if kern.better(*ranks[top], *best_rank):
        kern.copy_state(chains[top].best, best)
        best_rank = ranks[top]
        run.record(ctx, best)
    for c, rank in zip(chains, ranks, strict=True):
        if kern.better(*best_rank, *rank):
            kern.copy_state(best, c.best)
            if ADOPT:
                kern.copy_state(best, c.cur)
    return best_rank


def _cut_to_caps(ctx: _Context, tours: list[list[int]]) -> list[list[int]]:
    """Drop the last visits of every tour longer than its (capped) budget."""
    out = []
    for k, tour in enumerate(tours):
        tour = list(tour)
        while len(tour) > 2 and ctx.arc_time(k, tour) > ctx.budgets[k]:
            del tour[-2]
        out.append(tour)
    return out


def _unreachable(ctx: _Context) -> list[int]:
    """Nodes no UAV can visit and still get home (they make full coverage impossible)."""
    inst = ctx.instance
    s = inst.source
    via = np.array(
        [ctx.uav_cost(k)[start] + ctx.uav_cost(k)[:, s] for k, start in enumerate(inst.starts)]
    )
    reachable = np.asarray((via <= ctx.budgets[:, None]).any(axis=0), dtype=bool)
    reachable[s] = True
    reachable[list(inst.starts)] = True
    return np.flatnonzero(~reachable).tolist()


# -- compilation ------------------------------------------------------------------------------
_READY = False


def _ensure_compiled(warn: bool = True) -> tuple[float, bool] | None:
    """Compile or load the kernels once per process: (seconds, compiled) the first time.

    With ``warn``, a compile (numba's cache missed) is logged as a warning.
    """
    global _READY
    if _READY:
        return None
    before = _cache_misses()
    began = time.perf_counter()
    _warm()
    _READY = True
    seconds = time.perf_counter() - began
    compiled = _cache_misses() > before
    if compiled and warn:
        logger.warning(
            "swarm: compiled its numba kernels in %.1f s on first use (this call's time "
            "limit included it; run `swarmsearch warmup` once after installing)",
            seconds,
        )
    return seconds, compiled


def _kernels() -> list[Any]:
    """Every numba kernel the planners may call (swarm's, the routing's, the matrix's and the
    airspace's)."""
    from swarmsearch import _airspace_kernels, _matrix_kernel
    from swarmsearch.planners import _nearest_kernels

    mods = (kern, _nearest_kernels, _matrix_kernel, _airspace_kernels)
    return [f for m in mods for f in vars(m).values() if hasattr(f, "overloads")]


def _specializations(kernels: list[Any]) -> list[int]:
    """How many specializations each kernel has in this process (compiled or loaded): ~3 us."""
    return [len(f.overloads) for f in kernels]


def _late_kernels(kernels: list[Any], before: list[int]) -> list[str]:
    """The kernels that gained a specialization since ``before``: inside a planning call
    after the warm-up, a compile (or a load from numba's cache) that ``_warm`` missed, which
    took that call's time (a compile: up to seconds). Logged as a warning."""
    late = [f.__name__ for f, b in zip(kernels, before, strict=True) if len(f.overloads) > b]
    if late:
        logger.warning(
            "swarm: numba compiled or loaded %s inside this call (the warm-up does not cover "
            "it; its time counted against the time limit)",
            ", ".join(late),
        )
    return late


def _cache_misses() -> int:
    """Kernel compilations so far in this process (numba's cache missed)."""
    names = ("ils_batch", "local_search", "refresh", "latency_of", "drop_to_budget")
    return sum(sum(getattr(kern, name).stats.cache_misses.values()) for name in names)


def _warm() -> None:
    # the routing kernels first: an instance with no-fly zones routes its legs inside the
    # call's set-up (they loaded there, in every new process: blocked, sight, path_times,
    # reach, finish)
    from swarmsearch import airspace

    airspace.warmup()
    inst = Instance([[0, 0], [1, 0], [0, 1], [1, 1]], source=0, speed=1.0, budgets=[4.0, 4.0])
    run = _Run(time.perf_counter(), None, None)
    _solve(inst, np.random.default_rng(0), run, "latency", BATCH, False)
    _solve(inst, np.random.default_rng(0), run, "makespan", BATCH, False)
    # the parallel chains' barrier calls kernels from Python that one chain does not (and
    # copies a chain's best only where the chains differ, which on 4 nodes they do not)
    chains = dataclasses.replace(run, workers=2)
    _solve(inst, np.random.default_rng(0), chains, "latency", BATCH, False)
    # the tour-then-drop seed runs with one UAV above INSERTION_SEED_NODES only: its
    # kernels compiled here too, not inside a planning call's time limit
    one = Instance(inst.coords, source=0, speed=1.0, budgets=[3.0])
    one_ctx = _context(one, _node_weights(one, every_node=False), np.array([3.0]))
    _tour_then_drop(one_ctx, None)
    # and the route-first seed's split with several UAVs from the source
    pair = _context(inst, _node_weights(inst, every_node=False), np.array([4.0, 4.0]))
    _route_first(pair, None)
    st = _state(pair, [[0, 1, 0], [0, 2, 0]])
    kern.copy_state(st, _copy(st))
    # the first read of the clock inside a kernel (object mode) took ~40 ms once
    kern.out_of_time(kern.new_clock(-1.0), 0.0)
    # GB and DP on the grid (the floor of the decomposition above large.LARGE_NODES)
    greedy_best(inst, rng=np.random.default_rng(0), time_limit=None, dense=False)
    windy = inst.replace(wind=(0.1, 0.0))
    dual_path(windy, rng=np.random.default_rng(0), time_limit=None, dense=False)
    # the set-up's kernels above 1,000 nodes: the still-air matrix, the neighbour lists;
    # and the bridges of clustered fields. Their matrix is the instance's own, read-only, in
    # calm air and a writable sum in wind: two numba types, both compiled here (the
    # read-only one compiled inside the first call on a calm clustered field: ~1 s, and a
    # 1 s call returned GB's plan after 1.4 s)
    warm_matrix()
    two = np.array([0, 1, 1], dtype=np.int64)
    for writable in (True, False):
        near = np.ones((3, 3))
        near.flags.writeable = writable
        kern.nearest_rows(near, 2, 0, 3, np.empty((3, 2), dtype=np.int64))
        kern.nearest_in_clusters(near, two, 2, 1, 0, 3, np.empty((3, 1), dtype=np.int64))


def warmup() -> float:
    """Compile (or load from numba's cache) the kernels; returns the seconds it took."""
    began = time.perf_counter()
    _ensure_compiled(warn=False)
    return time.perf_counter() - began


# -- the planner ------------------------------------------------------------------------------
@register(
    "swarm",
    "ruin-and-recreate local search (anytime; seeded by GB/DP; coverage, then latency)",
    starts=True,
    scores=True,
    time_limit=True,
    default_time_limit=0.5,
    max_nodes=large.MAX_NODES,
    options=("objective", "iterations", "fallback", "progress", "workers"),
    asymmetric=True,
    mixed_speeds=True,
)
def swarm(
    instance: Instance,
    *,
    rng: np.random.Generator,
    time_limit: float | None,
    objective: str = "latency",
    iterations: int | None = None,
    fallback: bool = False,
    progress: Progress | None = None,
    workers: int | None = None,
    **_: Any,
) -> Output:
    """Plan with the iterated local search described in the module docstring.

    Parameters
    ----------
    instance
        The problem (budgets already reduced by any reserve, take-off and landing).
    rng
        Source of the per-batch seeds.
    time_limit
        Seconds for the whole call, set-up included (ignored when ``iterations`` is given).
    objective
        ``latency`` (default: maximise score, then minimise the score-weighted mean arrival
        time), ``coverage`` (maximise score, then minimise total time), ``total-time`` or
        ``makespan`` (cover every node and minimise the total, or the longest, tour time).
    iterations
        Run exactly this many iterations per search phase (per chain), whatever the time.
    fallback
        For the cover-all objectives: return the maximum coverage instead of raising
        when no plan covering every node is found.
    progress
        Called as ``progress(seconds, score, latency)`` at every new best solution (in
        the calling thread).
    workers
        Search chains run in parallel threads, 1 to ``MAX_WORKERS`` (default: the CPUs
        this process may use, at most ``DEFAULT_WORKERS``: :func:`default_workers`; with
        ``iterations``: 1, so that the plan depends on the seed only, whatever the
        machine). With ``iterations`` the plan depends on the seed and on ``workers``; 1
        is the search of one chain in the calling thread.

    Raises
    ------
    InfeasibleError
        Cover-all objective, no full-coverage plan found and ``fallback`` not set.
    """
    began = time.perf_counter()
    if objective not in OBJECTIVES:
        choices = ", ".join(OBJECTIVES)
        raise UnsupportedError(f"objective: must be one of {choices}, got {objective!r}")
    if iterations is not None and (
        isinstance(iterations, bool)
        or not isinstance(iterations, (int, np.integer))
        or iterations < 0
        or iterations > 10**9
    ):
        raise UnsupportedError(f"iterations: must be an integer from 0 to 10^9, got {iterations!r}")
    if not isinstance(fallback, (bool, np.bool_)):
        raise UnsupportedError(f"fallback: must be true or false, got {fallback!r}")
    if progress is not None and not callable(progress):
        raise UnsupportedError("progress: must be a callable (seconds, score, latency)")
    if workers is None:
        # with ``iterations`` the plan depends on the seed only, on every machine: one chain
        # unless more are asked for (the default would depend on the machine's CPUs)
        workers = 1 if iterations is not None else default_workers()
    elif (
        isinstance(workers, bool)
        or not isinstance(workers, (int, np.integer))
        or not 1 <= workers <= MAX_WORKERS
    ):
        raise UnsupportedError(
            f"workers: must be an integer from 1 to {MAX_WORKERS}, got {workers!r}"
        )
    iterations = None if iterations is None else int(iterations)
    large.check_objective(instance, objective)
    compile_info = _ensure_compiled()
    kernels = _kernels()
    before = _specializations(kernels)
    run = _Run(began, time_limit, progress, counted=iterations is not None, workers=int(workers))
    if large.decomposes(instance, objective, time_limit, iterations):
        out = _solve_large(instance, rng, run, objective, iterations)
    else:
        out = _solve(instance, rng, run, objective, iterations, bool(fallback))
    info = dict(out.info or {})
    late = _late_kernels(kernels, before)
    if late:
        info["late_kernels"] = late
    if compile_info is not None:
        info["compile_time"] = round(compile_info[0], 3)
        info["compiled"] = compile_info[1]
    info["trace"] = run.trace
    info["workers"] = run.workers
    return Output(out.tours, info)


def default_workers() -> int:
    """The default ``workers``: the CPUs this process may use, at most ``DEFAULT_WORKERS``."""
    try:
        cpus = len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not on Linux
        cpus = os.cpu_count() or 1
    return max(1, min(cpus, DEFAULT_WORKERS))


def _solve(
    instance: Instance,
    rng: np.random.Generator,
    run: _Run,
    objective: str,
    iterations: int | None,
    fallback: bool,
) -> Output:
    budgets = np.array(instance.budgets, dtype=np.float64)
    if objective in ("coverage", "latency"):
        ready = _setup(instance, _node_weights(instance, every_node=False), budgets, run.clock)
        if ready is None:
            return _quick_plan(instance, rng, objective, fallback, run)
        ctx = ready
        lost = _unreachable(ctx)
        reach = ctx.full - float(ctx.weights[lost].sum())
        stop = _Budget(iterations, run.deadline())
        best, seed = _seeded(ctx, rng, stop, run)
        info: dict[str, Any] = {"objective": objective, "seed": seed}
        if objective == "coverage":
            info["iterations"] = _improve(ctx, best, rng, stop, run, target=reach)
            return Output(_tours(best), info)
        cover = _Budget(iterations, run.deadline(COVERAGE_SHARE))
        info["iterations"] = _improve(ctx, best, rng, cover, run, target=reach)
        score = kern.score_of(best, ctx.pb)
        info["latency_phase"] = bool(score >= reach - 1e-9 * max(1.0, reach))
        if info["latency_phase"]:
            tours, info["latency_iterations"] = _latency_phase(ctx, best, rng, run, iterations)
        else:
            tours, info["latency_iterations"] = _latency_at_score(ctx, best, rng, run, iterations)
        tours, info["reversed"] = _orient(ctx, tours)
        return Output(tours, info)
    return _cover_all(instance, rng, run, objective, iterations, fallback)


def _solve_large(
    instance: Instance,
    rng: np.random.Generator,
    run: _Run,
    objective: str,
    iterations: int | None,
) -> Output:
    """Above ``LARGE_NODES`` nodes: one search per region (:mod:`._swarm_large`)."""

    def solve(
        sub: Instance,
        gen: np.random.Generator,
        limit: float | None,
        goal: str,
        count: int | None,
    ) -> Output:
        # the regions themselves are searched ``run.workers`` at a time, one chain each
        sub_run = _Run(time.perf_counter(), limit, None, counted=count is not None, workers=1)
        return _solve(sub, gen, sub_run, goal, count, False)

    def record(score: float, arrival: float) -> None:
        point = [time.perf_counter() - run.began, score, arrival / score if score > 0 else 0.0]
        run.trace.append(point)
        if run.progress is not None:
            run.progress(*point)

    return large.plan_large(
        instance,
        rng,
        began=run.began,
        time_limit=run.time_limit,
        objective=objective,
        iterations=iterations,
        solve=solve,
        weights=_node_weights(instance, every_node=False),
        record=record,
        workers=run.workers,
    )


def _latency_phase(
    ctx: _Context, best: State, rng: np.random.Generator, run: _Run, iterations: int | None
) -> tuple[list[list[int]], int]:
    """From a plan visiting everything it can, minimise the mean latency at that score.

    A search on latency alone lets the time-shortening moves pile the work on few UAVs,
    so the work is first spread: a makespan bisection (:func:`_bisect_makespan`, at most
    ``LATENCY_PROBES`` probes of at most ``PROBE_ITERATIONS`` iterations) finds a balanced
    plan with the same score; then the latency search (mode 1) runs from the better of
    the two by latency, every tour capped at ``LATENCY_SLACK`` times that plan's longest
    tour. The plan with the least latency of the three is returned.
    """
    score = kern.score_of(best, ctx.pb)
    need = score - 1e-9 * max(1.0, score)
    overhead = ctx.params[16]
    tours = _tours(best)
    spread = _bisect_makespan(
        ctx, tours, rng, run, iterations, need, LATENCY_PROBES, PROBE_ITERATIONS
    )
    candidates = [tours]
    if spread != tours:
        candidates.append(spread)

    def key(plan: list[list[int]]) -> tuple[float, float]:
        st = _state(ctx, plan)
        return -kern.score_of(st, ctx.pb), kern.latency_of(st, ctx.pb, overhead)

    start = min(candidates, key=key)
    cap = LATENCY_SLACK * max(ctx.arc_time(k, t) for k, t in enumerate(start))
    capped = _context(ctx.instance, ctx.weights, np.minimum(ctx.budgets, cap), ctx)
    st = _state(capped, start)
    stop = _Budget(iterations, run.deadline())
    done = _improve(capped, st, rng, stop, run, need=need, mode=1)
    candidates.append(_tours(st))
    return min(candidates, key=key), done


def _latency_at_score(
    ctx: _Context, best: State, rng: np.random.Generator, run: _Run, iterations: int | None
) -> tuple[list[list[int]], int]:
    """Where the budgets are too tight to visit everything: less latency at the best score.

    The latency search (mode 1) runs from the coverage plan with the budgets as they are
    and the plan's score required; it still takes a plan that scores more (the ranking
    is by score first), so the rest of the time is not lost to coverage.
    """
    score = kern.score_of(best, ctx.pb)
    st = _state(ctx, _orient(ctx, _tours(best))[0])
    stop = _Budget(iterations, run.deadline())
    done = _improve(ctx, st, rng, stop, run, need=score - 1e-9 * max(1.0, score), mode=1)
    return _tours(st), done


def _orient(ctx: _Context, tours: list[list[int]]) -> tuple[list[list[int]], int]:
    """Fly each tour from the source the way round that sees its score sooner.

    A closed tour flown backwards visits the same nodes in the same total time, in a
    uniform wind too (a leg's time is ``(sqrt(v^2 - (w x u)^2) - w.u) L / (v^2 - |w|^2)``
    and the ``w.u L`` terms sum to ``w`` dot the tour's displacement, 0), though not over
    terrain (climbs and descents take different times), so the budget is checked: where
    most of its score lies near its end, backwards sees it sooner. No search move reverses
    a whole tour. Returns the tours and how many were reversed.
    """
    s = ctx.instance.source
    score, overhead = ctx.pb[3], ctx.params[16]
    out, turned = [], 0
    for k, tour in enumerate(tours):
        if len(tour) < 4 or tour[0] != s:
            out.append(tour)  # a tour from a start node must begin there
            continue
        back = tour[::-1]
        if ctx.arc_time(k, back) <= ctx.budgets[k] and _sighted(ctx, k, back, score, overhead) < (
            _sighted(ctx, k, tour, score, overhead) - 1e-9
        ):
            out.append(back)
            turned += 1
        else:
            out.append(tour)
    return out, turned


def _sighted(ctx: _Context, k: int, tour: list[int], score: np.ndarray, overhead: float) -> float:
    """Sum over the tour's nodes of score times arrival time (as :func:`kern.latency_of`)."""
    idx = np.asarray(tour, dtype=np.intp)
    arrive = np.cumsum(ctx.pb[0][ctx.cls[k]][idx[:-1], idx[1:]]) - overhead
    inner = idx[1:-1]
    return float(np.dot(score[inner], arrive[:-1]))


def _cover_all(
    instance: Instance,
    rng: np.random.Generator,
    run: _Run,
    objective: str,
    iterations: int | None,
    fallback: bool,
) -> Output:
    budgets = np.array(instance.budgets, dtype=np.float64)
    ready = _setup(instance, _node_weights(instance, every_node=True), budgets, run.clock)
    if ready is None:
        return _quick_plan(instance, rng, objective, fallback, run)
    ctx = ready
    info: dict[str, Any] = {"objective": objective}
    lost = _unreachable(ctx)
    stop = _Budget(iterations, run.deadline(0.4))
    best, info["seed"] = _seeded(ctx, rng, stop, run)
    if not lost:
        info["iterations"] = _improve(ctx, best, rng, stop, run, target=ctx.full)
    covered = kern.score_of(best, ctx.pb)
    if covered < ctx.full:
        missing = round(ctx.full - covered)
        why = (
            f"node {lost[0]} is out of every UAV's reach ({len(lost)} such nodes)"
            if lost
            else "none was found within the search limit; it may be impossible"
        )
        if not fallback:
            raise InfeasibleError(
                f"{objective}: no plan covers every node: {why}; the best plan misses "
                f"{missing} of {int(ctx.full)} nodes (pass fallback=True for maximum coverage)"
            )
        info.update(fallback=True, status=f"full coverage impossible: {why}; maximum coverage")
        _improve(ctx, best, rng, _Budget(iterations, run.deadline()), run)
        return Output(_tours(best), info)
    if objective == "total-time":
        stop = _Budget(iterations, run.deadline())
        info["iterations"] += _improve(ctx, best, rng, stop, run, need=ctx.full, temp0=0.2 * ctx.nn)
        return Output(_tours(best), info)
    tours = _bisect_makespan(ctx, _tours(best), rng, run, iterations, ctx.full, MAKESPAN_PROBES)
    info["makespan"] = max(ctx.arc_time(k, t) for k, t in enumerate(tours))
    return Output(tours, info)


def _bisect_makespan(
    ctx: _Context,
    tours: list[list[int]],
    rng: np.random.Generator,
    run: _Run,
    iterations: int | None,
    target: float,
    probes: int,
    probe_iterations: int | None = None,
) -> list[list[int]]:
    """Lower a common cap on the tour times while a plan scoring ``target`` still fits.

    Each probe searches for ``iterations``, or with a time limit alone until its share of
    the limit after the first 40 % (the makespan objective); with ``probe_iterations``,
    for at most that many iterations each (and within the limit).
    """
    inst = ctx.instance
    s = inst.source
    counted = np.flatnonzero(ctx.weights > 0)
    low = max(ctx.uav_cost(k)[start, s] for k, start in enumerate(inst.starts))
    if len(counted):
        reach = np.min(
            [
                ctx.uav_cost(k)[start, counted] + ctx.uav_cost(k)[counted, s]
                for k, start in enumerate(inst.starts)
            ],
            axis=0,
        )
        reach = reach[reach <= ctx.budgets.max()]
        if reach.size:
            low = max(low, float(reach.max()))

    def span(plan: list[list[int]]) -> float:
        return max(ctx.arc_time(k, t) for k, t in enumerate(plan))

    high = span(tours)
    for number in range(probes):
        if high - low <= 1e-3 * high:
            break
        share = 0.4 + 0.6 * (number + 1) / probes if probe_iterations is None else 1.0
        if iterations is None and time.perf_counter() >= run.deadline(share):
            break
        cap = 0.5 * (low + high)
        probe_ctx = _context(inst, ctx.weights, np.minimum(ctx.budgets, cap), ctx)
        if probe_iterations is None:
            stop = _Budget(iterations, run.deadline(share))
        else:
            count = probe_iterations if iterations is None else min(iterations, probe_iterations)
            stop = _Budget(count, run.deadline(), timed=iterations is None)
        st = _polish(probe_ctx, _cut_to_caps(probe_ctx, tours), stop.clock)
        _improve(probe_ctx, st, rng, stop, run, target=target)
        if kern.score_of(st, probe_ctx.pb) >= target:
            tours = _tours(st)
            high = span(tours)
        else:
            low = cap
    return tours
