"""SerialLink over a real pseudo-terminal: frames both ways, counters, reconnect."""

from __future__ import annotations

import asyncio
import os
import select
import time

from hil.mock_firmware import PtyPort
from tests.helpers import until
from virgort.serial.link import SerialLink
from virgort.serial.protocol import Frame, FrameDecoder, FrameEncoder, Heartbeat, Wheels


def _read_master(fd: int, timeout: float = 1.0) -> bytes:
    out = b""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        r, _, _ = select.select([fd], [], [], 0.02)
        if r:
            out += os.read(fd, 4096)
        elif out:
            break
    return out


def test_frames_cross_a_pty_both_ways(tmp_path):
    """Frames written on the far end arrive decoded; sent frames arrive intact, counted."""
    port = PtyPort(str(tmp_path / "tty"))
    port.open()
    got: list[Frame] = []

    async def main():
        link = SerialLink(port.path, on_frame=got.append, reconnect_s=0.05)
        task = asyncio.create_task(link.run())
        try:
            assert await link.wait_connected(2.0)  # the port is open and raw: write now
            enc = FrameEncoder()
            first = enc.encode(Heartbeat(0.25))
            bad = bytearray(enc.encode(Heartbeat(0.5)))
            bad[2] ^= 0x01
            os.write(port.fd, first + bytes(bad) + enc.encode(Heartbeat(1)))
            assert await until(lambda: len(got) == 2)
            assert link.send(Wheels(0.02, -0.02))
            data = await asyncio.to_thread(_read_master, port.fd)
            return link.counters(), data
        finally:
            task.cancel()
            await asyncio.gather(task, return_exceptions=True)

    counters, data = asyncio.run(main())
    port.close()
    assert [f.msg for f in got] == [Heartbeat(0.25), Heartbeat(1.0)]
    assert counters["crc_errors"] == 1 and counters["lost_frames"] == 1
    assert counters["frames_tx"] == 1
    assert [f.msg for f in FrameDecoder().feed(data)] == [Wheels(0.02, -0.02)]


def test_reconnects_when_the_port_vanishes_and_returns(tmp_path):
    """When the pty disappears the link goes down, and it comes back when the path returns."""
    port = PtyPort(str(tmp_path / "tty"))
    port.open()
    states: list[bool] = []

    async def main():
        link = SerialLink(port.path, on_state=states.append, reconnect_s=0.05)
        task = asyncio.create_task(link.run())
        try:
            assert await link.wait_connected(2.0)
            port.close()
            assert await until(lambda: not link.connected)
            assert not link.send(Wheels(0.0, 0.0))  # counted as dropped, never blocks
            await asyncio.sleep(0.3)
            port.open()
            t_back = time.monotonic()
            assert await until(lambda: link.connected)
            reconnect_s = time.monotonic() - t_back
            os.write(port.fd, FrameEncoder().encode(Heartbeat(2.0)))
            assert await until(lambda: link.counters()["frames_rx"] >= 1)
            return link.counters(), reconnect_s
        finally:
            task.cancel()
            await asyncio.gather(task, return_exceptions=True)

    counters, reconnect_s = asyncio.run(main())
    port.close()
    assert states[:3] == [True, False, True]
    assert counters["reconnects"] == 1 and counters["tx_dropped"] == 1
    assert reconnect_s < 2.0  # generous: the retry period is 0.05 s
    print(f"reconnect after the port returned: {reconnect_s * 1000:.0f} ms")
