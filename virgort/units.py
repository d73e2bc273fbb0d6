"""Unit constants for the edges: multiply a value in the named unit by its constant to get
SI (`threshold_ut * UT` is tesla), divide to leave SI (`b / UT` is µT). Inside, virgort is
SI throughout; these exist so that every module converts with the same names.
"""

from __future__ import annotations

__all__ = ["CM", "UT"]

UT = 1e-6  # tesla per microtesla
CM = 1e-2  # metre per centimetre
