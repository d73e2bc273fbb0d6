"""`virgort record` and `virgort view` over real Zenoh on loopback: the recorder keeps
every sample the robot's keys carry (0 lost by sequence number), its file opens in the
`mcap` reader with Foxglove's schemas, and the live view speaks the Foxglove WebSocket
protocol to a real client that decodes the advertised protobuf schema."""

from __future__ import annotations

import base64
import contextlib
import json
import signal
import struct
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
from mcap.reader import make_reader
from websockets.sync.client import connect

from tests.helpers import ROOT, Watch, free_tcp_port, start_mission, wait
from virgort.messages import MagSample, Pose
from virgort.record import channels as ch
from virgort.record.reader import load
from virgort.record.wire import WireRecorder
from virgort.record.writer import Recording
from virgort.transport import codec
from virgort.transport.keys import RobotKeys

pytestmark = [pytest.mark.zenoh]

SCENARIO = str(ROOT / "config" / "scenarios" / "paper_right.toml")
# What a recorder on the wire writes: the keys, the pose again in Foxglove's schemas,
# the transitions out of the events, and the scene (a scenario was given).
WIRE = ("mag", "pose", "pose_in_frame", "tf", "plant_status", "wheels", "runtime_status",
        "events", "transitions", "scene")


def _virgort(*argv: str) -> list[str]:
    return [sys.executable, "-m", "virgort", *argv]


# --------------------------------------------------------------------------- in process


def test_the_recorder_counts_and_skips_what_does_not_decode(zenoh_pair, tmp_path: Path):
    """Garbage on a key is counted as a decode error and skipped; the samples around it
    are written, and a sample missing from the wire shows as a gap in the file."""
    a, b = zenoh_pair
    path = tmp_path / "bad.mcap"
    keys = RobotKeys("r1")
    with Recording(path) as rec:
        wire = WireRecorder(rec, ["r1"])
        wire.subscribe(b)
        time.sleep(0.3)  # routes form
        for seq in (1, 2, 4, 5):  # 3 never sent
            a.put(keys.mag, codec.encode_mag(MagSample(0.1 * seq, seq, 1e-5, 0.0, -4e-5, 0.0)))
            if seq == 2:
                a.put(keys.mag, b'{"t": 0.25, "seq": "three"}')
                a.put(keys.pose, b"\xff not json")
        a.put(keys.pose, codec.encode_pose(Pose(0.5, 1, 0.1, 0.0, 0.0)))
        assert wait(lambda: len(wire._queue) >= 7, 5)
        wire.drain()
        wire.close()
    assert wire.counts["r1/sensor/mag"] == 4 and wire.counts["r1/state/pose"] == 1
    assert wire.decode_errors["r1/sensor/mag"] == 1
    assert wire.decode_errors["r1/state/pose"] == 1
    assert "decode errors 2" in wire.summary()
    got = load(path)
    assert [m.data["seq"] for m in got.stream("r1", "mag")] == [1, 2, 4, 5]
    assert got.seq_gaps()[("r1", "mag")] == 1


# --------------------------------------------------------------------------- processes


