"""Start-up of `virgort cmd` (issue 14): the wall time of `virgort cmd --robot r1 status`
against a live runtime (a `virgort router`, `virgort sim` and `virgort run` on a private
loopback port), beside `python -c "import zenoh"` — the least a Python Zenoh tool costs —
measured alternately in the same run; the median of each and their ratio (goal ≤ 3×).

`python -m bench.startup [--runs N] [--tree DIR]` prints the figures as JSON; `--tree`
times the `virgort` of another checkout (e.g. /work/main) against the same runtime.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from bench.procs import NO_SCOUT, BenchError, Fleet, call_retrying
from virgort.transport.session import ZenohSettings, open_session

ROOT = Path(__file__).resolve().parents[1]
GOAL = 3.0


# As installed: Python caches bytecode (pip compiles site-packages, so zenoh's side
# has it anyway); PYTHONDONTWRITEBYTECODE (set in some CI shells) would make every run
# of virgort compile its sources again.
ENV = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}


def _wall(argv: list[str], cwd: Path) -> tuple[float, subprocess.CompletedProcess]:
    t0 = time.perf_counter()
    r = subprocess.run(argv, cwd=cwd, capture_output=True, text=True, timeout=60, env=ENV)
    return time.perf_counter() - t0, r


def _stats(xs: list[float]) -> dict[str, float]:
    return {"median_s": statistics.median(xs), "min_s": min(xs), "max_s": max(xs),
            "n": len(xs)}


def run(quick: bool, runs: int | None = None, tree: Path = ROOT) -> dict[str, Any]:
    n = runs or (10 if quick else 20)
    with Fleet() as fleet:
        fleet.start("router", [sys.executable, "-m", "virgort", "router",
                               "--listen", fleet.hub, *NO_SCOUT])
        for name in ("sim", "run"):
            fleet.start(name, [sys.executable, "-m", "virgort", name, "--robot", "r1",
                               "--listen", "tcp/127.0.0.1:0", "--connect", fleet.hub,
                               *NO_SCOUT])
        with open_session(ZenohSettings(listen=("tcp/127.0.0.1:0",),
                                        connect=(fleet.hub,))) as s:
            call_retrying(s, "r1", "status", timeout=30.0)  # the runtime answers
        cmd = [sys.executable, "-m", "virgort", "cmd", "--robot", "r1",
               "--connect", fleet.hub, "status"]
        zen = [sys.executable, "-c", "import zenoh"]
        t_cmd: list[float] = []
        t_zen: list[float] = []
        for i in range(n + 1):  # alternating; the first pair warms the file cache
            dz, rz = _wall(zen, tree)
            dc, rc = _wall(cmd, tree)
            if rc.returncode != 0 or '"mission"' not in rc.stdout:
                raise BenchError(f"virgort cmd status failed ({rc.returncode}): "
                                 f"{rc.stderr[-500:]}")
            if rz.returncode != 0:
                raise BenchError(f"import zenoh failed: {rz.stderr[-500:]}")
            if i:
                t_cmd.append(dc)
                t_zen.append(dz)
    cs, zs = _stats(t_cmd), _stats(t_zen)
    ratios = [c / z for c, z in zip(t_cmd, t_zen, strict=True)]
    return {"cmd_status": cs, "import_zenoh": zs,
            "ratio": cs["median_s"] / zs["median_s"],
            "ratio_pairs_median": statistics.median(ratios),
            "goal_ratio": GOAL, "tree": str(tree)}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m bench.startup",
                                description=__doc__.splitlines()[0])
    p.add_argument("--runs", type=int, default=20, help="runs of each (alternating)")
    p.add_argument("--tree", type=Path, default=ROOT,
                   help="the checkout whose `python -m virgort` is timed")
    args = p.parse_args(argv)
    if args.runs < 10:
        p.error("--runs: at least 10")
    json.dump(run(False, args.runs, args.tree.resolve()), sys.stdout, indent=1)
    sys.stdout.write("\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
