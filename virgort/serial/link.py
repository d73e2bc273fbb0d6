"""The serial port as an asyncio object: frames in, frames out, reconnect, counters.

pyserial blocks, so one reader and one writer thread own the port; the reader hands
decoded frames to the loop only through `loop.call_soon_threadsafe`. When the port
vanishes (EIO, unplugged USB) the link closes it and retries every `reconnect_s`.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import queue
import threading
import time
from collections.abc import Callable
from typing import Any

import serial

from virgort.errors import FrameError, TransportError
from virgort.serial.protocol import Frame, FrameDecoder, FrameEncoder, Message, MsgType

log = logging.getLogger(__name__)

# Bytes queued for the writer thread; at 115200 baud this is ~3 s of commands, so a
# full queue means the port is stuck and dropping (counted) beats blocking the loop.
TX_QUEUE_FRAMES = 256

# Line rates the command line accepts (bit/s): from the slowest rate still in common use
# to Linux's fastest termios rate; anything between (a USB adapter's custom rate) is fine.
BAUD_MIN = 300
BAUD_MAX = 4_000_000

Opener = Callable[[str, int], Any]


def open_pyserial(port: str, baud: int) -> serial.Serial:
    """Open `port` raw; the read timeout bounds how long the reader thread takes to stop."""
    try:
        return serial.Serial(port, baud, timeout=0.05, write_timeout=0.5, exclusive=True)
    except (serial.SerialException, OSError, ValueError) as exc:
        raise TransportError(f"cannot open {port}: {exc}") from exc


class _Connection:
    """One open port and its two threads; lives until the port fails or is closed."""

    def __init__(self, ser: Any, loop: asyncio.AbstractEventLoop, on_bytes, on_lost):
        self.ser = ser
        self._loop = loop
        self._on_bytes = on_bytes
        self._on_lost = on_lost
        self._stop = threading.Event()
        self.tx: queue.Queue[bytes] = queue.Queue(TX_QUEUE_FRAMES)
        self._threads = [
            threading.Thread(target=self._read, name="serial-rx", daemon=True),
            threading.Thread(target=self._write, name="serial-tx", daemon=True),
        ]

    def start(self) -> None:
        for t in self._threads:
            t.start()

    def _lost(self, exc: BaseException) -> None:
        if not self._stop.is_set():
            self._stop.set()
            with contextlib.suppress(RuntimeError):  # loop already closed at exit
                self._loop.call_soon_threadsafe(self._on_lost, exc)

    def _read(self) -> None:
        while not self._stop.is_set():
            try:
                data = self.ser.read(self.ser.in_waiting or 1)
            except Exception as exc:  # pyserial raises SerialException, OSError, TypeError
                self._lost(exc)
                return
            if data:
                try:
                    self._loop.call_soon_threadsafe(self._on_bytes, data)
                except RuntimeError:
                    return

    def _write(self) -> None:
        while not self._stop.is_set():
            try:
                data = self.tx.get(timeout=0.05)
            except queue.Empty:
                continue
            try:
                self.ser.write(data)
            except Exception as exc:
                self._lost(exc)
                return

    def close(self) -> None:
        """Blocking: stop both threads and close the port (call from a worker thread)."""
        self._stop.set()
        for t in self._threads:
            if t.is_alive() and t is not threading.current_thread():
                t.join(timeout=1.0)
        with contextlib.suppress(Exception):
            self.ser.close()


class SerialLink:
    """A framed serial link that keeps itself open.

    `on_frame(frame)` and `on_state(connected)` are called on the event loop. `send`
    never blocks: it numbers and queues the frame, or counts a drop when down or full.
    """

    def __init__(
        self,
        port: str,
        baud: int = 115200,
        *,
        reconnect_s: float = 0.5,
        on_frame: Callable[[Frame], None] | None = None,
        on_state: Callable[[bool], None] | None = None,
        opener: Opener = open_pyserial,
    ):
        self.port = port
        self.baud = baud
        self.reconnect_s = reconnect_s
        self.on_frame = on_frame or (lambda f: None)  # public: the bridge sets it
        self._on_state = on_state or (lambda up: None)
        self._opener = opener
        self.decoder = FrameDecoder()
        self.encoder = FrameEncoder()
        self._conn: _Connection | None = None
        self._lost_evt: asyncio.Event | None = None
        self.connects = 0
        self.frames_tx = 0
        self.bytes_tx = 0
        self.tx_dropped = 0
        self.last_rx: float | None = None  # monotonic time of the last valid frame
        self.down_since: float | None = None
        self.last_outage_s: float | None = None  # how long the last reconnect took
        self.last_error = ""
        self._open_error_logged = ""  # log each distinct open failure once, not per retry

    # -- state ---------------------------------------------------------------

    @property
    def connected(self) -> bool:
        return self._conn is not None

    @property
    def reconnects(self) -> int:
        return max(0, self.connects - 1)

    def counters(self) -> dict[str, int]:
        s = self.decoder.stats
        return {
            "frames_rx": s.frames,
            "frames_tx": self.frames_tx,
            "bytes_rx": s.bytes,
            "bytes_tx": self.bytes_tx,
            "crc_errors": s.crc_errors,
            "framing_errors": s.framing_errors,
            "other_frame_errors": s.version_errors + s.length_errors + s.type_errors,
            "lost_frames": s.lost_frames,
            "reconnects": self.reconnects,
            "tx_dropped": self.tx_dropped,
        }

    # -- sending -------------------------------------------------------------

    def send(self, msg: Message) -> bool:
        """Queue `msg` for the port. False (and counted) if the link is down or full."""
        conn = self._conn
        if conn is None:
            self.tx_dropped += 1
            return False
        try:
            data = self.encoder.encode(msg)
        except FrameError as exc:
            log.warning("not sending %r: %s", msg, exc)
            self.tx_dropped += 1
            return False
        try:
            conn.tx.put_nowait(data)
        except queue.Full:
            self.tx_dropped += 1
            return False
        self.frames_tx += 1
        self.bytes_tx += len(data)
        return True

    # -- running -------------------------------------------------------------

    async def wait_connected(self, timeout: float) -> bool:
        deadline = time.monotonic() + timeout
        while not self.connected and time.monotonic() < deadline:
            await asyncio.sleep(0.01)
        return self.connected

    async def run(self) -> None:
        """Open, serve, and reopen the port until cancelled."""
        loop = asyncio.get_running_loop()
        self.down_since = time.monotonic()
        try:
            while True:
                try:
                    ser = await asyncio.to_thread(self._opener, self.port, self.baud)
                except TransportError as exc:
                    self.last_error = str(exc)
                    if self.last_error != self._open_error_logged:
                        self._open_error_logged = self.last_error
                        log.warning("serial: %s (retrying every %g s)", self.last_error,
                                    self.reconnect_s)
                    await asyncio.sleep(self.reconnect_s)
                    continue
                self._open_error_logged = ""
                await self._serve(loop, ser)
                await asyncio.sleep(self.reconnect_s)
        finally:
            await self._drop(None)

    async def _serve(self, loop: asyncio.AbstractEventLoop, ser: Any) -> None:
        self._lost_evt = asyncio.Event()
        self.decoder.resync()
        conn = _Connection(ser, loop, self._on_bytes, self._on_lost)
        self._conn = conn
        self.connects += 1
        if self.down_since is not None and self.connects > 1:
            self.last_outage_s = time.monotonic() - self.down_since
        self.down_since = None
        conn.start()
        log.info("serial %s open (connect #%d)", self.port, self.connects)
        self._on_state(True)
        await self._lost_evt.wait()
        await self._drop(conn)

    async def _drop(self, conn: _Connection | None) -> None:
        conn = conn or self._conn
        if conn is None:
            return
        self._conn = None
        self.down_since = time.monotonic()
        await asyncio.to_thread(conn.close)
        self._on_state(False)

    def _on_lost(self, exc: BaseException) -> None:
        self.last_error = f"{type(exc).__name__}: {exc}"
        log.warning("serial %s lost: %s", self.port, self.last_error)
        if self._lost_evt is not None:
            self._lost_evt.set()

    def _on_bytes(self, data: bytes) -> None:
        for frame in self.decoder.feed(data):
            self.last_rx = time.monotonic()
            if frame.msg.TYPE == MsgType.BOOT:
                self.decoder.restart_sequence()
            self.on_frame(frame)

    async def __aenter__(self) -> SerialLink:
        return self

    async def __aexit__(self, *exc_info: object) -> None:
        """Close the port if it is still open (`run()` closes it when cancelled)."""
        await self._drop(None)

    async def flush(self, timeout: float = 0.5) -> None:
        """Wait until the writer thread has handed every queued frame to the port."""
        deadline = time.monotonic() + timeout
        conn = self._conn
        while conn is not None and not conn.tx.empty() and time.monotonic() < deadline:
            await asyncio.sleep(0.005)
        if conn is not None:
            with contextlib.suppress(Exception):
                await asyncio.to_thread(conn.ser.flush)
