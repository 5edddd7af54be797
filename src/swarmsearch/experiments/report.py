"""From the raw table to ``summary.csv``, the figures and ``report.md``."""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from swarmsearch.atomic import write_text_atomic
from swarmsearch.experiments.runner import RAW, TIMING_COLUMNS
from swarmsearch.experiments.scenario import (
    Experiment,
    build_instance,
    is_paper_setup,
    planner_rng,
)
from swarmsearch.planners import available_planners, plan

if TYPE_CHECKING:
    import pandas as pd

logger = logging.getLogger("swarmsearch")

SUMMARY = "summary.csv"
REPORT = "report.md"

#: The paper's published mean coverage with 5 UAVs (network -> algorithm -> fraction).
PAPER_COVERAGE: dict[str, dict[str, float]] = {
    "grid": {"gb": 1.00, "cv-opt": 0.86, "cv-ax": 0.84, "dp": 0.97},
    "random": {"gb": 1.00, "cv-opt": 0.63, "cv-ax": 0.63, "dp": 0.95},
}
PAPER_FLEET = 5

#: The paper's Fig. 7c/7d finding: the point where DP's battery drops below 30 % (25 %)
#: lies about half as far from s as GB's. We count it reproduced where our ratio
#: DP / GB is within :data:`LOW_BATTERY_TOLERANCE` of :data:`LOW_BATTERY_RATIO`.
LOW_BATTERY_RATIO = 0.5
LOW_BATTERY_TOLERANCE = 0.1
#: Gaps in coverage (percentage points / 100) listed as divergences.
COVERAGE_GAP = 0.02

#: Summary statistics: (output column, raw column, statistic).
_STATS = (
    ("coverage_mean", "coverage", "mean"),
    ("coverage_std", "coverage", "std"),
    ("coverage_min", "coverage", "min"),
    ("coverage_median", "coverage", "median"),
    ("coverage_max", "coverage", "max"),
    ("runtime_mean_s", "runtime_s", "mean"),
    ("runtime_max_s", "runtime_s", "max"),
    ("flight_total_mean_s", "flight_total_s", "mean"),
    ("flight_mean_mean_s", "flight_mean_s", "mean"),
    ("flight_max_mean_s", "flight_max_s", "mean"),
    ("budget_used_mean", "budget_used", "mean"),
    ("mean_node_distance_mean_m", "mean_node_distance_m", "mean"),
    ("battery30_distance_mean_m", "battery30_distance_m", "mean"),
    ("battery30_reached", "battery30_reached", "mean"),
    ("battery25_distance_mean_m", "battery25_distance_m", "mean"),
    ("battery25_reached", "battery25_reached", "mean"),
    ("feasible_share", "feasible", "mean"),
)


def load_raw(outdir: Path) -> pd.DataFrame:
    """The raw table of ``outdir``."""
    import pandas as pd

    raw = pd.read_csv(outdir / RAW, keep_default_na=False, na_values=["nan", ""])
    raw["feasible"] = raw["feasible"].astype(str).str.lower() == "true"
    return raw


def summarise(raw: pd.DataFrame, exp: Experiment) -> pd.DataFrame:
    """One row per (network, fleet size, algorithm) in experiment order.

    Means skip NaN (a battery threshold never reached); ``batteryXX_reached`` is the
    share of plans in which at least one UAV reached the threshold.
    """
    import pandas as pd

    data = raw.copy()
    data["budget_used"] = data["flight_total_s"] / data["budget_total_s"]
    for q in ("30", "25"):
        data[f"battery{q}_reached"] = np.isfinite(data[f"battery{q}_distance_m"]).astype(float)
    data["feasible"] = data["feasible"].astype(float)
    rows = []
    for net in exp.networks:
        for k in exp.fleets:
            for alg in exp.algorithms:
                part = data[
                    (data["network"] == net.name) & (data["uavs"] == k) & (data["algorithm"] == alg)
                ]
                row: dict[str, Any] = {"network": net.name, "uavs": k, "algorithm": alg}
                row["runs"] = len(part)
                for out, col, stat in _STATS:
                    row[out] = getattr(part[col], stat)() if len(part) else math.nan
                rows.append(row)
    return pd.DataFrame(rows)


# -- markdown ------------------------------------------------------------------------------------
def _table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines)


def _fmt(value: float, spec: str, scale: float = 1.0) -> str:
    return "–" if value is None or not math.isfinite(value) else format(value * scale, spec)


