"""Does one long replan stall the other missions? (issue 15)

    python benchmarks/bench_c2_replan.py [--limit 10] [--baseline 5] [--src PATH] [--write]

A real ``swarmsearch serve`` (loopback, SQLite, speedup 1, 10 Hz ticks) flies two
simulated missions: A (10 x 10 grid, 4 UAVs, planner dp) and B (20 x 20 grid, 8 UAVs,
planner ``pyvrp`` with ``replan_time_limit`` = ``--limit`` s, a real anytime planner
that uses its whole time limit). A WebSocket client follows A's stream and a REST
client polls A's state; after ``--baseline`` s an operator replan of B is requested,
which takes about ``--limit`` s. Reported for both phases: the intervals between A's
state messages as they arrive (the tick period, 100 ms nominal: p50 / p99 / max and
the longest gap) and A's REST latency. ``--src`` runs the server from another source
tree (e.g. an older checkout) for comparison; this checkout runs with ``--plan-in
process`` and ``--plan-in thread``. Results go to
``benchmarks/results/c2-replan.md`` only with ``--write`` (else a new temporary folder or
``--out DIR``, as every benchmark: ``benchmarks/_results.py``).
"""

from __future__ import annotations

import argparse
import asyncio
import itertools
import json
import math
import os
import platform
import statistics
import threading
import time
from typing import Any

import httpx
import websockets

from _results import add_options, output_dir, write_text
from _server import c2_server

PLANNER = "pyvrp"
HEADERS = {"X-Swarmsearch-CSRF": "1"}


def _mission(base: str, rows: int, uavs: int, planner: str, limit: float) -> str:
    body = {"generator": "grid", "rows": rows, "cols": rows, "width": 100.0 * rows}
    body |= {"height": 100.0 * rows, "n_uavs": uavs, "budget_min": 20, "budget_max": 30}
    body |= {"planner": planner, "replan_time_limit": limit, "replan_every": 3600}
    body |= {"start": True}
    r = httpx.post(f"{base}/api/missions", json=body, headers=HEADERS, timeout=120)
    r.raise_for_status()
    return str(r.json()["mission"])


def _rank(xs: list[float], q: float) -> float:
    """The nearest-rank ``q`` quantile of sorted ``xs``."""
    return xs[max(0, min(len(xs) - 1, math.ceil(q * len(xs)) - 1))] if xs else math.nan


def _figures(times: list[float]) -> dict[str, float]:
    gaps = sorted(1000 * (b - a) for a, b in itertools.pairwise(times))
    if not gaps:
        return {"messages": len(times)}
    return {
        "messages": len(times),
        "p50_ms": _rank(gaps, 0.5),
        "p99_ms": _rank(gaps, 0.99),
        "max_ms": gaps[-1],
        "mean_ms": statistics.fmean(gaps),
    }


async def _follow(url: str, stop: threading.Event, arrivals: list[float]) -> None:
    async with websockets.connect(url, max_queue=None) as ws:
        while not stop.is_set():
            try:
                text = await asyncio.wait_for(ws.recv(), 1.0)
            except TimeoutError:
                continue
            if json.loads(text).get("type") == "state":
                arrivals.append(time.monotonic())


def _poll(base: str, mid: str, stop: threading.Event, out: list[tuple[float, float]]) -> None:
    with httpx.Client(base_url=base, timeout=60) as c:
        while not stop.is_set():
            began = time.monotonic()
            c.get(f"/api/missions/{mid}").raise_for_status()
            out.append((began, time.monotonic() - began))
            time.sleep(0.05)


