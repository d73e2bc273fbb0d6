"""Field models of the simulated world: what an obstacle or another robot adds at our
sensor, in the sensing robot's body frame, tesla.

`sim.field_model` picks one (`make_field_model`):

- `model` (the default; `auto` is an older name for it): the charge model of
  `virgort.magnetics` behind `TabulatedFieldModel`, a lazily filled, interpolated cache;
- `model_exact`: the same charge model evaluated at every call (tens of µs each);
- `law`: `LawFieldModel`, the paper's eq. (6) toward the nearest surface, a cheap
  approximation kept as an explicit choice.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import ClassVar, Protocol

import numpy as np
from numpy.typing import NDArray

from virgort.config import VirgoConfig
from virgort.magnetics import assembly, obstacles
from virgort.sim.geometry import Box, nearest_point
from virgort.units import UT

__all__ = [
    "FieldModel",
    "LawFieldModel",
    "MagneticsFieldModel",
    "TabulatedFieldModel",
    "Vec3",
    "make_field_model",
]

FloatArray = NDArray[np.float64]
Triple = tuple[float, float, float]
Vec3 = FloatArray | Triple  # (3,) array or tuple, T
MU0_4PI = 1e-7


class FieldModel(Protocol):
    """The magnetic side of the world, all in the body frame of the sensing robot."""

    def self_residual(self) -> FloatArray:
        """The robot's own assembly at its sensor (zero when perfectly built)."""
        ...

    def box(self, rel_xy: tuple[float, float], size_m: float, rel_yaw: float) -> Vec3:
        """ΔB of a steel box whose centre is at `rel_xy` (body frame), turned by rel_yaw."""
        ...

    def wall(self, distance_m: float, alpha: float) -> Vec3:
        """ΔB of an infinite wall at `distance_m` from the sensor, normal bearing alpha."""
        ...

    def robot(self, rel_xy: tuple[float, float], rel_yaw: float) -> Vec3:
        """Field of another robot's assembly centred at rel_xy (body frame)."""
        ...


def _dipole_field(points: FloatArray, pos: FloatArray, moments: FloatArray) -> FloatArray:
    """Sum of point-dipole fields (T) at points (N,3) from dipoles at pos (K,3)."""
    r = points[:, None, :] - pos[None, :, :]
    d = np.linalg.norm(r, axis=2)[..., None]
    rhat = r / d
    mdot = np.sum(moments[None, :, :] * rhat, axis=2)[..., None]
    out: FloatArray = np.sum(MU0_4PI * (3 * mdot * rhat - moments[None, :, :]) / d**3, axis=1)
    return out


class LawFieldModel:
    """The paper's eq. (6) toward the nearest obstacle surface (D from the sensor, cm),
    twice that for walls (the image model of an infinite wall is about twice the finite
    cube's fit), and two opposing point dipoles for a robot's own magnets. A cheap
    approximation of the charge model, chosen with `sim.field_model = "law"`."""

    def __init__(self, cfg: VirgoConfig) -> None:
        self.k = cfg.detector.fit_k_ut_cm3 * UT * 1e-6  # T·m³
        self.n = cfg.detector.fit_n
        m = cfg.magnets
        # Magnet d: 1/2 in square, 1/8 in thick; the law only needs a plausible moment.
        side, thick = 0.0127, 0.003175
        moment = m.br_T * side * side * thick / (4e-7 * math.pi)
        h = (m.separation_m + thick) / 2
        tilt = math.radians(m.misalignment_deg)
        # N faces inward: the top magnet points down, the bottom one up.
        self._pos = np.array([[0.0, 0.0, h], [0.0, 0.0, -h]])
        self._mom = np.array([
            [moment * math.sin(tilt), 0.0, -moment * math.cos(tilt)],
            [0.0, 0.0, moment],
        ])
        self._sensor = np.asarray(m.sensor_offset_m, dtype=float)

    def _law(self, dx: float, dy: float, scale: float) -> FloatArray:
        d = max(math.hypot(dx, dy), 1e-3)
        mag = scale * self.k / d**self.n
        return np.array([mag * dx / d, mag * dy / d, 0.0])

    def self_residual(self) -> FloatArray:
        b: FloatArray = _dipole_field(self._sensor[None, :], self._pos, self._mom)[0]
        return b

    def box(self, rel_xy: tuple[float, float], size_m: float, rel_yaw: float) -> FloatArray:
        qx, qy, _ = nearest_point(Box(rel_xy[0], rel_xy[1], size_m, rel_yaw), 0.0, 0.0)
        return self._law(qx, qy, 1.0)

    def wall(self, distance_m: float, alpha: float) -> FloatArray:
        return self._law(distance_m * math.cos(alpha), distance_m * math.sin(alpha), 2.0)

    def robot(self, rel_xy: tuple[float, float], rel_yaw: float) -> FloatArray:
        c, s = math.cos(rel_yaw), math.sin(rel_yaw)
        rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        pos = self._pos @ rot.T + np.array([rel_xy[0], rel_xy[1], 0.0])
        b: FloatArray = _dipole_field(self._sensor[None, :], pos, self._mom @ rot.T)[0]
        return b