def _pivot(summary: pd.DataFrame, exp: Experiment, column: str, spec: str, scale: float) -> str:
    rows = []
    for net in exp.networks:
        for k in exp.fleets:
            cells = [net.name, str(k)]
            for alg in exp.algorithms:
                sel = summary[
                    (summary["network"] == net.name)
                    & (summary["uavs"] == k)
                    & (summary["algorithm"] == alg)
                ]
                cells.append(_fmt(float(sel[column].iloc[0]), spec, scale))
            rows.append(cells)
    return _table(["network", "UAVs", *exp.algorithms], rows)


def paper_comparison(summary: pd.DataFrame) -> list[dict[str, Any]]:
    """Our mean coverage with 5 UAVs beside the paper's, per network and algorithm."""
    out = []
    for net, published in PAPER_COVERAGE.items():
        for alg, theirs in published.items():
            sel = summary[
                (summary["network"] == net)
                & (summary["uavs"] == PAPER_FLEET)
                & (summary["algorithm"] == alg)
            ]
            if sel.empty or not sel["runs"].iloc[0]:
                continue
            ours = float(sel["coverage_mean"].iloc[0])
            std = float(sel["coverage_std"].iloc[0])
            out.append(
                {"network": net, "algorithm": alg, "ours": ours, "std": std, "paper": theirs}
            )
    return out


def _cell(summary: pd.DataFrame, net: str, k: int, alg: str, column: str) -> float:
    sel = summary[
        (summary["network"] == net) & (summary["uavs"] == k) & (summary["algorithm"] == alg)
    ]
    if sel.empty or not sel["runs"].iloc[0]:
        return math.nan
    return float(sel[column].iloc[0])


def low_battery_comparison(summary: pd.DataFrame) -> list[dict[str, Any]]:
    """Our DP / GB ratio of the low-battery distances (Fig. 7c, 7d) beside the paper's ~0.5.

    One row per (network, fleet size, threshold) where both GB and DP reached it.
    """
    out = []
    nets = list(dict.fromkeys(summary["network"]))
    fleets = sorted(set(int(k) for k in summary["uavs"]))
    for q in ("30", "25"):
        for net in nets:
            for k in fleets:
                column = f"battery{q}_distance_mean_m"
                gb, dp = (_cell(summary, net, k, alg, column) for alg in ("gb", "dp"))
                if not (math.isfinite(gb) and math.isfinite(dp) and gb > 0):
                    continue
                ratio = dp / gb
                out.append(
                    {
                        "threshold": int(q),
                        "network": net,
                        "uavs": k,
                        "gb": gb,
                        "dp": dp,
                        "ratio": ratio,
                        "reproduced": abs(ratio - LOW_BATTERY_RATIO) <= LOW_BATTERY_TOLERANCE,
                    }
                )
    return out


