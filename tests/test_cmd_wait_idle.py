"""`virgort cmd wait-idle` goes through `virgort.client` (issue 14 point 4): it is told of
the mission's end by the runtime's events, and asks for the status a fixed few times —
not again and again. The runtime's own rate limiter counts the queries: it is set so
that a fifth of a second of polling for a few seconds would use it up. Real `virgort sim`
and `virgort run` processes on loopback."""

from __future__ import annotations

import json
import subprocess
import sys
import time

import pytest

from tests.helpers import ROOT, Procs, wait
from virgort.transport import client, codec
from virgort.transport.keys import RobotKeys

pytestmark = [pytest.mark.zenoh]

BURST = 8  # commands the runtime answers in a burst; one more per 20 s after that
LIMIT = ["--set", f"commands.burst={BURST}", "--set", "commands.rate_limit_hz=0.05"]
# Not loaded by wait-idle either (the client's typed records do bring the runtime's
# record modules — virgort.runtime.journal, .status — and virgort.control's types).
HEAVY = ("numpy", "matplotlib", "pydantic", "virgort.config", "virgort.sim",
         "virgort.magnetics", "virgort.harness", "virgort.detector", "virgort.record")


def _imported(stderr: str) -> set[str]:
    return {line.rsplit("|", 1)[1].strip() for line in stderr.splitlines()
            if line.startswith("import time:") and line.count("|") == 2}


def test_wait_idle_returns_on_the_reached_event_without_polling() -> None:
    """goto (1 query) and wait-idle (a bounded 3) leave the runtime's command budget
    unspent: wait-idle exits soon after the mission's `mission_reached` event, and
    status queries afterwards are still answered, not refused as `busy`."""
    p = Procs(run_args=LIMIT)
    try:
        keys = RobotKeys(p.robot)
        with p.session() as s:
            events: list[tuple[float, dict]] = []
            statuses: list[dict] = []
            subs = [
                s.declare_subscriber(keys.events, lambda smp: events.append(
                    (time.monotonic(), codec.decode_event(smp.payload.to_bytes())))),
                s.declare_subscriber(keys.runtime_status, lambda smp: statuses.append(
                    codec.decode_record(smp.payload.to_bytes())))]
            # Ready without a query (each would spend the budget): the published status.
            assert wait(lambda: bool(statuses) and statuses[-1].get("hold") is None
                        and statuses[-1].get("running"), 30), statuses[-1:]
            go = p.cmd("goto", "0.1", "0.0")  # a few seconds of driving
            assert go.returncode == 0, go.stdout + go.stderr
            mission = json.loads(go.stdout)["mission"]
            idle = subprocess.run(
                [sys.executable, "-X", "importtime", "-m", "virgort", "cmd", "--robot",
                 p.robot, "wait-idle", "--mission", str(mission), "--timeout", "40",
                 "--connect", f"tcp/127.0.0.1:{p.port}"],  # (a --set would load the config)
                cwd=ROOT, capture_output=True, text=True, timeout=60)
            exited = time.monotonic()
            assert idle.returncode == 0, idle.stdout + idle.stderr[-3000:]
            mods = _imported(idle.stderr)
            assert "virgort.client.missions" in mods  # Robot.wait's bookkeeping
            assert not [m for m in mods if any(m == h or m.startswith(h + ".")
                                               for h in HEAVY)], sorted(mods)
            out = json.loads(idle.stdout)
            assert out["state"] == "reached" and out["mission"] == mission, out
            assert out["pose"] is not None, out
            reached = [t for t, e in events
                       if e.get("type") == "mission_reached" and e.get("mission") == mission]
            assert reached, [e for _, e in events]
            # (the process's own exit — closing its session — is inside this bound)
            assert exited - reached[0] < 1.5, exited - reached[0]
            # The budget left: BURST - 1 (goto) - 3 (wait-idle) ≥ 3 more.
            after = [client.call(s, p.robot, "status", timeout_s=3.0) for _ in range(3)]
            codes = [r["ok"] or r["error"]["code"] for r in after]
            assert codes == [True] * 3, codes
            for sub in subs:
                sub.undeclare()
    finally:
        p.close()
