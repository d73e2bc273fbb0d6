"""A1: an `estop` (and a `stop`) always gets through. Real `virgort sim` and `virgort run`
processes on loopback, the robot driving, a client flooding `status` at ≥ 1000 queries
per second (its own process); each estop must be answered `ok` at once and the wheels
commanded to zero right after. The exact figures are in docs/performance.md
(`python -m bench --only estop_flood`); the bounds here are generous for a loaded machine.
"""

from __future__ import annotations

import pytest

from bench.estop_flood import measure

pytestmark = [pytest.mark.zenoh, pytest.mark.slow]

REPLY_BOUND_S = 0.5  # the requirement is 100 ms; the bench measures it
ZERO_BOUND_S = 0.05  # ≤ 2 drivetrain periods (10 ms each) plus scheduling slack


def test_estop_answered_and_wheels_zero_under_status_flood():
    m = measure(tries=3)
    flood = m["flood"]
    print("estop reply s:", m["reply_s"], "reply→zero s:", m["reply_to_zero_s"],
          "flood:", flood)
    # The flood was real: ≥ 1000 queries/s, and it did exhaust the shared rate limit.
    assert flood["rate_hz"] >= 950, flood
    assert flood["replies"].get("busy", 0) > flood["sent"] / 2, flood
    assert m["codes"] == ["ok"] * 3, m["codes"]
    assert max(m["reply_s"]) <= REPLY_BOUND_S, m["reply_s"]
    assert all(z is not None and z <= ZERO_BOUND_S for z in m["reply_to_zero_s"]), m
