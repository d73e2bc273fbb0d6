"""The recording's writer and reader: every channel of the table written through
foxglove-sdk and read back by the `mcap` library (not the writer's own view)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from foxglove import messages as fm

from virgort.errors import UsageError
from virgort.messages import Detection, MagSample, PlantStatus, Pose, WheelCommand
from virgort.record import channels as ch
from virgort.record.reader import load
from virgort.record.writer import Recording

S = 1_000_000_000


def _write_all(path: Path) -> None:
    with Recording(path) as r:
        for i in range(1, 4):
            r.mag("r1", MagSample(i * 0.1, i, 1e-5, 2e-5, -4e-5, 0.1), i * S)
            r.pose("r1", Pose(i * 0.1, i, 0.1 * i, 0.0, 0.2, 0.03), i * S)
            r.plant_status("r1", PlantStatus(i * 0.1, i, counters={"contacts": 0}), i * S)
            r.wheels("r1", WheelCommand(i * 0.1, i, 0.03, 0.03, "track"), i * S)
            r.runtime_status("r1", i * 0.1, i, {"mode": "tracking"}, i * S)
            r.event("r1", i * 0.1, i, "mission", {"id": 1}, i * S)
            r.detection("r1", Detection(i * 0.1, i, i == 3, 0.2, 3e-5, 0.05), 0.03, i * S)
            r.wheel_target("r1", i * 0.1, 0.03, 0.03, float("inf"), "track", i * S)
            r.transition("r1", {"t_s": i * 0.1, "from": "tracking", "to": "braking",
                                "reason": "obstacle", "intermediate": (0.4, 0.1)}, i * S)
            r.loops("r1", i * 0.1, {"sensing": {"late_p99_ms": 1.0}}, i * S)
            r.scene("r1", [fm.SceneEntity(frame_id=ch.WORLD_FRAME, id="box")], i * S)
            r.log("r1", "WARNING", "careful", "virgort.runtime", i * S)
        r.config("r1", {"detector": {"threshold_ut": 25.0}})


def test_every_channel_round_trips_through_the_mcap_reader(tmp_path: Path) -> None:
    path = tmp_path / "all.mcap"
    _write_all(path)
    got = load(path)
    topics = {c.topic_for("r1") for c in ch.CHANNELS}
    assert set(got.counts) == topics
    assert all(n == 3 for n in got.counts.values()), got.counts
    for spec in ch.CHANNELS:
        name, enc = got.schemas[spec.topic_for("r1")]
        if spec.foxglove:
            assert (name, enc) == (spec.foxglove, "protobuf")
        else:
            assert spec.schema is not None
            assert (name, enc) == (spec.schema["title"], "jsonschema")
    # every JSON message has the fields its schema requires, and numbered ones their seq
    for (robot, name), msgs in got.json.items():
        schema = ch.BY_NAME[name].schema
        assert schema is not None and robot == "r1"
        for m in msgs:
            assert set(schema["required"]) <= set(m.data), (name, m.data)
    assert [m.data["seq"] for m in got.stream("r1", "mag")] == [1, 2, 3]
    assert got.stream("r1", "mag")[0].data["bz_ut"] == pytest.approx(-40.0)
    assert got.stream("r1", "transitions")[0].data["intermediate"] == [0.4, 0.1]
    assert got.config("r1") == {"detector": {"threshold_ut": 25.0}}
    assert all(v == 0 for v in got.seq_gaps().values())


def test_seq_gaps_count_the_missing_samples(tmp_path: Path) -> None:
    path = tmp_path / "gaps.mcap"
    with Recording(path) as r:
        for i in (1, 2, 5, 6, 9):  # 3, 4, 7, 8 lost
            r.mag("r1", MagSample(i * 0.1, i, 0.0, 0.0, 0.0, 0.0), i * S)
    assert load(path).seq_gaps() == {("r1", "mag"): 4}


def test_a_file_that_is_not_mcap_is_refused_naming_it(tmp_path: Path) -> None:
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"not an mcap file at all")
    with pytest.raises(UsageError, match="not a readable MCAP recording"):
        load(bad)
    with pytest.raises(UsageError, match="no such recording"):
        load(tmp_path / "missing.mcap")


def test_the_json_schemas_are_json() -> None:
    for spec in ch.CHANNELS:
        if spec.schema is not None:
            assert json.loads(json.dumps(spec.schema))["type"] == "object"
