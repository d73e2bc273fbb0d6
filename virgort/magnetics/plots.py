"""Figures for the design tool: objective vs separation (Figs. 11–12) and the calibration
study (Figs. 15–17). matplotlib is imported lazily with the Agg backend, so the rest of
`virgort.magnetics` stays numpy-only; only `virgort design --plot` calls these.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from types import ModuleType

import numpy as np

from virgort.magnetics.calibrate import CalibrationResult
from virgort.magnetics.design import Evaluation


def _pyplot() -> ModuleType:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_objective(evals: Sequence[Evaluation], path: str | Path) -> None:
    """Objective (4) against separation W, one line per magnet."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6, 4))
    for name in dict.fromkeys(e.magnet for e in evals):
        pts = [(e.separation_m * 100, e.objective_ut_cm) for e in evals if e.magnet == name]
        xs, ys = zip(*pts, strict=True)
        ax.plot(xs, ys, marker="." if len(xs) < 20 else None, label=f"magnet {name}")
    ax.set_xlabel("separation W (cm)")
    ax.set_ylabel("objective (4), Σ |ΔB|·|R| (µT·cm)")
    ax.legend()
    ax.grid(True, alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot_calibration(result: CalibrationResult, path: str | Path) -> None:
    """Three panels: detected vs designed angle with min/max bars (Fig. 15), |ΔB| vs
    distance with the fitted law (Fig. 16), located obstacle points (Fig. 17)."""
    plt = _pyplot()
    fig, (a1, a2, a3) = plt.subplots(1, 3, figsize=(15, 4.5))
    designed = [a.designed_deg for a in result.angles]
    means = [a.mean_detected_deg for a in result.angles]
    lo = [a.mean_detected_deg - min(a.detected_deg) for a in result.angles]
    hi = [max(a.detected_deg) - a.mean_detected_deg for a in result.angles]
    a1.errorbar(designed, means, yerr=[lo, hi], fmt="o", capsize=4, label="detected")
    a1.plot([-50, 50], [-50, 50], "k--", lw=0.8, label="ideal")
    a1.set_xlabel("designed angle (°)")
    a1.set_ylabel("detected angle (°)")
    a1.legend()
    d_cm = np.asarray(result.setup.distances_m) * 100
    for a in result.angles:
        a2.plot(d_cm, a.magnitude_ut, "o", ms=4, label=f"{a.designed_deg:g}°")
    fine = np.linspace(d_cm.min(), d_cm.max(), 100)
    a2.plot(fine, result.k_ut_cm * fine ** (-result.n), "k-",
            label=f"{result.k_ut_cm:.0f}·D^-{result.n:.2f}")
    a2.set_xlabel("distance D (cm)")
    a2.set_ylabel("|ΔB| (µT)")
    a2.legend(fontsize=8)
    for a in result.angles:
        xs, ys = zip(*a.located_xy_cm, strict=True)
        a3.plot(ys, xs, "o", ms=4, label=f"{a.designed_deg:g}°")
        rad = np.radians(a.designed_deg)
        a3.plot(d_cm * np.sin(rad), d_cm * np.cos(rad), "k:", lw=0.8)
    a3.set_xlabel("y, left (cm)")
    a3.set_ylabel("x, forward (cm)")
    a3.invert_xaxis()  # left is +y: draw it on the left as seen from above
    a3.set_aspect("equal")
    a3.legend(fontsize=8)
    for ax in (a1, a2, a3):
        ax.grid(True, alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
