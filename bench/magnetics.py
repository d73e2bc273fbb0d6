"""Benchmark of the magnetics library: the full design sweep, one plant-style
obstacle evaluation, and magpylib's time on the same points (magpylib: bench only).

`run(quick)` returns a dict of figures; `python -m bench` gathers these.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from virgort.magnetics import design, obstacles
from virgort.magnetics.assembly import SensorAssembly
from virgort.magnetics.catalog import CATALOG


def _best_of(fn: Callable[[], object], repeat: int) -> float:
    best = math.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def run(quick: bool) -> dict[str, Any]:
    """Time the 4 magnets × 101 separations × 15 distances × 19 angles sweep, single
    wall/box evaluations, and magpylib on (a subset of) the sweep's points."""
    mags = [CATALOG[n] for n in "abcd"]
    seps, dists, angs = (design.DEFAULT_SEPARATIONS_M, design.DEFAULT_DISTANCES_M,
                         design.DEFAULT_ANGLES_RAD)
    n_eval = len(mags) * len(seps) * len(dists) * len(angs)
    sweep_s = _best_of(lambda: design.wall_sweep(mags, seps, dists, angs), 1 if quick else 3)
    asm = SensorAssembly(CATALOG["d"], 0.04)
    reps = 500 if quick else 5000
    wall_us = _best_of(lambda: [obstacles.wall_distortion(asm, 0.05, 0.3) for _ in range(reps)],
                       3) / reps * 1e6
    box_us = _best_of(lambda: [obstacles.box_distortion(asm, (0.09, 0.01), 0.08, 0.1)
                               for _ in range(reps)], 3) / reps * 1e6
    out: dict[str, Any] = {
        "sweep_evaluations": n_eval,
        "sweep_s": sweep_s,
        "sweep_us_per_evaluation": sweep_s / n_eval * 1e6,
        "wall_distortion_us": wall_us,
        "box_distortion_us": box_us,
    }
    try:
        import magpylib
    except ImportError:
        out["magpylib"] = "not installed"
        return out
    # The same points: the wall shortcut evaluates one magnet at 2D·n per grid point.
    n_sub = 2000 if quick else 20000
    rng = np.random.default_rng(0)
    m = mags[3]
    d = rng.choice(dists, n_sub)
    a = rng.choice(angs, n_sub)
    pts = np.stack([2 * d * np.cos(a), 2 * d * np.sin(a), np.full(n_sub, 0.02 + m.H_m / 2)], -1)
    cub = magpylib.magnet.Cuboid(polarization=(0, 0, 1.32), dimension=m.dims_m)
    t_mp = _best_of(lambda: cub.getB(pts), 3)
    from virgort.magnetics.charge_model import prism_field

    t_ours = _best_of(lambda: prism_field(pts, (0, 0, 0), m.dims_m, 1.32), 3)
    out.update(
        magpylib_points=n_sub,
        magpylib_s=t_mp,
        ours_same_points_s=t_ours,
        magpylib_full_sweep_estimate_s=t_mp / n_sub * n_eval,
        max_rel_diff=float(np.max(np.linalg.norm(cub.getB(pts) - prism_field(
            pts, (0, 0, 0), m.dims_m, 1.32), axis=1) / np.linalg.norm(cub.getB(pts), axis=1))),
    )
    return out


if __name__ == "__main__":
    import json

    print(json.dumps(run(quick=False), indent=2))
