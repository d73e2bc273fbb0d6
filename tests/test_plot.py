"""`virgort plot`: the paper's figures from a recording, whatever channels it holds. The
figures' data (`figures.view.RunView`) is checked against what the recorded run did;
the files are checked to be PNGs. A wire-style recording (no detection channel, no
world, no config) still gives the path with its detection point and P_I, and names what
it lacks."""

from __future__ import annotations

import subprocess
import sys

import pytest

from tests.helpers import ROOT
from tests.recordings import approach_recording
from virgort.figures import view
from virgort.record.reader import load

PNG = b"\x89PNG\r\n\x1a\n"


def virgort(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "virgort", *args], capture_output=True,
                          text=True, cwd=ROOT, timeout=300)


@pytest.fixture(scope="module")
def recs(tmp_path_factory: pytest.TempPathFactory) -> dict:
    d = tmp_path_factory.mktemp("plot")
    own, wire = d / "runtime.mcap", d / "wire.mcap"
    return {"own": own, "wire": wire, "state": approach_recording(own),
            "wire_state": approach_recording(wire, runtime_view=False)}


def _check_points(rv: view.RobotView, state: dict) -> None:
    [(x, y)] = rv.detections
    assert (x, y) == pytest.approx((state["x"], state["y"]), abs=0.002)
    assert rv.intermediates == [pytest.approx(state["pi"])]


def test_runtime_recording_gives_every_figure(recs, tmp_path) -> None:
    """path, field and wheels figures; the path's obstacle, target, detection point
    and intermediate waypoint are the recorded run's."""
    res = virgort("plot", str(recs["own"]), "-o", str(tmp_path))
    assert res.returncode == 0, res.stderr
    for name in ("path", "field", "wheels"):
        assert (tmp_path / f"{name}.png").read_bytes()[:8] == PNG
    run = view.from_recording(load(recs["own"]), ["r1"])
    assert run.missing == []
    assert [o["kind"] for o in run.obstacles] == ["box"]
    [rv] = run.robots
    assert rv.waypoints == [(0.8, 0.0)]
    _check_points(rv, recs["state"])
    assert rv.signal is not None and rv.signal.label == "recorded"
    assert sum(rv.signal.flagged) > 0
    assert [m for _, m in rv.modes] == ["stopping", "turning"]


def test_wire_recording_draws_the_path_and_names_what_is_missing(recs, tmp_path) -> None:
    """No world, config or detection channel: still exit 0 and the path figure with the
    detection point (the pose at the transition) and P_I (the transition event's);
    the field is the detector replayed, said approximate; the gaps on stderr."""
    res = virgort("plot", str(recs["wire"]), "-o", str(tmp_path))
    assert res.returncode == 0, res.stderr
    assert (tmp_path / "path.png").read_bytes()[:8] == PNG
    assert "no world record" in res.stderr and "approximate" in res.stderr
    assert "Traceback" not in res.stderr
    run = view.from_recording(load(recs["wire"]), ["r1"])
    [rv] = run.robots
    _check_points(rv, recs["wire_state"])
    assert rv.signal is not None and "replayed" in rv.signal.label


def test_detection_points_from_the_flag_when_no_transitions(recs, tmp_path) -> None:
    """A recording with neither transitions nor events: the detection point is the pose
    where the (recorded or replayed) flag rose."""
    from virgort.record.reader import Loaded

    full = load(recs["own"])
    bare = Loaded(full.path, {k: v for k, v in full.json.items()
                              if k[1] not in ("transitions", "events")},
                  metadata=full.metadata)
    [rv] = view.from_recording(bare, ["r1"]).robots
    [(x, y)] = rv.detections
    assert (x, y) == pytest.approx((recs["state"]["x"], recs["state"]["y"]), abs=0.002)
    assert rv.intermediates == []


@pytest.mark.parametrize(("args", "names"), [
    (["{missing}", "-o", "{tmp}"], "no such recording"),
    (["{own}", "-o", "/proc/virgort-x"], "-o"),
    (["{own}", "-o", "{tmp}", "--robot", "r9"], "--robot r9"),
])
def test_bad_input_is_one_line_exit_2(recs, tmp_path, args, names) -> None:
    files = {"missing": str(tmp_path / "none.mcap"), "own": str(recs["own"]),
             "tmp": str(tmp_path / "out")}
    res = virgort("plot", *[a.format(**files) for a in args])
    assert res.returncode == 2, res.stderr
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and names in lines[0] and "Traceback" not in res.stderr
    assert res.stdout == ""


