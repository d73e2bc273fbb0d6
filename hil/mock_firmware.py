"""Mock robot firmware behind a pseudo-terminal, for hardware-in-the-loop tests.

`python -m hil.mock_firmware` opens a pty (printing the path to use as its first stdout
line) or a given port, runs `FirmwareCore` on the project's plant model (`SimWorld`, see
`hil.robot_model`) in real time, sends no faster than the baud rate allows (10 bits per
byte) and injects faults on request, in both directions (SIGUSR1 resets the MCU now,
SIGUSR2 unplugs the port now). Events (boot, watchdog trips, contacts, resets,
disconnects, exit totals) go to stderr as JSON lines.
"""

from __future__ import annotations

import argparse
import contextlib
import errno
import json
import os
import select
import shutil
import signal
import sys
import tempfile
import time
import tty
from collections import deque
from pathlib import Path
from typing import Any

import numpy as np

from hil.firmware_core import FirmwareCore
from hil.robot_model import make_robot
from virgort.cli.common import ArgumentParser, ranged
from virgort.config import VirgoConfig, load_config
from virgort.errors import VirgortError
from virgort.serial.link import BAUD_MAX, BAUD_MIN
from virgort.serial.protocol import ResetCause

BITS_PER_BYTE = 10  # 8N1: start + 8 data + stop
TX_BACKLOG_S = 0.25  # a UART driver's ring buffer; past it frames are dropped
CATCH_UP_S = 0.005  # how late the send loop may be without the line losing time


class PtyPort:
    """A pty of our own, reached through a stable symlink that comes and goes with it,
    so a disconnect looks to the host like an unplugged USB device. Without `link` the
    symlink lives in a temp dir of its own, made at the first open and removed by
    `release()`."""

    def __init__(self, link: str | None) -> None:
        self._tmpdir: str | None = None
        self._linked = False
        self.path = link or ""
        self.fd: int | None = None
        self._slave: int | None = None

    def open(self) -> None:
        if not self.path:
            self._tmpdir = tempfile.mkdtemp(prefix="virgo-mock-")
            self.path = str(Path(self._tmpdir) / "tty")
        if os.path.lexists(self.path) and not os.path.islink(self.path):
            # Ours to replace is a stale symlink, never somebody's file.
            raise OSError(errno.EEXIST, "exists and is not a symlink")
        master, slave = os.openpty()
        # Raw at once: with the default line discipline our own frames would echo back.
        tty.setraw(slave)
        os.set_blocking(master, False)
        self.fd, self._slave = master, slave
        with contextlib.suppress(FileNotFoundError):
            os.unlink(self.path)
        try:
            os.symlink(os.ttyname(slave), self.path)
        except OSError:
            self.close()
            raise
        self._linked = True

    def close(self) -> None:
        if self._linked:  # only the symlink we made, never a file that was there
            self._linked = False
            with contextlib.suppress(FileNotFoundError):
                os.unlink(self.path)
        for fd in (self.fd, self._slave):
            if fd is not None:
                with contextlib.suppress(OSError):
                    os.close(fd)
        self.fd = self._slave = None

    def release(self) -> None:
        """Close for good, and remove the temp dir if we made one."""
        self.close()
        if self._tmpdir is not None:
            shutil.rmtree(self._tmpdir, ignore_errors=True)
            self._tmpdir = None