@pytest.mark.slow
def test_record_over_zenoh_keeps_every_sample(procs, tmp_path: Path) -> None:
    """sim + run + record on loopback, a goto past an obstacle: the mcap reader opens the
    file, every wire channel is there in its schema, and no numbered stream lost one."""
    p = procs(sim_args=["--scenario", SCENARIO], run_args=["--scenario", SCENARIO])
    out = tmp_path / "wire.mcap"
    live = free_tcp_port()
    p.start("record", ["record", "--robot", "r1", "-o", str(out), "--scenario", SCENARIO,
                       "--duration", "120", "--foxglove", str(live)])
    rec = p.procs["record"]
    assert rec.stderr is not None
    lines = [rec.stderr.readline(), rec.stderr.readline()]  # once it serves and follows
    assert f"ws://127.0.0.1:{live}" in lines[0] and "following r1" in lines[1], lines
    with connect(f"ws://127.0.0.1:{live}", subprotocols=["foxglove.sdk.v1"],
                 open_timeout=5) as ws:  # --foxglove: the same channels, live
        assert json.loads(ws.recv(timeout=5))["op"] == "serverInfo"
    with p.session() as s:
        w = Watch(s, "r1")
        start_mission(p, w, x="0.8")
        assert wait(lambda: any(e.get("to") in ("braking", "stopping") for e in w.events),
                    40), "no detection"
        time.sleep(1.0)
        rec.send_signal(signal.SIGINT)  # a signal closes the file properly, exit 0
        stdout, stderr = rec.communicate(timeout=30)
    assert rec.returncode == 0, stdout + stderr
    assert "decode errors 0; dropped 0" in stdout, stdout
    got = load(out)
    for name in WIRE:
        spec = ch.BY_NAME[name]
        topic = spec.topic_for("r1")
        assert got.counts.get(topic, 0) > 0, (topic, got.counts)
        want = (spec.foxglove, "protobuf") if spec.foxglove else (
            spec.schema["title"] if spec.schema else "", "jsonschema")
        assert got.schemas[topic] == want, topic
    _every_message_decodes(out)
    for (_, name), msgs in got.json.items():  # the fields each JSON schema requires
        required = set((ch.BY_NAME[name].schema or {}).get("required", []))
        assert all(required <= set(m.data) for m in msgs), name
    # every numbered stream in the file, none with a sample missing
    gaps = got.seq_gaps()
    assert {n for (_, n) in gaps} == {n for n in WIRE if ch.BY_NAME[n].seq}
    assert all(v == 0 for v in gaps.values()), gaps
    # the mag stream ran at its rate the whole time (not a handful at the start)
    mags = got.stream("r1", "mag")
    assert (mags[-1].log_ns - mags[0].log_ns) / 1e9 > 8 and len(mags) > 400
    modes = [m.data["to"] for m in got.stream("r1", "transitions")]
    assert "tracking" in modes and {"braking", "stopping"} & set(modes), modes
    assert got.world() is not None and got.world()["obstacles"][0]["kind"] == "box"
    cfg = got.config("r1")
    assert cfg is not None and cfg["controller"]["cruise_speed_mps"] == 0.03
    print(f"\nrecorded {len(mags)} mag samples; {stdout.strip()}")


def _message_class(fds_bytes: bytes, name: str) -> Any:
    """The protobuf message class `name` from a schema (a FileDescriptorSet)."""
    fds = descriptor_pb2.FileDescriptorSet.FromString(fds_bytes)
    pool = descriptor_pool.DescriptorPool()
    for f in fds.file:
        pool.Add(f)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(name))


def _every_message_decodes(path: Path) -> None:
    """Every protobuf message of the file decodes with the schema the file carries."""
    classes: dict[str, Any] = {}
    with path.open("rb") as f:
        for schema, _channel, message in make_reader(f).iter_messages():
            if schema is None or schema.encoding != "protobuf":
                continue
            if schema.name not in classes:
                classes[schema.name] = _message_class(schema.data, schema.name)
            classes[schema.name].FromString(message.data)
    assert set(classes) == {"foxglove.PoseInFrame", "foxglove.FrameTransform",
                            "foxglove.SceneUpdate"}, set(classes)


def _pose_class(schema_b64: str) -> Any:
    """`foxglove.PoseInFrame` from a schema advertised over WebSocket (base64)."""
    return _message_class(base64.b64decode(schema_b64), "foxglove.PoseInFrame")