# ---------------------------------------------------------------- over the serial bridge


@pytest.mark.hil
@pytest.mark.zenoh
@pytest.mark.slow
def test_plot_of_a_run_over_the_serial_bridge(tmp_path) -> None:
    """mock firmware ↔ pty ↔ bridge ↔ Zenoh ↔ `run --record`: the recording (wall time,
    no world record) gives the path figure with the detection point and the
    intermediate waypoint, and its replay reproduces every verdict the runtime made."""
    from tests.helpers import closing_all
    from tests.test_hil_chain import Chain, _paper_variant

    scen = _paper_variant(tmp_path)
    out = tmp_path / "hil.mcap"
    with closing_all(Chain) as make:
        c = make("hilplot", ["--scenario", str(scen)],
                 ["--scenario", str(scen), "--record", str(out)])
        c.ready()
        assert c.cmd("goto", "0.8", "0.0").returncode == 0
        idle = c.cmd("wait-idle", "--timeout", "60", "--json", timeout=70)
        assert idle.returncode == 0, idle.stdout + idle.stderr
        c.stop_firmware()
    res = virgort("plot", str(out), "-o", str(tmp_path / "fig"), "--scenario", str(scen))
    assert res.returncode == 0, res.stderr
    assert (tmp_path / "fig" / "path.png").read_bytes()[:8] == PNG
    run = view.from_recording(load(out), ["hilplot"], scenario=str(scen))
    [rv] = run.robots
    assert len(rv.detections) >= 1 and len(rv.intermediates) >= 1
    assert rv.waypoints[-1] == pytest.approx((0.8, 0.0))
    assert [o["kind"] for o in run.obstacles] == ["box"]
    # the detection point lies before the cube, on the straight run
    x, y = rv.detections[0]
    assert 0.2 < x < 0.4 and abs(y) < 0.02
    rep = virgort("replay", str(out), "--json")
    import json

    r = json.loads(rep.stdout)
    assert r["verdicts"]["exact"] is True and r["verdicts"]["compared"] > 100
    assert r["encounters"] and all(row["status"] == "same" for row in r["encounters"])


# ---------------------------------------------------------------- demo and scenario runs


def test_an_in_process_run_and_its_recording_give_the_same_figure_data(tmp_path) -> None:
    """`demo`/`scenario --plot` (from the run) and `plot` (from the recording of that
    run) build the same path figure: the same obstacle, target, detection point and P_I."""
    from virgort.harness import load_and_run, shipped_scenario

    out = tmp_path / "paper_right.mcap"
    result = load_and_run(shipped_scenario("paper_right"), record=out)
    a = view.from_result(result)
    b = view.from_recording(load(out), ["r1"])
    assert b.missing == []
    assert a.obstacles == b.obstacles and a.shell_radius_m == b.shell_radius_m
    [ra], [rb] = a.robots, b.robots
    assert ra.waypoints == rb.waypoints == [(0.8, 0.0)]
    assert len(ra.detections) == len(rb.detections) == 1
    assert rb.detections[0] == pytest.approx(ra.detections[0], abs=1e-4)
    assert len(ra.intermediates) == len(rb.intermediates) == 1
    assert rb.intermediates[0] == pytest.approx(ra.intermediates[0], abs=1e-4)


def test_demo_writes_the_recorded_figures(tmp_path) -> None:
    """`virgort demo` keeps its files (NAME.png, NAME.json) and adds each run's
    recording with its field and wheels figures."""
    res = virgort("demo", "--out", str(tmp_path))
    assert res.returncode == 0, res.stderr[-2000:]
    for name in ("paper_right", "paper_left"):
        for tail in (".png", "_field.png", "_wheels.png"):
            assert (tmp_path / f"{name}{tail}").read_bytes()[:8] == PNG
        assert (tmp_path / f"{name}.json").is_file()
        assert load(tmp_path / f"{name}.mcap").stream("r1", "detection")
