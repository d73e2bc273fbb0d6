"""The base of every config section and the limits shared by several sections."""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict

# Longest look-ahead, waypoint zone, detour or slow-down distance, m. The robot is 6 cm
# across and the paper's arena about a metre; a steering distance of more than a few
# metres means nothing (a 1000 m waypoint zone counts every goal as reached at once).
MAX_STEER_M = 5.0
# Longest input age, s (README: "the maximum input ages are capped at 2 s").
MAX_AGE_S = 2.0


class CrossFieldError(ValueError):
    """A combination of keys is wrong: `field` is the dotted key to fix, relative to the
    model that raised it (its section is prefixed when the error is reported)."""

    def __init__(self, field: str, message: str) -> None:
        self.field = field
        super().__init__(message)


class Section(BaseModel):
    """Base of every config section: unknown keys are errors, values are immutable."""

    # NaN and infinities are never a setting: `gt=0` alone lets `inf` through, and an
    # infinite max age or speed would silently switch a safety off.
    model_config = ConfigDict(
        extra="forbid", frozen=True, validate_default=True, allow_inf_nan=False
    )
