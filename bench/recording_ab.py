"""Recording cost of several source trees in one run (not part of `python -m bench`):
`python -m bench.recording_ab --reps N --json F TREE [TREE ...]`, each TREE a copy of
the sources (`git archive REV | tar -x -C TREE`). For each repetition and tree in turn,
`bench.recording.one` plain and with `run --record`, the children importing virgort
from that tree; per tree, the cost pair by pair (record minus plain, % of a core), the
drivetrain p99 and each task's work per cycle p50. Alternating in one run is what makes
two versions comparable on a machine others share.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import tempfile
from pathlib import Path
from typing import Any

from bench.recording import one


def _med(xs: list[float]) -> float:
    return round(statistics.median(xs), 4)


def summary(rows: list[dict[str, Any]], tree: str) -> dict[str, Any]:
    mine = [r for r in rows if r["tree"] == tree]
    plain = [r for r in mine if r["way"] == "plain"]
    rec = [r for r in mine if r["way"] == "run_record"]
    pairs = [100 * (b["runtime_cpu"] - a["runtime_cpu"]) for a, b in zip(plain, rec, strict=False)]
    out: dict[str, Any] = {"cost_pairs_pct": [round(p, 2) for p in pairs],
                           "cost_median_pct": _med(pairs) if pairs else None}
    for way, rs in (("plain", plain), ("run_record", rec)):
        tasks = sorted({k for r in rs for k in r["exec_p50_ms"]})
        out[way] = {"cpu_pct": _med([100 * r["runtime_cpu"] for r in rs]),
                    "drivetrain_p99_ms": _med([r["drivetrain_p99_ms"] for r in rs]),
                    "exec_p50_ms": {k: _med([r["exec_p50_ms"][k] for r in rs]) for k in tasks}}
    return out


def main() -> None:
    ap = argparse.ArgumentParser(prog="python -m bench.recording_ab")
    ap.add_argument("trees", nargs="+", type=Path)
    ap.add_argument("--reps", type=int, default=3)
    ap.add_argument("--window", type=float, default=20.0)
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    rows: list[dict[str, Any]] = []
    with tempfile.TemporaryDirectory(prefix="virgort-bench-recab-") as d:
        for k in range(args.reps):
            for tree in args.trees:
                os.environ["PYTHONPATH"] = str(tree.resolve())  # (the children's virgort)
                for way in ("plain", "run_record"):
                    row = one(way, args.window, Path(d), k)
                    rows.append({**row, "tree": str(tree), "load": os.getloadavg()[0]})
    res = {"runs": rows, "trees": {str(t): summary(rows, str(t)) for t in args.trees}}
    text = json.dumps(res, indent=1)
    if args.json:
        args.json.write_text(text)
    print(json.dumps(res["trees"], indent=1))


if __name__ == "__main__":
    main()
