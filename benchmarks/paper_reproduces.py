"""Does a fresh paper run reproduce the committed tables (docs/paper-experiment)?

    swarmsearch experiment paper --runs 100 --algorithms cv-opt,cv-ax,gb,dp -o RUN --no-plots
    python benchmarks/paper_reproduces.py RUN

Compares every summary.csv cell of the four heuristics but run times (which vary), and
every cell of the report's tables, with the committed ones; prints what differs and by
how much (swarm stops at a time limit, so its rows depend on the machine: left out).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import pandas as pd

COMMITTED = Path(__file__).resolve().parents[1] / "docs" / "paper-experiment"
KEY = ["network", "uavs", "algorithm"]


def table_cells(path: Path) -> dict[tuple[str, str, str], str]:
    """Every cell of the markdown tables: (section, row label, column) -> text."""
    out: dict[tuple[str, str, str], str] = {}
    title, head = "", None
    for line in path.read_text().splitlines():
        if line.startswith("#"):
            title, head = line, None
        elif not line.startswith("|"):
            head = None
        elif set(line) <= set("|-: "):
            continue
        else:
            cells = [c.strip() for c in line.strip("|").split("|")]
            if head is None:
                head = cells
            else:
                out |= {(title, cells[0], h): c for h, c in zip(head[1:], cells[1:], strict=False)}
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run", type=Path, help="the output folder of the fresh run")
    args = ap.parse_args()
    old = pd.read_csv(COMMITTED / "summary.csv")
    new = pd.read_csv(args.run / "summary.csv")
    algorithms = sorted(set(new["algorithm"]) - {"swarm"})
    old = old[old["algorithm"].isin(algorithms)].set_index(KEY).sort_index()
    new = new[new["algorithm"].isin(algorithms)].set_index(KEY).sort_index()
    if list(old.index) != list(new.index):
        print("the runs have different rows", file=sys.stderr)
        return 1
    same = differ = 0
    for column in (c for c in old.columns if not c.startswith("runtime")):
        a, b = old[column].to_numpy(float), new[column].to_numpy(float)
        equal = (a == b) | (np.isnan(a) & np.isnan(b))
        same, differ = same + int(equal.sum()), differ + int((~equal).sum())
        if not equal.all():
            rel = np.max(np.abs(a[~equal] - b[~equal]) / np.abs(a[~equal]))
            print(
                f"summary.csv {column}: {(~equal).sum()} cells differ, at most {rel:.2g} relative"
            )
    print(f"summary.csv: {same} cells identical, {differ} different ({', '.join(algorithms)})")
    committed, fresh = table_cells(COMMITTED / "report.md"), table_cells(args.run / "report.md")
    cells = [k for k in fresh if k in committed and "run time" not in k[0] and k[2] in algorithms]
    changed = [k for k in cells if committed[k] != fresh[k]]
    for k in changed:
        print(f"report.md {k}: {committed[k]!r} -> {fresh[k]!r}")
    print(f"report.md tables: {len(cells) - len(changed)} of {len(cells)} cells identical")
    return 0 if not changed else 1


if __name__ == "__main__":
    sys.exit(main())
