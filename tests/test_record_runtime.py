"""The runtime's own view recorded: `virgort scenario --record`, `batch
--record-failures DIR` and `virgort run --record`, read back with the `mcap` library."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time

import pytest

from tests.helpers import ROOT, ready
from virgort.config import VirgoConfig
from virgort.detector import Detector
from virgort.harness import load_and_run
from virgort.messages import MagSample
from virgort.record import channels as ch
from virgort.record.reader import load
from virgort.record.writer import sim_ns

SCEN = ROOT / "config" / "scenarios"
PAPER_RIGHT = SCEN / "paper_right.toml"
THRESHOLD = ["detector.threshold_ut=24.0"]  # the default is 25 µT
RUNTIME_VIEW = {c.name for c in ch.CHANNELS}  # a scenario's runtime writes every channel


def virgort(*args: str, timeout: float = 300) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "virgort", *args], capture_output=True,
                          text=True, cwd=ROOT, timeout=timeout)


def _timing_free(summary: dict) -> dict:
    return {k: v for k, v in summary.items() if k not in ("wall_time_s", "realtime_factor")}


@pytest.fixture(scope="module")
def paper_right(tmp_path_factory):
    """paper_right run twice in-process, once recorded: (plain, recorded, loaded file);
    with a threshold of its own, so that the effective config is not the defaults."""
    path = tmp_path_factory.mktemp("rec") / "paper_right.mcap"
    plain = load_and_run(PAPER_RIGHT, overrides=THRESHOLD)
    recorded = load_and_run(PAPER_RIGHT, overrides=THRESHOLD, record=path)
    return plain, recorded, load(path)


def test_scenario_recording_has_every_channel_and_no_gap(paper_right) -> None:
    """Every channel of the table is in the file under /virgo/r1/, with its Foxglove
    schema where it has one, and no numbered stream misses a sequence number."""
    _, _, rec = paper_right
    topics = {c.topic_for("r1"): c for c in ch.CHANNELS}
    assert {topics[t].name for t in rec.counts if t in topics} == RUNTIME_VIEW
    for topic, spec in topics.items():
        if spec.foxglove is not None:
            assert rec.schemas[topic] == (spec.foxglove, "protobuf")
    gaps = rec.seq_gaps()
    assert set(gaps) == {("r1", c.name) for c in ch.CHANNELS if c.seq}
    assert all(n == 0 for n in gaps.values()), gaps


def test_recording_does_not_change_the_run(paper_right) -> None:
    """The scenario's JSON is the same with and without --record (timing aside)."""
    plain, recorded, _ = paper_right
    assert _timing_free(plain.summary()) == _timing_free(recorded.summary())


def test_one_verdict_per_consumed_sample_and_replay_reproduces_them(paper_right) -> None:
    """As many verdicts as samples the sensing task consumed (its own channel counters
    in the last status record), and the detector re-run on the recorded samples and v
    with the recorded config gives every recorded verdict exactly."""
    _, _, rec = paper_right
    mags, dets = rec.stream("r1", "mag"), rec.stream("r1", "detection")
    last = rec.stream("r1", "runtime_status")[-1].data["body"]["channels"]
    assert len(mags) == len(dets) == last["mag"]["received"] == last["detection"]["sent"]
    assert [m.data["seq"] for m in mags] == [d.data["seq"] for d in dets]
    cfg = VirgoConfig.model_validate(rec.config("r1"))
    det = Detector(cfg.detector)
    flagged = 0
    for m, d in zip(mags, dets, strict=True):
        s = m.data
        out = det.update(MagSample(s["t"], s["seq"], s["bx"], s["by"], s["bz"], s["yaw"],
                                   s["yaw_rate"]), d.data["v"])
        assert (out.flagged, out.alpha, out.magnitude) == (
            d.data["flagged"], d.data["alpha"], d.data["magnitude"])
        flagged += out.flagged
    assert flagged > 0  # the obstacle was seen: the comparison covers flagged verdicts


def test_log_times_are_the_times_of_the_events_not_of_the_writes(paper_right) -> None:
    """The taps queue their writes and a flush does them every 0.1 s of simulated time:
    each wheel command and wheel target still has the simulated time it was sent at as
    its log time (its own `t`, to the nanosecond), not the time of the flush."""
    _, _, rec = paper_right
    for name in ("wheels", "wheel_target"):
        msgs = rec.stream("r1", name)
        assert len(msgs) > 1000
        assert [m.log_ns for m in msgs] == [sim_ns(m.data["t"]) for m in msgs], name
        assert [m.data["seq"] for m in msgs] == list(range(1, len(msgs) + 1))


