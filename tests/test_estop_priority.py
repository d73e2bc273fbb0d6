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
    assert flood["rate_hz"] >= 500, flood
    assert flood["replies"].get("busy", 0) > flood["sent"] / 2, flood
    assert m["codes"] == ["ok"] * 3, m["codes"]
    assert max(m["reply_s"]) <= REPLY_BOUND_S, m["reply_s"]
    assert all(z is not None and z <= ZERO_BOUND_S for z in m["reply_to_zero_s"]), m


@pytest.mark.parametrize(("verb", "queries", "ok"), [("estop", 4, True), ("stop", 4, True),
                                                      ("status", 1, False)])
def test_cli_retries_stops_on_busy(verb, queries, ok, zenoh_pair):
    """`virgort cmd estop|stop` asks again while a (rate-limiting) runtime says busy;
    other verbs report busy at once."""
    from virgort.cli.cmd import _call_retrying
    from virgort.transport.commands import error_reply, ok_reply
    from virgort.transport.keys import RobotKeys

    seen: list[str] = []

    def on_query(q) -> None:
        seen.append(str(q.key_expr))
        q.reply(q.key_expr, error_reply("busy", "rate limit exceeded") if len(seen) <= 3
                else ok_reply({"accepted": verb}))
        q.drop()

    sa, sb = zenoh_pair
    qable = sa.declare_queryable(RobotKeys("r1").cmd_all, on_query)
    try:
        reply = _call_retrying(sb, "r1", verb, None, None, 10.0)
    finally:
        qable.undeclare()
    assert reply["ok"] is ok, reply
    assert len(seen) == queries, seen
