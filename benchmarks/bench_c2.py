"""C2 server figures (issue 7), results to benchmarks/results/c2.md (raw JSON on stdout).

    python benchmarks/bench_c2.py [--duration 60] [--clients 50] [--uavs 20] [--skip-load] [--write]

1. Simulator study: 100 small missions fast-stepped without wall clock, ±15 % battery
   consumption, 10 % reserve, two faults each at random times; UAVs that ran out of
   battery before reaching s, invariant violations and coverage vs the offline plan.
   Repeated without faults and with ±30 % consumption for comparison.
2. Load: a real ``swarmsearch serve`` on 127.0.0.1 with one mission of ``--uavs``
   simulated UAVs stepped at 10 Hz (telemetry and stream at 10 Hz), ``--clients``
   WebSocket clients and one REST client polling the mission state, for
   ``--duration`` seconds; then the server is stopped. Reports messages delivered,
   drops (server-side queue drops and shortfall against the ticks), and API latency.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import platform
import statistics
import time
from typing import Any

import httpx
import websockets

from _results import add_options, output_dir, write_text
from _server import c2_server
from swarmsearch.c2.study import run_study


def study() -> list[dict[str, Any]]:
    rows = []
    for label, options in (
        ("±15 %, 2 faults", {}),
        ("±15 %, no faults", {"faults": 0}),
        ("±30 %, 2 faults", {"variability": 0.3}),
    ):
        began = time.perf_counter()
        figures = run_study(100, seed=0, **options)
        figures["label"] = label
        figures["seconds"] = time.perf_counter() - began
        figures["invariant_violations"] = len(figures["invariant_violations"])
        rows.append(figures)
        print(
            f"{label}: depleted {figures['depleted']}, violations "
            f"{figures['invariant_violations']}, coverage {figures['coverage_mean']:.1%} "
            f"vs offline {figures['offline_mean']:.1%} ({figures['seconds']:.1f} s)"
        )
    return rows


async def _client(url: str, stop: float, counts: list[int], i: int) -> None:
    async with websockets.connect(url, max_queue=None) as ws:
        while time.monotonic() < stop:
            try:
                await asyncio.wait_for(ws.recv(), timeout=max(0.01, stop - time.monotonic()))
            except TimeoutError:
                break
            counts[i] += 1


async def _poller(base: str, mid: str, stop: float, latencies: list[float]) -> None:
    async with httpx.AsyncClient(base_url=base, timeout=10) as c:
        while time.monotonic() < stop:
            began = time.perf_counter()
            r = await c.get(f"/api/missions/{mid}")
            latencies.append(time.perf_counter() - began)
            r.raise_for_status()
            await asyncio.sleep(0.05)


async def _load(base: str, mid: str, clients: int, duration: float) -> dict[str, Any]:
    counts = [0] * clients
    latencies: list[float] = []
    url = base.replace("http", "ws") + f"/api/missions/{mid}/stream"
    async with httpx.AsyncClient(base_url=base) as c:
        before = (await c.get("/api/stats")).json()
        stop = time.monotonic() + duration
        tasks = [_client(url, stop, counts, i) for i in range(clients)]
        await asyncio.gather(*tasks, _poller(base, mid, stop, latencies))
        after = (await c.get("/api/stats")).json()
    ticks = after["ticks"] - before["ticks"]
    latencies.sort()
    return {
        "ticks": ticks,
        "tick_rate_hz": ticks / duration,
        "delivered": sum(counts),
        "per_client_min": min(counts),
        "per_client_mean": statistics.fmean(counts),
        "expected_per_client": ticks,
        "server_dropped": after["stream_dropped"] - before["stream_dropped"],
        "shortfall": max(0, ticks * clients - sum(counts)),
        "api_requests": len(latencies),
        "api_p50_ms": 1000 * latencies[len(latencies) // 2],
        "api_p99_ms": 1000 * latencies[int(0.99 * (len(latencies) - 1))],
        "api_max_ms": 1000 * latencies[-1],
    }


def load(duration: float, clients: int, uavs: int) -> dict[str, Any]:
    with c2_server(start_timeout=30.0) as (base, folder):
        body = {"generator": "grid", "rows": 20, "cols": 20, "width": 2000, "height": 2000}
        body |= {"n_uavs": uavs, "budget_min": 20, "budget_max": 30, "start": True}
        csrf = {"X-Swarmsearch-CSRF": "1"}  # the same-origin proof of a token-less server
        r = httpx.post(f"{base}/api/missions", json=body, headers=csrf, timeout=30)
        r.raise_for_status()
        mid = r.json()["mission"]
        out = asyncio.run(_load(base, mid, clients, duration))
        out |= {"uavs": uavs, "clients": clients, "duration_s": duration}
        out["db_bytes"] = sum(p.stat().st_size for p in folder.glob("bench.db*"))
    print(
        f"load: {out['delivered']} messages to {clients} clients "
        f"({out['per_client_min']}..{out['per_client_mean']:.0f} per client, "
        f"{out['ticks']} ticks), server drops {out['server_dropped']}, "
        f"API p50 {out['api_p50_ms']:.1f} ms, p99 {out['api_p99_ms']:.1f} ms"
    )
    return out


def report(rows: list[dict[str, Any]], loaded: dict[str, Any] | None) -> str:
    lines = [
        "# C2 server (issue 7)",
        "",
        f"Machine: {platform.machine()}, {os.cpu_count()} cores (shared), "
        f"Python {platform.python_version()}. Produced by `python benchmarks/bench_c2.py --write`.",
        "",
        "## Simulator: 100 missions each",
        "",
        "Grids of 5-8 x 5-8 nodes 100 m apart, 2-4 UAVs at 10 m/s with 3-5 min budgets,",
        "planner dp, reserve 10 %, replan every 30 s and on events, stepped 1 s at a time.",
        "Per UAV the actual consumption is the model times a seeded bias in [1-v, 1+v]",
        "times ±3 % noise per step. Faults (uniform kinds) at random times in the first",
        "60 % of the shortest budget: battery drop of 5-20 %, UAV lost, UAV returns early,",
        "a new UAV joins. *Depleted* counts UAVs that ran out of battery before reaching s,",
        "leaving out those a battery drop left physically unable to reach s (*doomed*).",
        "",
        "| setting | faults | replans | depleted | doomed | invariant violations "
        "| coverage | offline plan | ratio mean | ratio min |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['label']} | {r['faults']} | {r['replans']} | {r['depleted']} "
            f"| {r['unrecoverable_faults']} | {r['invariant_violations']} "
            f"| {r['coverage_mean']:.1%} | {r['offline_mean']:.1%} "
            f"| {r['coverage_ratio_mean']:.3f} | {r['coverage_ratio_min']:.3f} |"
        )
    if loaded:
        lines += [
            "",
            "## Load",
            "",
            f"A real server process on 127.0.0.1 (SQLite WAL, every step saved), one mission "
            f"of {loaded['uavs']} simulated UAVs stepped at 10 Hz on a 400-node grid, "
            f"{loaded['clients']} WebSocket clients and one REST client polling "
            f"`GET /api/missions/{{id}}` every 50 ms, for {loaded['duration_s']:g} s "
            "(clients and server share the 2 cores).",
            "",
            "| figure | value |",
            "|---|---|",
            f"| engine ticks (rate) | {loaded['ticks']} ({loaded['tick_rate_hz']:.2f} Hz) |",
            f"| stream messages delivered | {loaded['delivered']} |",
            f"| per client min / mean / ticks | {loaded['per_client_min']} / "
            f"{loaded['per_client_mean']:.0f} / {loaded['expected_per_client']} |",
            f"| dropped by the server (slow client queues) | {loaded['server_dropped']} |",
            f"| shortfall vs ticks x clients | {loaded['shortfall']} |",
            f"| API requests | {loaded['api_requests']} |",
            f"| API latency p50 / p99 / max | {loaded['api_p50_ms']:.1f} / "
            f"{loaded['api_p99_ms']:.1f} / {loaded['api_max_ms']:.1f} ms |",
            f"| database size after the run | {loaded['db_bytes'] / 1e6:.1f} MB |",
        ]
    return "\n".join(lines) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=60.0)
    parser.add_argument("--clients", type=int, default=50)
    parser.add_argument("--uavs", type=int, default=20)
    parser.add_argument("--skip-load", action="store_true")
    add_options(parser)
    args = parser.parse_args()
    out = output_dir(parser, args, skipped=["--skip-load"] if args.skip_load else [])
    rows = study()
    loaded = None if args.skip_load else load(args.duration, args.clients, args.uavs)
    print(json.dumps({"study": rows, "load": loaded}))
    write_text(out, "c2.md", report(rows, loaded))


if __name__ == "__main__":
    main()