def test_transitions_carry_the_intermediate_waypoint(paper_right) -> None:
    """The protocol's transitions are in the file in order, the turn with its P_I, the
    same P_I as the scenario report's; P_I and the detection point are in the scene."""
    _, recorded, rec = paper_right
    steps = [(m.data["from"], m.data["to"]) for m in rec.stream("r1", "transitions")]
    assert ("tracking", "stopping") in steps or ("tracking", "braking") in steps
    turning = [m.data for m in rec.stream("r1", "transitions") if m.data["to"] == "turning"]
    assert len(turning) == 1
    expect = recorded.summary()["avoidance_events"][0]["intermediate"]
    assert [round(c, 4) for c in turning[0]["intermediate"]] == expect
    assert rec.counts["/virgo/r1/scene"] >= 3  # the world, the detection point, P_I
    kinds = [m.data["kind"] for m in rec.stream("r1", "events")]
    assert kinds.count("transition") == len(steps) and "mission" in kinds


def test_config_and_world_metadata(paper_right) -> None:
    """The effective config (as `config show --json`) and the world are in the file."""
    _, recorded, rec = paper_right
    cfg = rec.config("r1")
    assert cfg is not None
    assert cfg["detector"] == recorded.config.model_dump(mode="json")["detector"]
    assert cfg["detector"]["threshold_ut"] == 24.0
    assert cfg == recorded.config.model_dump(mode="json")
    world = rec.world()
    assert world is not None
    assert [(o["x_m"], o["y_m"], o["size_m"]) for o in world["obstacles"]] == [(0.4, -0.05, 0.08)]
    assert world["robots"][0]["waypoints"] == [[0.8, 0.0]]


def test_record_path_that_cannot_be_written_is_one_line(tmp_path) -> None:
    """A missing folder, a folder as the file: exit 2, one line naming --record."""
    for bad, why in ((tmp_path / "missing" / "x.mcap", "no such directory"),
                     (tmp_path, "is a directory")):
        res = virgort("scenario", str(PAPER_RIGHT), "--quiet", "--record", str(bad))
        assert res.returncode == 2, res.stderr
        assert f"--record {bad}: {why}" in res.stderr and "Traceback" not in res.stderr
        assert len(res.stderr.strip().splitlines()) == 1


def test_scenario_cli_records(tmp_path) -> None:
    """`virgort scenario FILE --record OUT` writes a readable file and the same JSON."""
    out = tmp_path / "run.mcap"
    res = virgort("scenario", str(SCEN / "no_obstacle.toml"), "--json", "--quiet",
                  "--record", str(out))
    assert res.returncode == 0, res.stderr
    rec = load(out)
    assert rec.metadata[ch.META_RECORDING]["kind"] == "scenario"
    poses = rec.stream("r1", "pose")
    # sim time as log time: the last pose is logged at the end of the run
    assert abs(poses[-1].log_ns / 1e9 - json.loads(res.stdout)["sim_time_s"]) < 0.1


def test_batch_records_each_failed_run(tmp_path) -> None:
    """fast_approach with braking off tumbles in every run (as in test_batch_failures):
    `--record-failures DIR` writes runN.mcap beside runN.toml for each, each recording
    showing that run: its obstacles, its config, and the tumble in the plant status."""
    out = tmp_path / "fails"
    res = virgort("batch", str(SCEN / "fast_approach.toml"), "--runs", "2", "--seed", "3",
                  "--jobs", "1", "--json", "--set", "avoidance.stability_speed_mps=0.062",
                  "--record-failures", str(out))
    assert res.returncode == 1, res.stderr
    assert "warning" not in res.stderr
    rep = json.loads(res.stdout)
    assert len(rep["failures"]) == 2
    assert sorted(p.name for p in out.iterdir()) == [
        "run0.mcap", "run0.toml", "run1.mcap", "run1.toml"]
    for row in rep["failures"]:
        rec = load(out / f"run{row['run']}.mcap")
        assert rec.config("r1")["avoidance"]["stability_speed_mps"] == 0.062
        world = rec.world()
        assert [(o["x_m"], o["y_m"]) for o in world["obstacles"]] == [
            (o["x_m"], o["y_m"]) for o in row["obstacles"]]
        assert any(m.data["tumbled"] for m in rec.stream("r1", "plant_status"))
        assert all(n == 0 for n in rec.seq_gaps().values())
        end = max(m.log_ns for m in rec.stream("r1", "pose")) / 1e9
        assert abs(end - row["sim_time_s"]) < 0.1


def test_batch_record_failures_dir_that_is_a_file_is_one_line(tmp_path) -> None:
    f = tmp_path / "afile"
    f.write_text("x")
    res = virgort("batch", str(PAPER_RIGHT), "--runs", "1", "--record-failures", str(f))
    assert res.returncode == 2 and f"--record-failures {f}: cannot create" in res.stderr
    assert "Traceback" not in res.stderr and len(res.stderr.strip().splitlines()) == 1