class MagneticsFieldModel:
    """The charge model from `virgort.magnetics` (image charges for steel obstacles),
    evaluated exactly at every call (tens of µs each)."""

    def __init__(self, cfg: VirgoConfig) -> None:
        self.assembly = assembly.SensorAssembly.from_config(cfg.magnets)
        self._sensor = np.asarray(cfg.magnets.sensor_offset_m, dtype=float)

    def self_residual(self) -> FloatArray:
        return np.asarray(self.assembly.field_at_sensor(), dtype=float).reshape(3)

    def box(self, rel_xy: tuple[float, float], size_m: float, rel_yaw: float) -> FloatArray:
        return np.asarray(
            obstacles.box_distortion(self.assembly, rel_xy, size_m, rel_yaw), dtype=float
        )

    def wall(self, distance_m: float, alpha: float) -> FloatArray:
        return np.asarray(
            obstacles.wall_distortion(self.assembly, distance_m, alpha), dtype=float
        )

    def robot(self, rel_xy: tuple[float, float], rel_yaw: float) -> FloatArray:
        return np.asarray(
            obstacles.source_field(self.assembly, rel_xy, rel_yaw, at=self._sensor), dtype=float
        )


def _rotate_z(v: Sequence[float], angle: float) -> Triple:
    c, s = math.cos(angle), math.sin(angle)
    return (c * v[0] - s * v[1], s * v[0] + c * v[1], v[2])


def _triple(v: Vec3) -> Triple:
    return (float(v[0]), float(v[1]), float(v[2]))


# One table: grid index (1-D) or index pair (box) → ΔB there, T.
_Table = dict[int | tuple[int, int], Triple]


class TabulatedFieldModel:
    """A cache in front of an exact model, filled lazily on a grid and interpolated.

    It relies on the assembly being (nearly) symmetric about its vertical axis: turning
    the whole scene about the sensor turns ΔB with it (checked against the charge model:
    under 0.05 % for boxes, walls and robots). So a wall needs a table in distance only,
    a robot in range only, and a box in the sensor's position in the box's own frame.
    Grid steps of 0.5 mm (1-D) and 2 mm (box) keep interpolation errors well under 1 %
    at the shell's 3 cm minimum distance. Tables are shared by every world in the process.
    """

    STEP_1D_M = 0.0005
    STEP_2D_M = 0.002
    _shared: ClassVar[dict[tuple[object, ...], _Table]] = {}

    def __init__(self, exact: FieldModel, key: tuple[object, ...]) -> None:
        self.exact = exact
        self._key = key
        self._residual = exact.self_residual()

    def _table(self, *name: object) -> _Table:
        return self._shared.setdefault((*self._key, *name), {})

    def self_residual(self) -> FloatArray:
        return self._residual

    def _line(self, table: _Table, x: float, fn: Callable[[float], Vec3]) -> Triple:
        f = x / self.STEP_1D_M
        i = math.floor(f)
        a = f - i
        lo = table.get(i)
        if lo is None:
            lo = table[i] = _triple(fn(max(i, 1) * self.STEP_1D_M))
        hi = table.get(i + 1)
        if hi is None:
            hi = table[i + 1] = _triple(fn((i + 1) * self.STEP_1D_M))
        return (lo[0] + a * (hi[0] - lo[0]), lo[1] + a * (hi[1] - lo[1]),
                lo[2] + a * (hi[2] - lo[2]))

    def wall(self, distance_m: float, alpha: float) -> Triple:
        table = self._table("wall")
        return _rotate_z(self._line(table, distance_m, lambda d: self.exact.wall(d, 0.0)), alpha)

    def robot(self, rel_xy: tuple[float, float], rel_yaw: float) -> Triple:
        table = self._table("robot")
        r = math.hypot(rel_xy[0], rel_xy[1])
        base = self._line(table, r, lambda d: self.exact.robot((d, 0.0), 0.0))
        return _rotate_z(base, math.atan2(rel_xy[1], rel_xy[0]))

    def box(self, rel_xy: tuple[float, float], size_m: float, rel_yaw: float) -> Triple:
        table = self._table("box", round(size_m, 6))
        # The sensor in the box's frame (box centre at rel_xy, turned by rel_yaw).
        c, s = math.cos(rel_yaw), math.sin(rel_yaw)
        u, w = -(c * rel_xy[0] + s * rel_xy[1]), -(-s * rel_xy[0] + c * rel_xy[1])
        h = self.STEP_2D_M
        fu, fw = u / h, w / h
        i, j = math.floor(fu), math.floor(fw)
        a, b = fu - i, fw - j
        vals: list[Triple] = []
        for key in ((i, j), (i + 1, j), (i, j + 1), (i + 1, j + 1)):
            val = table.get(key)
            if val is None:
                pu, pw = key[0] * h, key[1] * h
                half = size_m / 2
                if abs(pu) <= half and abs(pw) <= half:
                    # Only reached in contact; a node inside the steel moves to its face.
                    if abs(pu) >= abs(pw):
                        pu = math.copysign(half + 1e-4, pu)
                    else:
                        pw = math.copysign(half + 1e-4, pw)
                val = table[key] = _triple(self.exact.box((-pu, -pw), size_m, 0.0))
            vals.append(val)
        w00, w10, w01, w11 = (1 - a) * (1 - b), a * (1 - b), (1 - a) * b, a * b
        v0, v1, v2, v3 = vals
        body = tuple(w00 * v0[k] + w10 * v1[k] + w01 * v2[k] + w11 * v3[k] for k in range(3))
        return _rotate_z(body, rel_yaw)


def make_field_model(cfg: VirgoConfig) -> FieldModel:
    """The field model `sim.field_model` names (module docstring); `auto` is `model`."""
    choice = cfg.sim.field_model
    if choice == "law":
        return LawFieldModel(cfg)
    exact = MagneticsFieldModel(cfg)
    if choice == "model_exact":
        return exact
    return TabulatedFieldModel(exact, ("model", cfg.magnets.model_dump_json()))