@pytest.mark.slow
def test_view_streams_the_pose_to_a_foxglove_websocket_client(procs) -> None:
    """`virgort view` serves Foxglove's WebSocket protocol on 127.0.0.1: a client that
    subscribes to the PoseInFrame channel decodes poses whose x grows as the robot drives."""
    p = procs()
    port = free_tcp_port()
    p.start("view", ["view", "--robot", "r1", "--port", str(port)])
    view = p.procs["view"]
    assert view.stderr is not None
    for _ in range(2):  # "Foxglove live view on ..." then "following r1"
        line = view.stderr.readline()
        if "ws://" in line:
            break
    assert f"ws://127.0.0.1:{port}" in line, line
    with p.session() as s:
        w = Watch(s, "r1")
        start_mission(p, w, x="1.0")
        xs: list[float] = []
        with connect(f"ws://127.0.0.1:{port}", subprotocols=["foxglove.sdk.v1"],
                     open_timeout=5) as ws:
            info = json.loads(ws.recv(timeout=5))
            assert info["op"] == "serverInfo"
            channels: dict[str, dict[str, Any]] = {}
            deadline = time.monotonic() + 10
            topic = "/virgo/r1/pose"
            while topic not in channels and time.monotonic() < deadline:
                msg = ws.recv(timeout=5)
                if isinstance(msg, str) and json.loads(msg)["op"] == "advertise":
                    for c in json.loads(msg)["channels"]:
                        channels[c["topic"]] = c
            chan = channels[topic]
            assert (chan["schemaName"], chan["encoding"]) == ("foxglove.PoseInFrame",
                                                              "protobuf")
            pose_in_frame = _pose_class(chan["schema"])
            ws.send(json.dumps({"op": "subscribe",
                                "subscriptions": [{"id": 7, "channelId": chan["id"]}]}))
            deadline = time.monotonic() + 4
            while time.monotonic() < deadline:
                msg = ws.recv(timeout=5)
                if isinstance(msg, str):
                    continue  # more advertisements, status
                op, sub_id, _log_ns = struct.unpack_from("<BIQ", msg)
                assert (op, sub_id) == (1, 7)
                m = pose_in_frame.FromString(msg[13:])
                assert m.frame_id == ch.WORLD_FRAME
                xs.append(m.pose.position.x)
    assert len(xs) > 100, len(xs)  # ~100 Hz for 4 s, less whatever a busy machine delays
    assert xs[-1] - xs[0] > 0.05, (xs[0], xs[-1])  # 0.03 m/s or more for 4 s
    view.send_signal(signal.SIGINT)
    stdout, stderr = view.communicate(timeout=20)
    assert view.returncode == 0, stdout + stderr
    print(f"\nlive view: {len(xs)} poses, x {xs[0]:.3f} → {xs[-1]:.3f} m")


def test_bad_flags_name_the_flag_and_exit_2(tmp_path: Path) -> None:
    """A bad flag or an unwritable file: one line naming it, exit 2, no traceback."""
    cases = [
        (["record", "--robot", "r1"], "-o/--output"),
        (["record", "-o", str(tmp_path / "x.mcap"), "--duration", "-1"], "--duration"),
        (["record", "-o", str(tmp_path / "no" / "x.mcap"), "--duration", "1"], "-o:"),
        (["record", "-o", str(tmp_path / "x.mcap"), "--foxglove", "70000"], "--foxglove"),
        (["record", "-o", str(tmp_path / "x.mcap"), "--robot", "a/b"], "--robot"),
        (["view", "--port", "-3"], "--port"),
        (["view", "--scenario", str(tmp_path / "missing.toml")], "missing.toml"),
    ]
    for argv, names in cases:
        r = subprocess.run(_virgort(*argv), cwd=ROOT, capture_output=True, text=True,
                           timeout=60)
        assert r.returncode == 2, (argv, r.stderr)
        lines = r.stderr.strip().splitlines()
        assert len(lines) == 1 and names in lines[0], (argv, r.stderr)
        assert "Traceback" not in r.stderr



def _advertised(port: int, timeout: float = 15.0) -> set[str]:
    """The topics a Foxglove server on `port` advertises within a second of the first
    (retrying the connection until `timeout`: the daemon may still be starting)."""
    deadline = time.monotonic() + timeout
    while True:
        try:
            with connect(f"ws://127.0.0.1:{port}", subprotocols=["foxglove.sdk.v1"],
                         open_timeout=5) as ws:
                topics: set[str] = set()
                assert json.loads(ws.recv(timeout=5))["op"] == "serverInfo"
                with contextlib.suppress(TimeoutError):
                    while True:
                        m = json.loads(ws.recv(timeout=1.0))
                        if m["op"] == "advertise":
                            topics |= {c["topic"] for c in m["channels"]}
                return topics
        except OSError:
            assert time.monotonic() < deadline, f"nothing serves on {port}"
            time.sleep(0.2)