def run(
    limit: float, baseline: float, src: str | None, extra: tuple[str, ...] = ()
) -> dict[str, Any]:
    with c2_server(*extra, src=src) as (base, _):
        a = _mission(base, 10, 4, "dp", 2.0)
        b = _mission(base, 20, 8, PLANNER, limit)
        stop = threading.Event()
        arrivals: list[float] = []
        polls: list[tuple[float, float]] = []
        url = base.replace("http", "ws") + f"/api/missions/{a}/stream"
        follower = threading.Thread(target=lambda: asyncio.run(_follow(url, stop, arrivals)))
        poller = threading.Thread(target=_poll, args=(base, a, stop, polls))
        follower.start()
        poller.start()
        time.sleep(baseline)
        began = time.monotonic()
        r = httpx.post(f"{base}/api/missions/{b}/replan", headers=HEADERS, timeout=limit * 10)
        r.raise_for_status()
        ended = time.monotonic()
        time.sleep(1.0)
        stop.set()
        follower.join(10)
        poller.join(70)
        plans = httpx.get(f"{base}/api/missions/{b}/plans", timeout=10).json()
    start = arrivals[0] if arrivals else began
    before = [t for t in arrivals if start + 1.0 <= t < began]
    # the replan's window with the last message before it and the first after it, so
    # a stall through the whole replan shows as one long interval
    first = max([i for i, t in enumerate(arrivals) if t < began], default=0)
    last = min([i for i, t in enumerate(arrivals) if t > ended], default=len(arrivals) - 1)
    during = arrivals[first : last + 1]
    lat_before = sorted(1000 * d for t, d in polls if t < began)
    lat_during = sorted(1000 * d for t, d in polls if began <= t <= ended)

    return {
        "limit_s": limit,
        "replan_s": ended - began,
        "replan_runtime_s": plans[-1].get("runtime"),
        "tick_before": _figures(before),
        "tick_during": _figures(during),
        "api_before_p50_ms": _rank(lat_before, 0.5),
        "api_before_p99_ms": _rank(lat_before, 0.99),
        "api_during_p50_ms": _rank(lat_during, 0.5),
        "api_during_p99_ms": _rank(lat_during, 0.99),
        "api_during_max_ms": lat_during[-1] if lat_during else float("nan"),
        "src": (src or "this checkout") + "".join(f" {e}" for e in extra),
    }


def report(rows: list[dict[str, Any]]) -> str:
    lines = [
        "# C2: mission A's tick while mission B replans (issue 15)",
        "",
        f"Machine: {platform.machine()}, {os.cpu_count()} cores (shared), Python "
        f"{platform.python_version()}. Produced by `python benchmarks/bench_c2_replan.py "
        "--write`.",
        "",
        "A real server, speedup 1, ticks at 10 Hz. Mission A: 10 x 10 grid, 4 UAVs (dp).",
        "Mission B: 20 x 20 grid, 8 UAVs, planner `pyvrp` with `replan_time_limit` as shown;",
        "an operator replan of B is requested while a client follows A's stream. Intervals",
        "between A's state messages as they arrive (nominal 100 ms; *during* spans the replan",
        "from the last message before it to the first after it), A's REST latency.",
        "",
        "| server | B's replan | A tick p50 / p99 / max before | A tick p50 / p99 / max during "
        "| A intervals during | A REST p50 / p99 / max during |",
        "|---|---|---|---|---|---|",
    ]
    for r in rows:
        b, d = r["tick_before"], r["tick_during"]
        lines.append(
            f"| {r['src']} | {r['replan_s']:.1f} s | {b.get('p50_ms', 0):.0f} / "
            f"{b.get('p99_ms', 0):.0f} / {b.get('max_ms', 0):.0f} ms | {d.get('p50_ms', 0):.0f} / "
            f"{d.get('p99_ms', 0):.0f} / {d.get('max_ms', 0):.0f} ms | {d['messages'] - 1} "
            f"| {r['api_during_p50_ms']:.0f} / {r['api_during_p99_ms']:.0f} / "
            f"{r['api_during_max_ms']:.0f} ms |"
        )
    return "\n".join(lines) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--limit", type=float, default=10.0, help="B's replan time limit, s")
    parser.add_argument("--baseline", type=float, default=5.0, help="s before the replan")
    parser.add_argument("--src", action="append", default=[], help="another source tree")
    add_options(parser)
    args = parser.parse_args()
    # the committed table has a row for an older checkout (--src): a run without one is partial
    out = output_dir(parser, args, skipped=[] if args.src else ["a run without --src"])
    rows = [run(args.limit, args.baseline, None, ("--plan-in", "process"))]
    rows.append(run(args.limit, args.baseline, None, ("--plan-in", "thread")))
    rows += [run(args.limit, args.baseline, src) for src in args.src]
    print(json.dumps(rows, indent=1))
    text = report(rows)
    print(text)
    write_text(out, "c2-replan.md", text)
    write_text(out, "c2-replan.json", json.dumps(rows, indent=1) + "\n")


if __name__ == "__main__":
    main()
