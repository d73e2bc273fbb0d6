"""The plant link over real Zenoh sessions on loopback: samples, wheels, liveliness."""

from __future__ import annotations

import asyncio
import time

import pytest

from tests.helpers import until
from virgort.messages import MagSample, PlantStatus, Pose, WheelCommand
from virgort.runtime.clock import MonotonicClock
from virgort.runtime.plant import PlantPorts
from virgort.transport.plant_server import PlantServer
from virgort.transport.session import free_tcp_port, loopback_pair, open_session
from virgort.transport.zenoh_plant import ZenohPlant

pytestmark = pytest.mark.zenoh


def test_samples_and_wheels_cross_the_link(zenoh_pair):
    """Plant samples reach the runtime's ports; runtime wheel commands reach the plant."""
    sa, sb = zenoh_pair

    async def main():
        loop = asyncio.get_running_loop()
        got_wheels: list[WheelCommand] = []
        server = PlantServer(sa, "r1")
        server.on_wheels(got_wheels.append, loop=loop)
        plant = ZenohPlant(sb, "r1")
        ports = PlantPorts.create(MonotonicClock())
        task = asyncio.create_task(plant.run(ports))
        assert await until(plant.link_ok), "plant liveliness never seen"
        assert await until(lambda: server.runtime_alive)
        # Each stream is sent until it arrives (a route forms a moment after the
        # declaration: wait for the sample itself, not a fixed time).
        mag = MagSample(1.0, 1, 1e-5, -2e-5, 3e-5, 0.5, 0.1)
        pose = Pose(1.0, 1, 0.1, 0.2, 0.3, 0.04, 0.0)
        status = PlantStatus(1.0, 1, contact=True)
        for publish, port, value in ((server.publish_mag, ports.mag, mag),
                                     (server.publish_pose, ports.pose, pose),
                                     (server.publish_status, ports.status, status)):
            assert await until(lambda p=publish, v=value, q=port: (
                p(v), q.peek() is not None)[1], 5.0), f"{value!r} never arrived"
            assert port.peek().value == value
        assert ports.status.peek().value.contact is True
        cmd = WheelCommand(2.0, 5, 0.03, -0.03, "track")
        assert await until(lambda: (plant.command_wheels(cmd), bool(got_wheels))[1], 5.0)
        assert got_wheels[0] == cmd
        # A garbage payload on the wheels key is counted, not delivered.
        sb.put(server.keys.wheels, b'{"t":1,"seq":1,"left":NaN,"right":0}')
        assert await until(lambda: server.counters["wheels_bad"] == 1)
        assert all(c == cmd for c in got_wheels), got_wheels
        task.cancel()
        with pytest.raises(asyncio.CancelledError):
            await task
        plant.close()
        server.close()

    asyncio.run(main())


def test_plant_loss_is_seen_by_link_ok():
    """Closing the plant's session makes link_ok() false within a fraction of a second."""
    a_cfg, b_cfg = loopback_pair(free_tcp_port())

    async def main():
        with open_session(b_cfg) as sb:
            plant = ZenohPlant(sb, "r2")
            ports = PlantPorts.create(MonotonicClock())
            task = asyncio.create_task(plant.run(ports))
            sa = open_session(a_cfg)
            try:
                PlantServer(sa, "r2")
                assert await until(plant.link_ok, 5.0)
            finally:
                t0 = time.monotonic()
                sa.close()
            assert await until(lambda: not plant.link_ok(), 2.0)
            lost = time.monotonic() - t0
            task.cancel()
            with pytest.raises(asyncio.CancelledError):
                await task
            plant.close()
            return lost

    lost = asyncio.run(main())
    assert lost < 1.0
