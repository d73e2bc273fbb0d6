"""`RuntimePublisher` in its own module (issue 11, M2): an async context manager whose
stamps and pacing come from an injected clock, so it runs on the virtual loop; and
`publishing(hz)` ends with one last status. A real Zenoh session on loopback."""

from __future__ import annotations

import asyncio
import threading
import time

import pytest

from virgort.runtime.clock import LoopClock, run_virtual
from virgort.transport import codec
from virgort.transport.keys import RobotKeys
from virgort.transport.publisher import RuntimePublisher
from virgort.transport.session import free_tcp_port, loopback_pair, open_session

pytestmark = [pytest.mark.zenoh]


class Target:
    def __init__(self) -> None:
        self.running = True

    def status(self) -> dict[str, object]:
        return {"running": self.running, "age": float("inf")}


def test_status_on_the_virtual_clock_with_a_last_word() -> None:
    """10 Hz for 1 virtual second: stamps on the virtual grid (no wall time passes), then
    the last status (running false) when the block ends."""
    zc, _ = loopback_pair(free_tcp_port())
    got: list[dict[str, object]] = []
    lock = threading.Lock()
    with open_session(zc) as session:
        def on_sample(sample: object) -> None:
            rec = codec.decode_record(sample.payload.to_bytes())  # type: ignore[attr-defined]
            with lock:
                got.append(rec)

        sub = session.declare_subscriber(RobotKeys("r1").runtime_status, on_sample)
        target = Target()

        async def main() -> float:
            clock = LoopClock()
            t0 = clock.now()
            async with RuntimePublisher(session, "r1", target, clock) as pub, \
                    pub.publishing(10.0):
                await clock.sleep(1.0)
                target.running = False
            return t0

        wall0 = time.monotonic()
        t0 = run_virtual(main(), start=100.0)
        assert time.monotonic() - wall0 < 5.0  # virtual time, not wall time
        deadline = time.monotonic() + 10.0
        while time.monotonic() < deadline:
            with lock:
                if len(got) >= 12:
                    break
            time.sleep(0.02)
        sub.undeclare()
    with lock:
        recs = list(got)
    assert len(recs) == 12, recs  # t = 0, 0.1, ..., 1.0 and the last word
    stamps = [float(r["t"]) - t0 for r in recs[:-1]]  # type: ignore[arg-type]
    assert stamps == pytest.approx([0.1 * i for i in range(11)], abs=1e-6)
    assert recs[-1]["running"] is False and recs[-1]["age"] is None
    assert [r["seq"] for r in recs] == list(range(1, 13))


def test_events_are_published_with_kind_and_sequence() -> None:
    zc, _ = loopback_pair(free_tcp_port())
    got: list[dict[str, object]] = []
    done = threading.Event()
    with open_session(zc) as session:
        def on_sample(sample: object) -> None:
            got.append(codec.decode_event(sample.payload.to_bytes()))  # type: ignore[attr-defined]
            done.set()

        sub = session.declare_subscriber(RobotKeys("r1").events, on_sample)

        async def main() -> None:
            async with RuntimePublisher(session, "r1", Target()) as pub:
                pub.publish_event({"type": "plant_link", "alive": False})

        asyncio.run(main())
        assert done.wait(10.0)
        sub.undeclare()
    assert got[0]["kind"] == "plant_link" and got[0]["alive"] is False and got[0]["seq"] == 1