@pytest.mark.slow
def test_sim_and_run_serve_a_live_view_with_foxglove(procs) -> None:
    """`sim --foxglove PORT` and `run --foxglove PORT` each serve the robot's channels
    (the sim with its scenario's scene) and still exit 0 on SIGINT."""
    ports = free_tcp_port(), free_tcp_port()
    p = procs(sim_args=["--scenario", SCENARIO, "--foxglove", str(ports[0])],
              run_args=["--foxglove", str(ports[1])])
    with p.session() as s:
        w = Watch(s, "r1")
        assert wait(lambda: any(a for _, a in w.runtime_alive), 20), "runtime never came up"
        sim_topics, run_topics = _advertised(ports[0]), _advertised(ports[1])
    for topics in (sim_topics, run_topics):
        assert {"/virgo/r1/pose", "/virgo/r1/tf", "/virgo/r1/sensor/mag"} <= topics, topics
    assert "/virgo/r1/scene" in sim_topics
    for name in ("run", "sim"):
        proc = p.procs[name]
        proc.send_signal(signal.SIGINT)
        stdout, stderr = proc.communicate(timeout=20)
        assert proc.returncode == 0, stdout + stderr


@pytest.mark.slow
def test_a_viewer_records_through_the_secured_router(tmp_path: Path) -> None:
    """With the viewer's credentials (read-only) on the shipped secured router, the
    recorder gets every stream; the runtime's `config` verb does not answer a viewer, so
    the recorded config says it is only the recorder's own."""
    zdir = ROOT / "config" / "zenoh"
    ep = f"tcp/127.0.0.1:{free_tcp_port()}"
    out = tmp_path / "viewer.mcap"

    def role(name: str) -> list[str]:
        return ["--zenoh-config", str(zdir / f"client-{name}.json5"), "--connect", ep]

    def start(*argv: str) -> subprocess.Popen[str]:
        return subprocess.Popen(_virgort(*argv), cwd=ROOT, stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE, text=True)

    procs = [start("router", "--zenoh-config", str(zdir / "router.json5"), "--listen", ep)]
    try:
        host, port = ep.removeprefix("tcp/").rsplit(":", 1)
        assert wait(lambda: _listening(host, int(port)), 15.0), "the router never listened"
        procs.append(start("sim", "--robot", "r1", *role("plant")))
        procs.append(start("run", "--robot", "r1", *role("runtime")))
        rec = start("record", "--robot", "r1", "-o", str(out), "--duration", "8",
                    *role("viewer"))
        procs.append(rec)
        goto = None
        for _ in range(20):  # the runtime needs a moment to come up
            goto = subprocess.run(_virgort("cmd", "--robot", "r1", *role("operator"),
                                           "goto", "0.5", "0"),
                                  cwd=ROOT, capture_output=True, text=True, timeout=30)
            if goto.returncode == 0:
                break
            time.sleep(0.5)
        assert goto is not None and goto.returncode == 0, goto.stderr if goto else ""
        stdout, stderr = rec.communicate(timeout=40)
        assert rec.returncode == 0, stdout + stderr
    finally:
        for p in reversed(procs):
            p.terminate()
        for p in procs:
            with contextlib.suppress(Exception):
                p.communicate(timeout=10)
    got = load(out)
    for name in ("mag", "pose", "plant_status", "wheels", "runtime_status"):
        assert got.stream("r1", name), (name, got.counts)
    assert all(v == 0 for v in got.seq_gaps().values()), got.seq_gaps()
    assert got.metadata[f"{ch.META_CONFIG}/r1"]["source"] == "recorder"


def _listening(host: str, port: int) -> bool:
    import socket

    with socket.socket() as sock:
        return sock.connect_ex((host, port)) == 0
