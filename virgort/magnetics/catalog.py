"""The magnet catalogue: Table 1's magnets a–d, a few commercial square sizes, and
user additions from a TOML file.

The design tool and `SensorAssembly` look magnets up here by name.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from virgort.config import read_toml
from virgort.errors import ConfigError

INCH_M = 0.0254
DEFAULT_BR_T = 1.32  # reproduces Table 1's surface fields (nominal N52 is ~1.45 T)


@dataclass(frozen=True)
class MagnetSpec:
    """A square magnet: side `L_m`, height `H_m` along its magnetisation, metres."""

    name: str
    L_m: float
    H_m: float
    note: str = ""

    @property
    def volume_m3(self) -> float:
        return self.L_m * self.L_m * self.H_m

    @property
    def aspect_ratio(self) -> float:
        """γ = L/H (paper section 2.2)."""
        return self.L_m / self.H_m

    @property
    def dims_m(self) -> tuple[float, float, float]:
        return (self.L_m, self.L_m, self.H_m)

    def surface_field_T(self, br_T: float = DEFAULT_BR_T) -> float:
        """B on the axis at the centre of a pole face of the lone magnet, T.

        Closed form of the charge model on the axis: the near face gives Br/2, the far
        face at distance H takes back (Br/π)·atan(L² / (2H·√(4H² + 2L²))).
        """
        L, H = self.L_m, self.H_m
        far = math.atan(L * L / (2.0 * H * math.sqrt(4.0 * H * H + 2.0 * L * L)))
        return br_T * (0.5 - far / math.pi)

    def to_json(self, br_T: float = DEFAULT_BR_T) -> dict[str, Any]:
        return {
            "name": self.name,
            "L_cm": round(self.L_m * 100.0, 6),
            "H_cm": round(self.H_m * 100.0, 6),
            "volume_cm3": round(self.volume_m3 * 1e6, 6),
            "aspect_ratio": round(self.aspect_ratio, 6),
            "surface_field_T": round(self.surface_field_T(br_T), 6),
            "note": self.note,
        }


def _inch(name: str, l_in: float, h_in: float, note: str) -> MagnetSpec:
    return MagnetSpec(name, l_in * INCH_M, h_in * INCH_M, note)


def _mm(name: str, l_mm: float, h_mm: float, note: str) -> MagnetSpec:
    return MagnetSpec(name, l_mm * 1e-3, h_mm * 1e-3, note)


_BUILTIN = (
    _inch("a", 1 / 4, 1 / 4, "Table 1, 1/4 x 1/4 x 1/4 in"),
    _inch("b", 1 / 2, 1 / 16, "Table 1, 1/2 x 1/2 x 1/16 in"),
    _inch("c", 1 / 4, 1 / 2, "Table 1, 1/4 x 1/4 x 1/2 in"),
    _inch("d", 1 / 2, 1 / 8, "Table 1, 1/2 x 1/2 x 1/8 in (the robot's magnet)"),
    _inch("in-3/8x1/8", 3 / 8, 1 / 8, "commercial 3/8 x 3/8 x 1/8 in"),
    _inch("in-1/2x1/4", 1 / 2, 1 / 4, "commercial 1/2 x 1/2 x 1/4 in"),
    _inch("in-1/4x1/8", 1 / 4, 1 / 8, "commercial 1/4 x 1/4 x 1/8 in"),
    _mm("mm-10x2", 10, 2, "commercial 10 x 10 x 2 mm"),
    _mm("mm-10x5", 10, 5, "commercial 10 x 10 x 5 mm"),
    _mm("mm-12x3", 12, 3, "commercial 12 x 12 x 3 mm"),
    _mm("mm-15x3", 15, 3, "commercial 15 x 15 x 3 mm"),
)

CATALOG: dict[str, MagnetSpec] = {m.name: m for m in _BUILTIN}


class _MagnetEntry(BaseModel):
    """One `[[magnet]]` table of a user catalogue file."""

    model_config = ConfigDict(extra="forbid")

    name: str = Field(pattern=r"^[A-Za-z0-9_./-]{1,40}$", description="Catalogue name.")
    L_cm: float = Field(gt=0, le=20, description="Side of the square, cm.")
    H_cm: float = Field(gt=0, le=20, description="Height along the magnetisation, cm.")
    note: str = Field("", description="Free text.")


class _CatalogFile(BaseModel):
    model_config = ConfigDict(extra="forbid")

    magnet: list[_MagnetEntry] = Field(default_factory=list)


def load_catalog(
    path: str | Path, base: dict[str, MagnetSpec] | None = None
) -> dict[str, MagnetSpec]:
    """The built-in catalogue plus the `[[magnet]]` entries of a TOML file.

    Entries with a built-in name replace it. Raises ConfigError naming the file and the
    field (e.g. `magnet.1.L_cm`).
    """
    data = read_toml(path)
    try:
        parsed = _CatalogFile.model_validate(data)
    except ValidationError as exc:
        first = exc.errors()[0]
        field = ".".join(str(p) for p in first["loc"]) or None
        raise ConfigError(first["msg"], source=str(path), field=field) from exc
    out = dict(CATALOG if base is None else base)
    for e in parsed.magnet:
        out[e.name] = MagnetSpec(e.name, e.L_cm / 100.0, e.H_cm / 100.0, e.note)
    return out


def get_magnet(name: str, catalog: dict[str, MagnetSpec] | None = None) -> MagnetSpec:
    """Look a magnet up by name; ConfigError listing the known names if absent."""
    cat = CATALOG if catalog is None else catalog
    try:
        return cat[name]
    except KeyError as exc:
        known = ", ".join(sorted(cat))
        raise ConfigError(f"unknown magnet {name!r} (known: {known})", field="magnet") from exc