def divergences(summary: pd.DataFrame, exp: Experiment) -> list[str]:
    """Every divergence from the paper that this experiment measures, as Markdown bullets.

    Written from the numbers: Fig. 6 coverage gaps of :data:`COVERAGE_GAP` or more, each
    set against the standard error of our mean and against the source's share of the
    coverage; the Fig. 7c/7d low-battery finding; and which panels have nothing published
    to compare with.
    """
    lines = []
    sizes = {n.name: n.size for n in exp.networks}
    for c in paper_comparison(summary):
        gap = c["ours"] - c["paper"]
        if abs(gap) < COVERAGE_GAP:
            continue
        runs = _cell(summary, c["network"], PAPER_FLEET, c["algorithm"], "runs")
        sem = c["std"] / math.sqrt(runs) if runs > 1 and math.isfinite(c["std"]) else math.nan
        noise = (
            f"{abs(gap) / sem:.0f} standard errors of our mean ({100 * sem:.2f} pp)"
            if math.isfinite(sem) and sem > 0
            else "our draws do not vary (sd 0)"
        )
        source = 1.0 / sizes[c["network"]] if sizes.get(c["network"]) else math.nan
        lines.append(
            f"- **Fig. 6, {c['network']}, {c['algorithm']}, {PAPER_FLEET} UAVs: not "
            f"reproduced.** Ours {c['ours']:.1%}, the paper {c['paper']:.0%} "
            f"({100 * gap:+.1f} pp, {'above' if gap > 0 else 'below'} it): {noise}, so not "
            f"sampling noise; counting the source as visited adds only "
            f"{100 * source:.2f} pp."
        )
    for net in PAPER_COVERAGE:
        ours = [c for c in paper_comparison(summary) if c["network"] == net]
        mine = [c["algorithm"] for c in sorted(ours, key=lambda c: -c["ours"])]
        theirs = [a for a, _ in sorted(PAPER_COVERAGE[net].items(), key=lambda kv: -kv[1])]
        theirs = [a for a in theirs if a in mine]
        if mine and mine != theirs:
            lines.append(
                f"- **Fig. 6, {net}: a different ranking.** Ours by mean coverage: "
                + " > ".join(f"{c['algorithm']} ({c['ours']:.1%})" for c in
                             sorted(ours, key=lambda c: -c["ours"]))
                + "; the paper's: "
                + " > ".join(f"{a} ({PAPER_COVERAGE[net][a]:.0%})" for a in theirs)
                + " (equal values in the paper's order)."
            )  # fmt: skip
    battery = low_battery_comparison(summary)
    if battery:
        held = [b for b in battery if b["reproduced"]]
        low, high = (
            LOW_BATTERY_RATIO - LOW_BATTERY_TOLERANCE,
            LOW_BATTERY_RATIO + LOW_BATTERY_TOLERANCE,
        )
        verdict = "reproduced" if len(held) == len(battery) else "NOT reproduced"
        where = [b for b in battery if b["uavs"] == PAPER_FLEET] or battery
        cells = "; ".join(
            f"{b['network']}, {b['uavs']} UAVs, {b['threshold']} %: GB {b['gb']:.0f} m, "
            f"DP {b['dp']:.0f} m (DP/GB {b['ratio']:.2f})"
            for b in where
        )
        lines.append(
            f"- **Fig. 7c/7d, low battery: {verdict}.** The paper finds the point where "
            f"DP's battery drops below 30 % (25 %) about half as far from s as GB's. Ours: "
            f"{cells}. DP/GB is within {low:.1f}–{high:.1f} in {len(held)} of the "
            f"{len(battery)} (network, fleet, threshold) cells measured"
            + (
                f"; DP's point is nearer s than GB's in "
                f"{sum(b['ratio'] < 1 for b in battery)} of them."
                if len(held) < len(battery)
                else "."
            )
        )
    lines.append(
        "- **Fig. 7a (run time) and 7b (mean distance of the tours' nodes):** measured "
        "(tables below) but not compared: this report holds no published number or "
        "finding of the paper for them."
    )
    return lines


def _comparison_section(summary: pd.DataFrame, exp: Experiment) -> list[str]:
    comparison = paper_comparison(summary)
    rows = [
        [
            c["network"],
            c["algorithm"],
            f"{c['ours']:.1%} ± {_fmt(c['std'], '.1%')}",
            f"{c['paper']:.0%}",
            f"{100 * (c['ours'] - c['paper']):+.1f} pp",
        ]
        for c in comparison
    ]
    header = ["network", "algorithm", "ours (mean ± sd)", "paper", "difference"]
    return [
        f"## Coverage with {PAPER_FLEET} UAVs against the paper",
        "",
        _table(header, rows),
        "",
        "## Differences from the paper",
        "",
        "Every divergence this experiment measures, written from the numbers (coverage gaps "
        f"of {100 * COVERAGE_GAP:g} pp or more, rankings, the Fig. 7 low-battery finding):",
        "",
        *(divergences(summary, exp) or ["- none"]),
        "",
    ]


def _timed_note(exp: Experiment) -> str:
    known = available_planners()
    timed = [
        a
        for a in exp.algorithms
        if known[a].time_limit and "iterations" not in exp.options.get(a, {})
    ]
    if not timed:
        return ""
    return (
        f", except the plans of {', '.join(timed)}, which stop at a time limit and so "
        "depend on the machine's speed and load"
    )


#: The report's tables: (title, summary column, number format, scale, explanation).
_SECTIONS = (
    ("Mean coverage (%)", "coverage_mean", ".1f", 100.0, ""),
    ("Minimum coverage over the draws (%)", "coverage_min", ".1f", 100.0, ""),
    ("Mean planner run time (ms) — Fig. 7a", "runtime_mean_s", ".1f", 1000.0, ""),
    ("Share of the total budget flown (%)", "budget_used_mean", ".1f", 100.0, ""),
    (
        "Mean distance from s of the nodes on the tours (m) — Fig. 7b",
        "mean_node_distance_mean_m",
        ".0f",
        1.0,
        "",
    ),
    (
        "Distance from s where the battery first drops below 30 % (m) — Fig. 7c",
        "battery30_distance_mean_m",
        ".0f",
        1.0,
        "Per UAV, the first node of its tour reached with battery level "
        "1 − flight time / B(k) < 30 % (its final return to s included, at distance 0); "
        "mean over the UAVs that reach it, then over the draws.",
    ),
    (
        "Distance from s where the battery first drops below 25 % (m) — Fig. 7d",
        "battery25_distance_mean_m",
        ".0f",
        1.0,
        "",
    ),
)


