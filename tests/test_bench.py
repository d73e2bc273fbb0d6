"""Smoke run of `python -m bench --quick`: every section runs and reports numbers."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import pytest

pytestmark = [pytest.mark.slow, pytest.mark.zenoh, pytest.mark.hil]

SECTIONS = ("loop_timing", "stop_latency", "estop_flood", "simulation", "magnetics",
            "codecs", "fleet", "serial", "client_wait")


def _numbers(obj: object) -> list[float]:
    if isinstance(obj, bool):
        return []
    if isinstance(obj, (int, float)):
        return [float(obj)]
    if isinstance(obj, dict):
        return [x for v in obj.values() for x in _numbers(v)]
    if isinstance(obj, list):
        return [x for v in obj for x in _numbers(v)]
    return []


@pytest.mark.timeout(150)
def test_quick_bench_reports_every_section_with_numbers(tmp_path):
    """`python -m bench --quick --json F` exits 0 and F has finite figures in every section."""
    out = tmp_path / "bench.json"
    doc = tmp_path / "performance.md"
    proc = subprocess.run(
        [sys.executable, "-m", "bench", "--quick", "--json", str(out), "--doc", str(doc)],
        capture_output=True, text=True, timeout=140)
    assert proc.returncode == 0, proc.stderr[-3000:]
    res = json.loads(out.read_text())
    for name in SECTIONS:
        assert name in res and "error" not in res[name], (name, res.get(name))
        nums = _numbers(res[name])
        # Every figure is a number (no NaN or infinity leaks out of a section), and most
        # are not zero (one non-zero count must not make a broken section pass).
        assert nums and all(math.isfinite(x) for x in nums), (
            name, [x for x in nums if not math.isfinite(x)][:5])
        assert sum(x != 0 for x in nums) >= len(nums) / 2, (name, nums[:20])
    lt = res["loop_timing"]["tasks"]
    for task in ("sensing", "commander", "controller", "drivetrain"):
        assert math.isfinite(lt[task]["virgort"]["late_p99_ms"])
        assert lt[task]["bare"]["cycles"] > 0
    assert res["stop_latency"]["detections"]["from_completing_sample"]["n"] > 0
    assert res["stop_latency"]["zenoh_round_trip"]["before"]["n"] > 0
    assert "| figure | virgort | limit or peer |" in doc.read_text()
