"""`virgort.client` behind the shipped secured router (user/password + access control):
a `viewer` connection reads status and events through the streams, and its commands go
unanswered (`NoReply`); the operator's are answered. A real router, a real command
server and status publisher on the runtime's identity, in front of a stand-in target."""

from __future__ import annotations

import asyncio
import contextlib
from collections.abc import Iterator
from typing import Any

import pytest
import zenoh

import virgort.client as vc
from tests.helpers import loop_thread
from tests.test_client_parts import _status
from tests.test_zenoh_security import _conf
from virgort.config import CommandsConfig
from virgort.runtime import journal as jr
from virgort.runtime.clock import MonotonicClock
from virgort.runtime.status import RuntimeStatus
from virgort.transport import codec
from virgort.transport.commands import CommandServer
from virgort.transport.publisher import RuntimePublisher
from virgort.transport.session import free_tcp_port

pytestmark = pytest.mark.zenoh


class Target:
    """What the command server and the publisher read: a fixed status."""

    def status(self) -> dict[str, Any]:
        return codec.jsonable(_status().as_dict())


@pytest.fixture(scope="module")
def secured() -> Iterator[tuple[str, RuntimePublisher]]:
    ep = f"tcp/127.0.0.1:{free_tcp_port()}"
    with loop_thread() as loop:
        router = zenoh.open(_conf("router.json5", ep))
        runtime = zenoh.open(_conf("client-runtime.json5", ep))
        server = CommandServer(runtime, "r1", Target(), CommandsConfig(), loop)  # type: ignore[arg-type]
        pub = RuntimePublisher(runtime, "r1", Target(), MonotonicClock())
        try:
            yield ep, pub
        finally:
            pub.close()
            server.close()
            runtime.close()
            router.close()


async def _first(stream: Any, publish: Any, timeout: float = 10.0) -> Any:
    """The first item of `stream`, publishing with `publish()` until one arrives (the
    subscriber's route forms a moment after it is declared)."""
    async def pump() -> None:
        while True:
            publish()
            await asyncio.sleep(0.05)

    pumping = asyncio.create_task(pump())
    try:
        async with contextlib.aclosing(stream) as s:
            async with asyncio.timeout(timeout):
                async for item in s:
                    return item
    finally:
        pumping.cancel()


def test_a_viewer_watches_and_may_not_command(secured: tuple[str, RuntimePublisher]) -> None:
    ep, pub = secured

    async def main() -> None:
        viewer_conf = _conf("client-viewer.json5", ep)
        async with vc.connect("r1", zenoh_config=viewer_conf) as viewer:
            st = await _first(viewer.statuses(), pub.publish_status)
            assert isinstance(st, RuntimeStatus)
            assert st.robot == "r1" and st.mission.id == 2
            ev = await _first(viewer.events(["estop"]),
                              lambda: pub.publish_event(jr.Estopped(1.5).as_dict()))
            assert ev == jr.Estopped(1.5)
            with pytest.raises(vc.NoReply):
                await viewer.status(timeout=1.0)
        async with vc.connect("r1", zenoh_config=_conf("client-operator.json5", ep),
                              reply_timeout=5.0) as operator:
            assert (await operator.status()).mission.id == 2

    asyncio.run(main())