def write_report(
    outdir: Path,
    exp: Experiment,
    summary: pd.DataFrame,
    raw: pd.DataFrame,
    figures: Sequence[Path],
    tours: Sequence[Path],
) -> Path:
    """Write ``report.md``: setup, the paper comparison, generated tables and figures."""
    infeasible = int((~raw["feasible"]).sum())
    nets = ", ".join(
        (
            f"{n.name}: {n.rows} x {n.cols} grid"
            if n.kind == "grid"
            else f"{n.name}: {n.nodes} random nodes"
        )
        + f" over {n.width:g} m x {n.height:g} m"
        for n in exp.networks
    )
    lines = [
        f"# Experiment `{exp.name}`",
        "",
        f"- Networks: {nets}; source at the corner (0, 0)"
        + (
            "; a fresh random network per draw"
            if any(n.kind == "random" for n in exp.networks)
            else ""
        ),
        f"- Fleets: {', '.join(map(str, exp.fleets))} UAVs at {exp.speed:g} m/s; "
        f"budgets B(k) ~ U[{exp.budget_min:g}, {exp.budget_max:g}] min",
        f"- {exp.runs} Monte Carlo draws per (network, fleet), seed {exp.seed}; "
        f"{len(raw)} plans, {infeasible} infeasible",
        f"- Algorithms: {', '.join(exp.algorithms)}"
        + (f" (time limit {exp.time_limit:g} s)" if exp.time_limit is not None else ""),
        "- Coverage counts the source as a visited node, as `Plan.coverage` does.",
        "",
    ]
    if is_paper_setup(exp):
        lines += _comparison_section(summary, exp)
    for title, column, fmt, scale, note in _SECTIONS:
        lines += [f"## {title}", ""] + ([note, ""] if note else [])
        lines += [_pivot(summary, exp, column, fmt, scale), ""]
    lines += [
        "## Figures",
        "",
        *[f"![{p.stem}]({p.name})" for p in figures if p.suffix == ".png"],
        "",
        "Example tours (draw 0):",
        "",
        *[f"![{p.stem}]({p.name})" for p in tours],
        "",
        f"Raw data: `{RAW}` (one row per plan), summary: `{SUMMARY}`. "
        f"Column {', '.join(TIMING_COLUMNS)} varies between runs; everything else is "
        "reproducible" + _timed_note(exp) + ".",
        "",
    ]
    return write_text_atomic(outdir / REPORT, "\n".join(lines))


def save_tour_examples(outdir: Path, exp: Experiment, draw: int = 0) -> list[Path]:
    """Plot draw ``draw`` of each network with every algorithm (like the paper's Figs. 3-5)."""
    from swarmsearch.plotting import save_plan_figure

    k = PAPER_FLEET if PAPER_FLEET in exp.fleets else sorted(exp.fleets)[len(exp.fleets) // 2]
    known = available_planners()
    written = []
    for j, net in enumerate(exp.networks):
        inst = build_instance(exp, j, draw, k)
        for alg in exp.algorithms:
            limit = exp.time_limit if known[alg].time_limit else None
            rng = planner_rng(exp, j, draw, k)
            result = plan(inst, alg, rng=rng, time_limit=limit, **exp.options.get(alg, {}))
            path = outdir / f"tours-{net.name}-{k}uavs-{alg}.png"
            save_plan_figure(
                result,
                str(path),
                title=f"{alg}, {net.name} network, {k} UAVs (draw {draw}): "
                f"coverage {result.coverage:.1%}",
            )
            written.append(path)
    return written


def write_outputs(
    outdir: Path, exp: Experiment, *, tours: bool = True, plots: bool = True
) -> dict[str, Any]:
    """Summary, figures, example tours and report from the raw table of ``outdir``
    (``plots=False``: no figures and no example tours)."""
    from swarmsearch.plotting import save_experiment_figures

    raw = load_raw(outdir)
    summary = summarise(raw, exp)
    write_text_atomic(outdir / SUMMARY, summary.to_csv(index=False))
    figures = save_experiment_figures(raw, outdir, algorithms=exp.algorithms) if plots else []
    examples = save_tour_examples(outdir, exp) if tours and plots else []
    report = write_report(outdir, exp, summary, raw, figures, examples)
    return {"raw": raw, "summary": summary, "figures": figures, "tours": examples, "report": report}