def test_run_records_its_own_view_over_zenoh(procs, tmp_path) -> None:
    """`virgort run --record` beside `virgort sim` on loopback, a mission for a few
    seconds, SIGINT: exit 0, and the file holds the runtime-only channels, wall time as
    log time (the time of each event, not of its queued write), the effective config
    (the --set flags of the run included), and everything up to the stop."""
    out = tmp_path / "run.mcap"
    t0 = time.time_ns()
    p = procs(run_args=["--record", str(out)])
    ready(p)
    assert p.cmd("goto", "0.3", "0.0").returncode == 0
    time.sleep(3.0)
    run = p.procs["run"]
    run.send_signal(signal.SIGINT)
    assert run.wait(20) == 0
    t1 = time.time_ns()
    rec = load(out)
    assert rec.metadata[ch.META_RECORDING]["kind"] == "runtime"
    names = {name for (robot, name) in rec.json if robot == "r1"}
    runtime_only = {c.name for c in ch.CHANNELS if c.source == "runtime"}
    assert runtime_only <= names, runtime_only - names
    assert {"mag", "pose", "wheels", "events", "runtime_status"} <= names
    # the pose for the 3D panel (PoseInFrame, and the transform) at 25 Hz at most
    frames, poses = rec.counts["/virgo/r1/pose"], len(rec.stream("r1", "pose"))
    assert rec.counts["/virgo/r1/tf"] == frames and 0.15 * poses < frames < 0.5 * poses
    assert len(rec.stream("r1", "mag")) == len(rec.stream("r1", "detection")) > 80
    assert all(t0 <= m.log_ns <= t1 for m in rec.stream("r1", "mag"))
    assert rec.stream("r1", "transitions")[0].data["to"] == "tracking"
    cfg = rec.config("r1")
    assert cfg["robot_id"] == "r1" and cfg["safety"]["sensor_max_age_s"] == 0.3
    # the last status was taken as the runtime ended, the wheels stopped
    last = rec.stream("r1", "runtime_status")[-1].data["body"]
    assert last["wheels"] == {"left_mps": 0.0, "right_mps": 0.0} and not last["running"]
    # what was queued until the end was written (the stop is the last wheel command);
    # no numbered stream misses a message but the samples the sensing task never
    # consumed (its channel counts them as overwritten: docs/recording-runtime.md)
    wheels = rec.stream("r1", "wheels")
    assert (wheels[-1].data["left"], wheels[-1].data["right"]) == (0.0, 0.0)
    gaps = rec.seq_gaps()
    assert gaps[("r1", "mag")] == gaps[("r1", "detection")] <= last["channels"]["mag"]["dropped"]
    assert all(n == 0 for (_, name), n in gaps.items() if name not in ("mag", "detection")), gaps
    # the log time is the wall clock when the command was sent, not when it was written
    # (every 0.1 s): log time minus the command's own stamp stays within a few ms
    offsets = sorted(m.log_ns / 1e9 - m.data["t"] for m in wheels)
    k = len(offsets) // 10
    assert len(offsets) > 100 and offsets[-k] - offsets[k] < 0.02


def test_run_record_path_that_cannot_be_written_is_one_line(tmp_path) -> None:
    bad = tmp_path / "no" / "x.mcap"
    res = virgort("run", "--record", str(bad), timeout=30)
    assert res.returncode == 2 and f"--record {bad}: no such directory" in res.stderr
    assert "Traceback" not in res.stderr and len(res.stderr.strip().splitlines()) == 1


def test_a_failing_write_never_stops_the_control(paper_right, tmp_path, monkeypatch,
                                                 caplog) -> None:
    """Every write of a magnetometer sample raises (as a full disk might): the run is
    the same as without recording, the failure is logged once (not 2900 times), and
    the rest of the file is written and readable."""
    from virgort.record.writer import Recording

    def broken(*_args: object) -> None:
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(Recording, "mag", broken)
    plain, _, _ = paper_right
    path = tmp_path / "broken.mcap"
    with caplog.at_level("ERROR", logger="virgort.record"):
        result = load_and_run(PAPER_RIGHT, overrides=THRESHOLD, record=path)
    assert _timing_free(result.summary()) == _timing_free(plain.summary())
    failed = [r for r in caplog.records if "recording a verdict failed" in r.getMessage()]
    assert len(failed) == 1
    rec = load(path)
    assert not rec.stream("r1", "mag") and len(rec.stream("r1", "pose")) > 1000
    assert rec.stream("r1", "transitions")


def test_multi_robot_scenario_records_every_robot(tmp_path) -> None:
    """multi_robot: each robot's runtime on its own topics with its own config, no
    gaps; the obstacles once, on the first robot's scene."""
    path = tmp_path / "multi.mcap"
    result = load_and_run(SCEN / "multi_robot.toml", record=path)
    rec = load(path)
    ids = [r.robot for r in result.robots]
    assert len(ids) > 1 and rec.robots == sorted(ids)
    for rid in ids:
        assert rec.config(rid) is not None  # (the runtime's own: robot_id is the default)
        assert rec.stream(rid, "detection") and rec.stream(rid, "wheel_target")
    assert all(n == 0 for n in rec.seq_gaps().values())
    assert [r["id"] for r in rec.world()["robots"]] == ids
