"""Reading a recording back with the `mcap` library (an independent reader: not the
writer's own view of the file): JSON channels as dicts per robot and channel name, the
metadata records, and the sequence gaps of every numbered stream."""

from __future__ import annotations

import json
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mcap.exceptions import McapError
from mcap.reader import make_reader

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


def load(path: str | Path) -> Loaded:
    """Read every message of `path`; UsageError naming FILE if it cannot be read."""
    p = Path(path)
    out = Loaded(p)
    for schema, channel, message in _open(p):
        topic = channel.topic
        out.counts[topic] = out.counts.get(topic, 0) + 1
        if topic not in out.schemas:
            out.schemas[topic] = ("" if schema is None else schema.name,
                                  "" if schema is None else schema.encoding)
        if channel.message_encoding != "json":
            continue
        where = split_topic(topic)
        if where is None:
            continue
        robot, spec = where
        try:
            data = json.loads(message.data)
        except ValueError as exc:
            raise UsageError(f"{p}: a message on {topic} is not JSON ({exc})",
                             field="FILE") from exc
        out.json.setdefault((robot, spec.name), []).append(Message(message.log_time, data))
    try:
        with p.open("rb") as f:
            for rec in make_reader(f).iter_metadata():
                out.metadata[rec.name] = dict(rec.metadata)
    except (McapError, OSError, ValueError) as exc:
        raise UsageError(f"{p}: cannot read its metadata ({exc})", field="FILE") from exc
    return out
