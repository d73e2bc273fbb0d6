"""Reading a recording back with the `mcap` library (an independent reader: not the
writer's own view of the file): JSON channels as dicts per robot and channel name, the
metadata records, and the sequence gaps of every numbered stream."""

from __future__ import annotations

import json
import struct
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mcap import records as mrec
from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.stream_reader import StreamReader

from virgort.errors import UsageError
from virgort.record import channels as ch

_BY_TOPIC_TAIL = {c.topic: c for c in ch.CHANNELS}


def split_topic(topic: str) -> tuple[str, ch.ChannelSpec] | None:
    """`/virgo/<robot>/<tail>` → (robot, its channel spec), or None for another topic."""
    parts = topic.split("/", 3)
    if len(parts) != 4 or parts[0] != "" or parts[1] != "virgo":
        return None
    spec = _BY_TOPIC_TAIL.get(parts[3])
    return None if spec is None else (parts[2], spec)


@dataclass(frozen=True, slots=True)
class Message:
    log_ns: int
    data: dict[str, Any]


@dataclass
class Loaded:
    """A recording in memory: JSON messages by (robot, channel name) in log-time order,
    the count of every channel's messages (Foxglove-schema ones included), metadata."""

    path: Path
    json: dict[tuple[str, str], list[Message]] = field(default_factory=dict)
    counts: dict[str, int] = field(default_factory=dict)  # topic → messages
    schemas: dict[str, tuple[str, str]] = field(default_factory=dict)  # topic → (name, enc)
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    truncated: bool = False  # read with `salvage` up to where the file is damaged

    @property
    def robots(self) -> list[str]:
        return sorted({r for r, _ in self.json} | {
            s[0] for t in self.counts if (s := split_topic(t)) is not None})

    def stream(self, robot: str, name: str) -> list[Message]:
        return self.json.get((robot, name), [])

    def config(self, robot: str) -> dict[str, Any] | None:
        meta = self.metadata.get(f"{ch.META_CONFIG}/{robot}")
        return None if meta is None else dict(json.loads(meta["config"]))

    def world(self) -> dict[str, Any] | None:
        meta = self.metadata.get(ch.META_WORLD)
        return None if meta is None else dict(json.loads(meta["world"]))

    def zero_ns(self) -> int:
        """The log time of the recording's first JSON message (0 if it has none): the
        origin of the times `replay` and `plot` show."""
        return min((msgs[0].log_ns for msgs in self.json.values() if msgs), default=0)

    def seq_gaps(self) -> dict[tuple[str, str], int]:
        """Samples missing by sequence number on every stream that numbers them: for each
        (robot, channel), the sum of the gaps between consecutive seq values (a restart
        of the source, seq going back, starts afresh and loses nothing)."""
        out: dict[tuple[str, str], int] = {}
        for (robot, name), msgs in self.json.items():
            if not ch.BY_NAME[name].seq:
                continue
            lost, prev = 0, None
            for m in sorted(msgs, key=lambda m: (m.data.get("t", 0.0), m.log_ns)):
                s = m.data.get("seq")
                if isinstance(s, int):
                    if prev is not None and s > prev + 1:
                        lost += s - prev - 1
                    prev = s
            out[(robot, name)] = lost
        return out


def _open(path: Path) -> Iterator[Any]:
    try:
        with path.open("rb") as f:
            yield from make_reader(f).iter_messages(log_time_order=True)
    except FileNotFoundError as exc:
        raise UsageError(f"no such recording: {path}", field="FILE") from exc
    except (McapError, OSError, ValueError) as exc:
        raise UsageError(f"{path}: not a readable MCAP recording ({exc})", field="FILE") from exc


def _add(out: Loaded, topic: str, schema: Any, encoding: str, log_time: int,
         raw: bytes) -> None:
    """One message into `out` (JSON channels decoded, every channel counted)."""
    out.counts[topic] = out.counts.get(topic, 0) + 1
    if topic not in out.schemas:
        out.schemas[topic] = ("" if schema is None else schema.name,
                              "" if schema is None else schema.encoding)
    if encoding != "json":
        return
    where = split_topic(topic)
    if where is None:
        return
    robot, spec = where
    try:
        data = json.loads(raw)
    except ValueError as exc:
        raise UsageError(f"{out.path}: a message on {topic} is not JSON ({exc})",
                         field="FILE") from exc
    out.json.setdefault((robot, spec.name), []).append(Message(log_time, data))


def load(path: str | Path, *, salvage: bool = False) -> Loaded:
    """Read every message of `path`; UsageError naming FILE if it cannot be read.
    `salvage`: a file that ends early (its writer killed, the disk full) is read up to
    the damage instead (`Loaded.truncated`), if anything before it can be read."""
    p = Path(path)
    try:
        return _load(p)
    except UsageError:
        if not salvage or not p.is_file():
            raise
        out = _salvage(p)
        if not out.counts:
            raise
        return out


def _load(p: Path) -> Loaded:
    out = Loaded(p)
    for schema, channel, message in _open(p):
        _add(out, channel.topic, schema, channel.message_encoding, message.log_time,
             message.data)
    try:
        with p.open("rb") as f:
            for rec in make_reader(f).iter_metadata():
                out.metadata[rec.name] = dict(rec.metadata)
    except (McapError, OSError, ValueError) as exc:
        raise UsageError(f"{p}: cannot read its metadata ({exc})", field="FILE") from exc
    return out


def _salvage(p: Path) -> Loaded:
    """Records in file order up to the first that cannot be read; streams sorted by
    log time as `_load` gives them."""
    out = Loaded(p, truncated=True)
    schemas: dict[int, mrec.Schema] = {}
    channels: dict[int, mrec.Channel] = {}
    try:
        with p.open("rb") as f:
            for rec in StreamReader(f).records:
                if isinstance(rec, mrec.Schema):
                    schemas[rec.id] = rec
                elif isinstance(rec, mrec.Channel):
                    channels[rec.id] = rec
                elif isinstance(rec, mrec.Metadata):
                    out.metadata[rec.name] = dict(rec.metadata)
                elif isinstance(rec, mrec.Message) and rec.channel_id in channels:
                    c = channels[rec.channel_id]
                    _add(out, c.topic, schemas.get(c.schema_id), c.message_encoding,
                         rec.log_time, rec.data)
    except (McapError, OSError, ValueError, EOFError, struct.error):
        pass  # the damage: what came before it is kept
    for msgs in out.json.values():
        msgs.sort(key=lambda m: m.log_ns)
    return out
