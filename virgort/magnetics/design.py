"""Design study of the sensor assembly (paper sections 2.2 and 3): the distortion an
infinite wall causes over a grid of magnets × separations × distances × angles, the
objective (4), and the best separation per magnet.

`virgort design evaluate|optimize` and bench/magnetics.py call these; pure numpy.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from virgort.magnetics.catalog import DEFAULT_BR_T, MagnetSpec
from virgort.magnetics.charge_model import FloatArray, prism_field_local

DEFAULT_DISTANCES_M = tuple(np.round(np.arange(3.0, 10.0 + 1e-9, 0.5) * 0.01, 6))
DEFAULT_SEPARATIONS_M = tuple(np.round(np.arange(1.0, 11.0 + 1e-9, 0.1) * 0.01, 6))
DEFAULT_ANGLES_RAD = tuple(np.radians(np.arange(-45.0, 45.0 + 1e-9, 5.0)))


def wall_sweep(
    magnets: Sequence[MagnetSpec],
    separations_m: Sequence[float] | FloatArray,
    distances_m: Sequence[float],
    alphas_rad: Sequence[float],
    br_T: float = DEFAULT_BR_T,
) -> FloatArray:
    """|ΔB| (T), shape (magnets, separations, distances, angles), of the ideal assembly
    (sensor at the midpoint, no tilt) facing an infinite wall at perpendicular distance
    D and bearing α.

    Uses the mirror identity of `obstacles.wall_distortion`: the image field at the
    sensor has the magnitude of the assembly's own field at the mirror point 2D·n.
    """
    half = np.array([[0.5 * m.L_m, 0.5 * m.L_m, 0.5 * m.H_m] for m in magnets])  # (M, 3)
    h = np.array([m.H_m for m in magnets])
    w = np.asarray(separations_m, dtype=float)
    d = np.asarray(distances_m, dtype=float)
    a = np.asarray(alphas_rad, dtype=float)
    z0 = 0.5 * (w[None, :] + h[:, None])  # (M, W) magnet centre heights
    px = (2.0 * d[:, None] * np.cos(a)[None, :])[None, None, :, :]  # (1, 1, D, A)
    py = (2.0 * d[:, None] * np.sin(a)[None, :])[None, None, :, :]
    # Only the bottom magnet (+z polarised at −z0): the top one is its mirror image in the
    # midplane (charges keep their sign), so on the midplane its horizontal field is the
    # same and its vertical field cancels; |ΔB| = 2·|B_horizontal of one magnet|.
    shape = np.broadcast_shapes((*z0.shape, 1, 1), px.shape)
    pz = np.broadcast_to(z0[:, :, None, None], shape)
    pts = np.stack(np.broadcast_arrays(px, py, pz), axis=-1)
    b = prism_field_local(pts, half[:, None, None, None, :], br_T)
    return 2.0 * np.hypot(b[..., 0], b[..., 1])


@dataclass(frozen=True)
class Evaluation:
    """One magnet at one separation over the distance × angle grid."""

    magnet: str
    separation_m: float
    objective_ut_cm: float  # Σ_D D·mean_α|ΔB| (D in cm, |ΔB| in µT): objective (4)
    sum_abs_db_ut: float  # Σ_D mean_α|ΔB|, µT

    def to_json(self) -> dict[str, float | str]:
        return {
            "magnet": self.magnet,
            "separation_cm": round(self.separation_m * 100.0, 6),
            "objective": self.objective_ut_cm,
            "objective_unit": "uT*cm",
            "sum_abs_dB_uT": self.sum_abs_db_ut,
        }


def objectives(
    sweep: FloatArray, distances_m: Sequence[float]
) -> tuple[FloatArray, FloatArray]:
    """(objective (4) in µT·cm, Σ|ΔB| in µT) per (magnet, separation) of a sweep.

    Each distance's |ΔB| is averaged over the angles first, so the numbers do not grow
    with the number of angles and equal the paper's single radial line when one angle
    (α = 0) is given.
    """
    mean_ut = sweep.mean(axis=-1) * 1e6  # (M, W, D)
    d_cm = np.asarray(distances_m, dtype=float) * 100.0
    return (mean_ut * d_cm).sum(axis=-1), mean_ut.sum(axis=-1)


def evaluate(
    magnets: Sequence[MagnetSpec],
    separations_m: Sequence[float],
    distances_m: Sequence[float] = DEFAULT_DISTANCES_M,
    alphas_rad: Sequence[float] = DEFAULT_ANGLES_RAD,
    br_T: float = DEFAULT_BR_T,
) -> list[Evaluation]:
    """Objective (4) and Σ|ΔB| for every magnet × separation, magnet-major order."""
    sweep = wall_sweep(magnets, separations_m, distances_m, alphas_rad, br_T)
    obj, plain = objectives(sweep, distances_m)
    return [
        Evaluation(m.name, float(w), float(obj[i, j]), float(plain[i, j]))
        for i, m in enumerate(magnets)
        for j, w in enumerate(separations_m)
    ]


@dataclass(frozen=True)
class Optimum:
    """Best separation of one magnet, plus the best one within the space limit."""

    magnet: str
    best_separation_m: float
    best_objective_ut_cm: float
    constrained_separation_m: float | None
    constrained_objective_ut_cm: float | None

    def to_json(self) -> dict[str, object]:
        def cm(v: float | None) -> float | None:
            return None if v is None else round(v * 100.0, 6)

        return {
            "magnet": self.magnet,
            "best_separation_cm": cm(self.best_separation_m),
            "best_objective": self.best_objective_ut_cm,
            "constrained_separation_cm": cm(self.constrained_separation_m),
            "constrained_objective": self.constrained_objective_ut_cm,
        }


def optimize(
    magnets: Sequence[MagnetSpec],
    separations_m: Sequence[float] = DEFAULT_SEPARATIONS_M,
    distances_m: Sequence[float] = DEFAULT_DISTANCES_M,
    alphas_rad: Sequence[float] = DEFAULT_ANGLES_RAD,
    br_T: float = DEFAULT_BR_T,
    max_separation_m: float | None = None,
) -> tuple[list[Optimum], Optimum | None]:
    """Best separation per magnet over the grid, and the overall best choice with
    W ≤ max_separation_m (None when no grid point fits the limit)."""
    sep = np.asarray(separations_m, dtype=float)
    sweep = wall_sweep(magnets, sep, distances_m, alphas_rad, br_T)
    obj, _ = objectives(sweep, distances_m)
    allowed = sep <= (np.inf if max_separation_m is None else max_separation_m + 1e-12)
    out: list[Optimum] = []
    for i, m in enumerate(magnets):
        j = int(np.argmax(obj[i]))
        cs: float | None
        co: float | None
        if allowed.any():
            masked = np.where(allowed, obj[i], -np.inf)
            k = int(np.argmax(masked))
            cs, co = float(sep[k]), float(obj[i, k])
        else:
            cs = co = None
        out.append(Optimum(m.name, float(sep[j]), float(obj[i, j]), cs, co))
    fits = [o for o in out if o.constrained_objective_ut_cm is not None]
    best = max(fits, key=lambda o: o.constrained_objective_ut_cm or 0.0) if fits else None
    return out, best
