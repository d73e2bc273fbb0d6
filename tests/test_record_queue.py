"""Queued writes (`Recording.later` / `flush`): what the runtime's taps use to keep the
encoding off the control loop. Nothing is written before a flush, everything is at the
close, in the order queued, with the log time given when queued; a full queue is
written by the caller, not dropped; a file cut off by a kill is salvaged up to the cut."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
from mcap import records as mrec
from mcap.stream_reader import StreamReader

from tests.helpers import ROOT
from virgort.errors import UsageError
from virgort.messages import MagSample, WheelCommand
from virgort.record import writer
from virgort.record.reader import load
from virgort.record.writer import Recording

S = 1_000_000_000


def _file_order(path: Path) -> list[tuple[str, int]]:
    """(topic, log time) of every message in the order the file holds them."""
    topics: dict[int, str] = {}
    out = []
    with path.open("rb") as f:
        for rec in StreamReader(f).records:
            if isinstance(rec, mrec.Channel):
                topics[rec.id] = rec.topic
            elif isinstance(rec, mrec.Message):
                out.append((topics[rec.channel_id], rec.log_time))
    return out


def test_queued_writes_wait_for_the_flush_and_keep_their_log_times_and_order(
        tmp_path: Path) -> None:
    """Queued out of log-time order across two channels: nothing is written until the
    flush; then the file holds them in the order queued, each with its own log time."""
    path = tmp_path / "q.mcap"
    queued = []
    with Recording(path) as r:
        for i in range(1, 6):
            ns_mag, ns_wheels = (10 - i) * S, (20 + i) * S  # (not the time of the flush)
            r.later(r.mag, "r1", MagSample(i * 0.1, i, 1e-5, 2e-5, -4e-5, 0.1), ns_mag)
            r.later(r.wheels, "r1", WheelCommand(i * 0.1, i, 0.03, 0.03, "track"), ns_wheels)
            queued += [("/virgo/r1/sensor/mag", ns_mag), ("/virgo/r1/drive/wheels", ns_wheels)]
        assert r.counts == {}
        assert r.flush(limit=3) == 3 and r.counts == {"mag": 2, "wheels": 1}  # (a slice)
        assert r.flush() == 7
        assert r.counts == {"mag": 5, "wheels": 5}
    assert _file_order(path) == queued
    got = load(path)
    assert [(m.log_ns, m.data["seq"]) for m in got.stream("r1", "mag")] == [
        ((10 - i) * S, i) for i in range(5, 0, -1)]
    assert all(n == 0 for n in got.seq_gaps().values())


def test_close_writes_what_is_still_queued(tmp_path: Path) -> None:
    path = tmp_path / "c.mcap"
    with Recording(path) as r:
        for i in range(1, 4):
            r.later(r.mag, "r1", MagSample(i * 0.1, i, 0.0, 0.0, 0.0, 0.0), i * S)
    assert [m.data["seq"] for m in load(path).stream("r1", "mag")] == [1, 2, 3]


def test_a_full_queue_is_written_by_the_caller_not_dropped(tmp_path: Path,
                                                           monkeypatch) -> None:
    """With nobody flushing, the queue never holds more than LATER_MAX: the write that
    would pass it flushes, and every message is in the file, in order."""
    monkeypatch.setattr(writer, "LATER_MAX", 10)
    path = tmp_path / "full.mcap"
    with Recording(path) as r:
        for i in range(1, 26):
            r.later(r.mag, "r1", MagSample(i * 0.1, i, 0.0, 0.0, 0.0, 0.0), i * S)
            assert len(r._later) <= 10
        assert r.counts["mag"] >= 20
    assert [m.data["seq"] for m in load(path).stream("r1", "mag")] == list(range(1, 26))


def test_a_queued_write_that_raises_is_counted_and_the_others_are_written(
        tmp_path: Path, caplog) -> None:
    def broken(*_args: object) -> None:
        raise OSError(28, "No space left on device")

    path = tmp_path / "b.mcap"
    with caplog.at_level("ERROR", logger="virgort.record"), Recording(path) as r:
        for i in range(1, 5):
            r.later(broken)
            r.later(r.mag, "r1", MagSample(i * 0.1, i, 0.0, 0.0, 0.0, 0.0), i * S)
        r.flush()
        assert r.failures == 4
    assert len([x for x in caplog.records if "queued write failed" in x.getMessage()]) == 1
    assert len(load(path).stream("r1", "mag")) == 4


KILLED = """
import os, sys
from virgort.messages import MagSample
from virgort.record.writer import Recording
r = Recording(sys.argv[1])
for i in range(1, 20001):  # several of the writer's 1 MiB chunks
    r.later(r.mag, "r1", MagSample(i * 0.01, i, 1e-5, 2e-5, -4e-5, 0.1), i * 10_000_000)
    if i % 50 == 0:
        r.flush()
os._exit(9)  # as a kill: no flush, no close
"""


def test_a_recording_cut_off_by_a_kill_is_salvaged_up_to_the_cut(tmp_path: Path) -> None:
    """The process ends with no close (its last chunk and queue lost): the file is read
    with `salvage` up to the cut, every sample before it there, no gap."""
    path = tmp_path / "killed.mcap"
    res = subprocess.run([sys.executable, "-c", KILLED, str(path)], cwd=ROOT, timeout=120,
                         capture_output=True, text=True)
    assert res.returncode == 9, res.stderr
    with pytest.raises(UsageError):  # (not readable the ordinary way)
        load(path)
    got = load(path, salvage=True)
    seqs = [m.data["seq"] for m in got.stream("r1", "mag")]
    assert got.truncated and 1000 < len(seqs) < 20000
    assert seqs == list(range(1, len(seqs) + 1))
    assert all(n == 0 for n in got.seq_gaps().values())