class DevicePort:
    """A port someone else made (a real UART, a socat pty): opened raw, non-blocking."""

    def __init__(self, path: str) -> None:
        self.path = path
        self.fd: int | None = None

    def open(self) -> None:
        fd = os.open(self.path, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
        if not os.isatty(fd):  # /dev/null, a plain file: nobody could be at the other end
            os.close(fd)
            raise OSError("not a terminal (tty)")
        tty.setraw(fd)
        self.fd = fd

    def close(self) -> None:
        if self.fd is not None:
            with contextlib.suppress(OSError):
                os.close(self.fd)
        self.fd = None

    def release(self) -> None:
        self.close()


class TxLine:
    """The UART's transmit side: fault injection, latency, and the baud-rate budget."""

    def __init__(self, baud: int, rng: np.random.Generator, *, corrupt: float, drop: float,
                 delay_s: float) -> None:
        self.byte_s = BITS_PER_BYTE / baud
        self.rng = rng
        self.corrupt = corrupt
        self.drop = drop
        self.delay_s = delay_s
        self.queue: deque[tuple[float, bytes]] = deque()
        self.queued_bytes = 0
        self.line_free_at = 0.0
        self.stats = {"frames": 0, "bytes": 0, "corrupted": 0, "dropped": 0, "overflow": 0,
                      "void": 0}

    def push(self, frame: bytes, now: float) -> bool:
        if self.rng.random() < self.drop:
            self.stats["dropped"] += 1
            return True
        if self.rng.random() < self.corrupt:
            buf = bytearray(frame)
            i = int(self.rng.integers(0, len(buf) - 1))  # never the delimiter
            buf[i] ^= 1 << int(self.rng.integers(0, 8))
            frame = bytes(buf)
            self.stats["corrupted"] += 1
        if (self.queued_bytes + len(frame)) * self.byte_s > TX_BACKLOG_S:
            self.stats["overflow"] += 1
            return False
        self.queue.append((now + self.delay_s, frame))
        self.queued_bytes += len(frame)
        return True

    def pump(self, fd: int | None, now: float) -> None:
        while self.queue and self.queue[0][0] <= now and self.line_free_at <= now:
            ready, frame = self.queue.popleft()
            self.queued_bytes -= len(frame)
            # A UART sends back to back: the frame started when both it and the line
            # were ready, not when this loop came round (a few ms late under load), so
            # the line keeps its full rate; a longer stall is not made up in a burst.
            start = max(self.line_free_at, ready, now - CATCH_UP_S)
            self.line_free_at = start + len(frame) * self.byte_s
            if fd is None:
                self.stats["void"] += 1
                continue
            try:
                os.write(fd, frame)
            except (BlockingIOError, OSError):
                # Nobody reads the pty and its buffer is full: the bytes go nowhere.
                self.stats["void"] += 1
                continue
            self.stats["frames"] += 1
            self.stats["bytes"] += len(frame)


class RxLine:
    """The UART's receive side: frames from the host, whole (up to their 0x00), each
    dropped or hit by a one-bit error with the given probabilities before the decoder."""

    def __init__(self, rng: np.random.Generator, *, corrupt: float, drop: float) -> None:
        self.rng = rng
        self.corrupt = corrupt
        self.drop = drop
        self._partial = bytearray()
        self.stats = {"frames": 0, "corrupted": 0, "dropped": 0}

    def feed(self, data: bytes) -> bytes:
        if self.corrupt == 0.0 and self.drop == 0.0:
            return data
        self._partial += data
        out = bytearray()
        while (end := self._partial.find(0)) >= 0:
            frame = bytearray(self._partial[:end + 1])
            del self._partial[:end + 1]
            self.stats["frames"] += 1
            if self.rng.random() < self.drop:
                self.stats["dropped"] += 1
                continue
            if len(frame) > 1 and self.rng.random() < self.corrupt:
                i = int(self.rng.integers(0, len(frame) - 1))  # never the delimiter
                frame[i] ^= 1 << int(self.rng.integers(0, 8))
                self.stats["corrupted"] += 1
            out += frame
        return bytes(out)


def emit(event: str, **data: Any) -> None:
    sys.stderr.write(json.dumps({"event": event, "t": time.monotonic(), **data}) + "\n")
    sys.stderr.flush()


class MockFirmware:
    def __init__(self, cfg: VirgoConfig, args: argparse.Namespace) -> None:
        self.args = args
        self.port: PtyPort | DevicePort = (
            DevicePort(args.port) if args.port else PtyPort(args.link)
        )
        self.cfg, self.robot = make_robot(cfg, args.scenario, args.seed, args.robot)
        # The line faults have their own stream, apart from the world's sensor noise.
        rng = np.random.default_rng([self.cfg.sim.seed, 0xFA17])
        self.tx = TxLine(args.baud, rng, corrupt=args.corrupt_rate, drop=args.drop_rate,
                         delay_s=args.delay_ms / 1000.0)
        self.rx = RxLine(rng, corrupt=args.rx_corrupt_rate, drop=args.rx_drop_rate)
        self.stopping = False
        self.reset_now = False  # SIGUSR1
        self.disconnect_now = False  # SIGUSR2
        self._logged = 0
        self._contacts = 0
        self._target: tuple[float, float] | None = None

    def _log_events(self) -> None:
        for ev in self.core.events[self._logged:]:
            emit(ev.name, fw_t=ev.t, **ev.data)
        self._logged = len(self.core.events)
        if self.robot.contacts != self._contacts:
            self._contacts = self.robot.contacts
            x, y, _, _, _ = self.robot.pose()
            emit("contact", contacts=self._contacts, x_m=x, y_m=y)
        if self.args.log_targets and self.core.target != self._target:
            self._target = self.core.target
            emit("target", left=self._target[0], right=self._target[1])

    def run(self) -> int:
        """Serve until `stopping`; the port must be open (`port.open()`)."""
        a = self.args
        sys.stdout.write(self.port.path + "\n")
        sys.stdout.flush()
        x, y, yaw, _, _ = self.robot.pose()
        emit("start", robot=self.robot.robot_id, x_m=x, y_m=y, yaw_rad=yaw,
             obstacles=len(self.robot.world.obstacles))
        t0 = time.monotonic()
        self.core = FirmwareCore(self.cfg, self.robot, t0)
        dt = 1.0 / self.cfg.sim.physics_hz
        sim_t = t0
        disconnect_at = t0 + a.disconnect_after if a.disconnect_after is not None else None
        reconnect_at: float | None = None
        reset_at = t0 + a.reset_after if a.reset_after is not None else None
        buf = bytearray(4096)
        while not self.stopping:
            fd = self.port.fd
            if fd is not None:
                try:
                    ready, _, _ = select.select([fd], [], [], 0.001)
                except (OSError, ValueError):
                    ready = []
                if ready:
                    try:
                        n = os.readv(fd, [buf])
                    except (BlockingIOError, OSError):
                        n = 0  # EIO: no host has the port open right now
                    if n:
                        data = self.rx.feed(bytes(buf[:n]))
                        if data:
                            self.core.receive(data, time.monotonic())
            else:
                time.sleep(0.001)
            now = time.monotonic()
            while sim_t + dt <= now:
                self.robot.step(dt)
                sim_t += dt
            for frame in self.core.tick(now):
                if not self.tx.push(frame, now):
                    self.core.tx_dropped += 1
            self.tx.pump(self.port.fd, now)
            if self.disconnect_now and self.port.fd is not None:
                self.disconnect_now = False
                disconnect_at = now
            if self.reset_now:
                self.reset_now = False
                reset_at = now
            if disconnect_at is not None and now >= disconnect_at:
                disconnect_at = None
                self.port.close()
                reconnect_at = now + a.disconnect_for
                emit("disconnect", path=self.port.path)
            if reconnect_at is not None and now >= reconnect_at:
                reconnect_at = None
                self.port.open()
                emit("reconnect", path=self.port.path)
            if reset_at is not None and now >= reset_at:
                reset_at = None
                self.core.reset(now, ResetCause.SOFTWARE)
            self._log_events()
        self.port.close()
        emit("exit", elapsed_s=time.monotonic() - t0, tx=self.tx.stats,
             rx=vars(self.core.decoder.stats), rx_line=self.rx.stats,
             watchdog_trips=self.core.watchdog_trips, robot=self.robot.summary())
        return 0


PROG = "python -m hil.mock_firmware"
MAX_DELAY_MS = 10_000.0  # far past any watchdog; beyond it a "delay" is a dead line


def build_parser() -> argparse.ArgumentParser:
    rate = ranged(float, 0.0, 1.0)
    seconds = ranged(float, 0.0)
    p = ArgumentParser(prog=PROG, description=__doc__)
    p.add_argument("--port", help="use this existing port (a tty) instead of opening a pty")
    p.add_argument("--link", help="path of the symlink to our pty (default: a temp file)")
    p.add_argument("--baud", type=ranged(int, BAUD_MIN, BAUD_MAX), default=115200,
                   help="line rate to keep to, bit/s")
    p.add_argument("--scenario", metavar="FILE",
                   help="scenario TOML (docs/scenarios.md): start pose, obstacles, [sim]")
    p.add_argument("--robot", metavar="ID",
                   help="robot of a multi-robot scenario to be (default: the first)")
    p.add_argument("--config", help="virgort config TOML")
    p.add_argument("--set", dest="overrides", action="append", default=[],
                   metavar="SECTION.KEY=VALUE")
    p.add_argument("--corrupt-rate", type=rate, default=0.0,
                   help="probability of flipping one bit in a sent frame")
    p.add_argument("--drop-rate", type=rate, default=0.0,
                   help="probability of not sending a frame (its sequence number is used)")
    p.add_argument("--rx-corrupt-rate", type=rate, default=0.0,
                   help="probability of flipping one bit in a received (host) frame")
    p.add_argument("--rx-drop-rate", type=rate, default=0.0,
                   help="probability of losing a received (host) frame")
    p.add_argument("--log-targets", action="store_true",
                   help="log every change of the wheel target (event 'target')")
    p.add_argument("--delay-ms", type=ranged(float, 0.0, MAX_DELAY_MS), default=0.0,
                   help="extra latency of every frame")
    p.add_argument("--disconnect-after", type=seconds, metavar="S",
                   help="close the port after S seconds (the pty path vanishes)")
    p.add_argument("--disconnect-for", type=seconds, default=1.0, metavar="S",
                   help="how long the port stays away")
    p.add_argument("--reset-after", type=seconds, metavar="S",
                   help="reset the microcontroller after S seconds")
    p.add_argument("--seed", type=ranged(int, 0), default=None,
                   help="noise and fault seed (default: the scenario's or sim.seed)")
    return p


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        cfg = load_config(args.config, args.overrides)
        fw = MockFirmware(cfg, args)
    except VirgortError as exc:
        parser.error(str(exc))

    def _stop(signum: int, frame: Any) -> None:
        fw.stopping = True

    def _reset(signum: int, frame: Any) -> None:
        fw.reset_now = True

    def _disconnect(signum: int, frame: Any) -> None:
        fw.disconnect_now = True

    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
        signal.signal(sig, _stop)
    signal.signal(signal.SIGUSR1, _reset)
    signal.signal(signal.SIGUSR2, _disconnect)
    try:
        try:
            fw.port.open()  # before anything runs: a bad --port or --link is a usage error
        except OSError as exc:
            flag = "--port" if args.port else "--link"
            parser.error(f"{flag} {fw.port.path}: cannot open: {exc.strerror or exc}")
        return fw.run()
    finally:
        fw.port.release()


if __name__ == "__main__":
    raise SystemExit(main())
