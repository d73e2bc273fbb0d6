"""Figures of runs and recordings: `view` (what to draw, as data), `draw` (matplotlib)."""
