"""`virgort bridge` tells the operator and the runtime what is wrong with its serial port:
a port that cannot be opened (a warning, once; `serial_down` on Zenoh), noise instead of
frames (`serial_framing`), a port that goes away (`closed`, `serial_down`)."""

from __future__ import annotations

import asyncio
import contextlib
import os
import random
import signal
import subprocess
import sys
import threading
import time

import pytest

from hil.mock_firmware import PtyPort
from tests.helpers import plant_link
from virgort.config import VirgoConfig
from virgort.serial.bridge import FRAME_ERROR_FAULT_PER_S, SerialBridge
from virgort.transport.session import free_tcp_port

RETRY_S = 0.05  # serial.reconnect_s for these runs: many retries in a short window
NOISE_BPS = 20_000  # random bytes a second: a 0x00 every ~256 ends one bad frame


def _bridge(port: str, hub: str, robot: str) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "virgort", "bridge", "--robot", robot, "--serial", port,
         "--listen", hub, "--no-multicast-scouting", "--set", "zenoh.connect=[]",
         "--set", f"serial.reconnect_s={RETRY_S}"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


class Watch:
    """The robot's plant status as seen on Zenoh, on a thread of its own loop."""

    def __init__(self, hub: str, robot: str):
        self.hub, self.robot = hub, robot
        self.faults: tuple[str, ...] | None = None
        self.counters: dict = {}
        self._stop = threading.Event()
        self._thread = threading.Thread(target=lambda: asyncio.run(self._main()), daemon=True)

    async def _main(self) -> None:
        async with plant_link(self.hub, self.robot) as (_, ports):
            while not self._stop.is_set():
                st = ports.status.peek()
                if st is not None:
                    self.faults, self.counters = st.value.faults, st.value.counters
                await asyncio.sleep(0.01)

    def until(self, pred, timeout: float) -> bool:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if self.faults is not None and pred(self.faults):
                return True
            time.sleep(0.01)
        return False

    def __enter__(self) -> Watch:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join(10)


def _stop(br: subprocess.Popen) -> tuple[int, str]:
    br.send_signal(signal.SIGINT)
    _, err = br.communicate(timeout=10)
    return br.returncode, err


@pytest.mark.zenoh
def test_a_port_that_cannot_be_opened_is_said_once_and_reported_serial_down(tmp_path):
    """No such port: one warning naming it (not one per retry), `serial_down` on Zenoh."""
    hub = f"tcp/127.0.0.1:{free_tcp_port()}"
    port = str(tmp_path / "no-such-tty")
    br = _bridge(port, hub, "bf1")
    try:
        with Watch(hub, "bf1") as w:
            assert w.until(lambda f: "serial_down" in f, 20.0), w.faults
            time.sleep(20 * RETRY_S)  # a window of some twenty failed retries
    finally:
        rc, err = _stop(br)
    assert rc == 0, err
    assert "virgort bridge: robot bf1 up" in err, err
    warnings = [ln for ln in err.splitlines() if "WARNING" in ln and "cannot open" in ln]
    assert len(warnings) == 1 and port in warnings[0], err
    assert f"serial {port} open" not in err


@pytest.mark.zenoh
@pytest.mark.hil
def test_noise_on_the_pty_is_a_framing_fault_and_a_lost_port_is_serial_down(tmp_path):
    """Random bytes at 20 kB/s on a real pty: `serial_framing` in the plant status, gone
    again once the noise stops; the pty closing: `closed` on stderr, `serial_down`."""
    hub = f"tcp/127.0.0.1:{free_tcp_port()}"
    pty = PtyPort(str(tmp_path / "tty"))
    pty.open()
    br = _bridge(pty.path, hub, "bf2")
    noise = threading.Event()

    def make_noise() -> None:
        """20 kB/s on average however late the thread is woken (~80 frame errors/s)."""
        rng = random.Random(3)
        t0, sent = time.monotonic(), 0
        while noise.is_set():
            n = int(NOISE_BPS * (time.monotonic() - t0)) - sent
            if n > 0:
                with contextlib.suppress(OSError, TypeError):  # full, or closed under us
                    os.write(pty.fd, rng.randbytes(n))
                sent += n
            time.sleep(0.01)

    noiser = threading.Thread(target=make_noise, daemon=True)
    try:
        with Watch(hub, "bf2") as w:
            assert w.until(lambda f: "serial_down" not in f, 20.0), w.faults
            assert "serial_framing" not in w.faults
            noise.set()
            noiser.start()
            assert w.until(lambda f: "serial_framing" in f, 10.0), (w.faults, w.counters)
            errors = w.counters["framing_errors"] + w.counters["crc_errors"]
            noise.clear()
            noiser.join(5)
            assert w.until(lambda f: "serial_framing" not in f, 10.0), w.faults
            pty.close()
            assert w.until(lambda f: "serial_down" in f, 10.0), w.faults
    finally:
        noise.clear()
        pty.close()
        rc, err = _stop(br)
    assert rc == 0, err
    assert f"virgort bridge: serial {pty.path} open" in err, err
    assert f"virgort bridge: serial {pty.path} closed" in err, err
    assert errors > FRAME_ERROR_FAULT_PER_S
    print(f"frame errors when the fault appeared: {errors}")


class _Link:
    connected = True
    on_frame = None

    def __init__(self) -> None:
        self.errors = 0

    def counters(self) -> dict[str, int]:
        return {"crc_errors": self.errors, "framing_errors": 0, "other_frame_errors": 0}


@pytest.mark.parametrize(
    ("per_s", "faulty"),
    [(0, False), (5, False), (FRAME_ERROR_FAULT_PER_S, False),
     (FRAME_ERROR_FAULT_PER_S + 2, True), (1000, True)],
)
def test_framing_fault_is_a_rate_over_the_last_second(per_s, faulty):
    """The fault needs more than the threshold of errors per second, sustained; a burst
    long ago does not keep it up."""
    t = [0.0]
    link = _Link()

    class Sink:
        def publish_mag(self, m): ...
        def publish_pose(self, p): ...
        def publish_status(self, s): ...

    b = SerialBridge(VirgoConfig(), link, Sink(), clock=lambda: t[0])  # type: ignore[arg-type]
    link.errors = 10_000  # a burst before the window: must not count
    b.plant_status()
    seen = []
    for _ in range(30):  # 3 s of status at 10 Hz
        t[0] += 0.1
        link.errors += per_s * 0.1
        seen.append("serial_framing" in b.plant_status().faults)
    assert seen[-1] is faulty and all(s is faulty for s in seen[12:])
