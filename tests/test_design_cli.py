"""`virgort design` through a subprocess: JSON shapes and exit code 2 on bad input."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest


def _run(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "virgort", "design", *args],
        capture_output=True, text=True, timeout=120, check=False,
    )


def test_catalog_json_shape() -> None:
    """`design catalog --json` lists Table 1's magnets with the documented fields."""
    r = _run("catalog", "--json")
    assert r.returncode == 0, r.stderr
    rows = {row["name"]: row for row in json.loads(r.stdout)}
    assert {"a", "b", "c", "d"} <= set(rows)
    assert set(rows["d"]) >= {"L_cm", "H_cm", "volume_cm3", "aspect_ratio", "surface_field_T"}
    assert rows["d"]["surface_field_T"] == pytest.approx(0.2704, rel=1e-3)


def test_evaluate_json_shape() -> None:
    """`design evaluate` returns one row per magnet × separation with both sums."""
    r = _run("evaluate", "--magnet", "a", "--magnet", "b", "--separation-cm", "2,4,6", "--json")
    assert r.returncode == 0, r.stderr
    rows = json.loads(r.stdout)
    assert [(x["magnet"], x["separation_cm"]) for x in rows] == [
        (m, w) for m in "ab" for w in (2.0, 4.0, 6.0)
    ]
    assert all(x["objective"] > x["sum_abs_dB_uT"] > 0 for x in rows)


def test_optimize_and_calibrate_json(tmp_path) -> None:
    """optimize honours the space limit; calibrate reports per-angle rows, k, n and a PNG."""
    r = _run("optimize", "--magnet", "c", "--magnet", "d", "--max-separation-cm", "4", "--json")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert out["best"]["separation_cm"] <= 4.0
    assert all(6.5 <= m["best_separation_cm"] <= 9.0 for m in out["magnets"])
    png = tmp_path / "cal.png"
    r = _run("calibrate", "--json", "--plot", str(png))
    assert r.returncode == 0, r.stderr
    cal = json.loads(r.stdout)
    assert [a["designed_deg"] for a in cal["angles"]] == [-45, -20, 0, 20, 45]
    assert cal["max_error_deg"] <= 3.2 and cal["k"] > 0 and cal["n"] > 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize(
    ("args", "option"),
    [
        (("evaluate", "--magnet", "zz", "--separation-cm", "2"), "--magnet"),
        (("evaluate", "--magnet", "a", "--separation-cm", "2:x"), "--separation-cm"),
        (("evaluate", "--magnet", "a", "--separation-cm", "2", "--distance-cm", "5:3:1"),
         "--distance-cm"),
        (("optimize", "--max-separation-cm", "-1"), "--max-separation-cm"),
        (("catalog", "--catalog", "/nonexistent.toml"), "/nonexistent.toml"),
    ],
)
def test_bad_input_exits_2_naming_option(args, option) -> None:
    """Bad input exits with code 2 and an error naming the option (or file)."""
    r = _run(*args)
    assert r.returncode == 2
    assert option in r.stderr
