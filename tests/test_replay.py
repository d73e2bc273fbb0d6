"""`virgort replay`: the detector re-run over a recording reproduces the recorded
verdicts with the recorded parameters, reports a raised threshold's encounter as missed,
tells a tampered verdict apart, works approximately on a wire recording, and refuses bad
input in one line. Recordings are written by tests/recordings.py (sim + real Detector)."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import pytest

from tests.helpers import ROOT
from tests.recordings import approach_recording
from virgort.messages import Detection
from virgort.record.encounters import Encounter, encounters, pair
from virgort.record.reader import load

OWN = ("detector.threshold_ut=22.0", "detector.smooth_samples=5", "detector.lag_samples=36")


def virgort(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "virgort", *args], capture_output=True,
                          text=True, cwd=ROOT, timeout=300)


@pytest.fixture(scope="module")
def recs(tmp_path_factory: pytest.TempPathFactory) -> dict:
    d = tmp_path_factory.mktemp("rec")
    own = d / "runtime.mcap"
    wire = d / "wire.mcap"
    tampered = d / "tampered.mcap"
    # not the defaults, so a replay that ignored the recorded config would differ
    state = approach_recording(own, overrides=OWN)
    approach_recording(wire, runtime_view=False)
    # the 5th flagged sample's recorded α, one ulp off
    flagged = [m.data["seq"] for m in load(own).stream("r1", "detection") if m.data["flagged"]]
    approach_recording(tampered, tamper_seq=flagged[4], overrides=OWN)
    return {"own": own, "wire": wire, "tampered": tampered, "state": state,
            "tampered_seq": flagged[4]}


def _json(res: subprocess.CompletedProcess[str]) -> dict:
    assert res.returncode == 0, res.stderr[-2000:]
    return json.loads(res.stdout)


def test_own_parameters_reproduce_every_recorded_verdict(recs) -> None:
    """With the recorded config, every per-sample verdict is bit-for-bit the recorded
    one, and the one encounter rises on the same sample with the same α, |ΔB|, distance."""
    r = _json(virgort("replay", str(recs["own"]), "--json"))
    v = r["verdicts"]
    assert r["config"] == "recording" and not r["approximate"]
    assert v["compared"] == r["samples"] > 500 and v["mismatches"] == 0 and v["exact"] is True
    [row] = r["encounters"]
    assert row["status"] == "same"
    assert row["recorded"] == row["replayed"]
    assert row["recorded"]["t_s"] == pytest.approx(recs["state"]["flag_t"], abs=1e-6)
    assert row["recorded"]["alpha_deg"] == round(math.degrees(recs["state"]["alpha"]), 2)


def test_threshold_above_the_peak_reports_the_encounter_missed(recs) -> None:
    """`--set detector.threshold_ut=` above the recorded peak |ΔB|: missed, nothing new,
    and the per-sample check says the verdicts now differ."""
    peak_ut = max(m.data["magnitude_ut"] for m in load(recs["own"]).stream("r1", "detection"))
    thr = math.ceil(peak_ut) + 5
    r = _json(virgort("replay", str(recs["own"]), "--json",
                      "--set", f"detector.threshold_ut={thr}"))
    assert r["overrides"] == [f"detector.threshold_ut={thr}"]
    assert [row["status"] for row in r["encounters"]] == ["missed"]
    assert r["missed"] == 1 and r["new"] == 0
    assert r["verdicts"]["exact"] is False
    assert r["verdicts"]["first_mismatch"]["field"] == "flagged"


def test_table_says_missed_and_whether_verdicts_matched(recs) -> None:
    """The default output is a table with the status and a verdict line."""
    same = virgort("replay", str(recs["own"]))
    assert same.returncode == 0, same.stderr
    assert " same " in same.stdout and "every one matched exactly" in same.stdout
    missed = virgort("replay", str(recs["own"]), "--set", "detector.threshold_ut=1000")
    assert " missed " in missed.stdout and "differ" in missed.stdout


def test_a_changed_recorded_verdict_is_found(recs) -> None:
    """One recorded α one ulp off: exactly one mismatch, at that sample, in alpha."""
    r = _json(virgort("replay", str(recs["tampered"]), "--json"))
    v = r["verdicts"]
    assert v["mismatches"] == 1 and v["exact"] is False
    assert v["first_mismatch"]["seq"] == recs["tampered_seq"]
    assert v["first_mismatch"]["field"] == "alpha"


def test_wire_recording_replays_approximately_against_the_transitions(recs) -> None:
    """No detection channel and no config: speed from the poses (said approximate),
    defaults, and the recorded encounter taken from the transition event, matched."""
    r = _json(virgort("replay", str(recs["wire"]), "--json"))
    assert r["approximate"] and r["speed_source"] == "pose"
    assert r["recorded_source"] == "transitions" and r["verdicts"]["exact"] is None
    [row] = r["encounters"]
    assert row["status"] == "same", row
    assert any("approximate" in n for n in r["notes"])


def test_replay_plot_draws_the_replayed_field(recs, tmp_path) -> None:
    res = virgort("replay", str(recs["own"]), "--plot", str(tmp_path / "fig"))
    assert res.returncode == 0, res.stderr
    png = tmp_path / "fig" / "replay_r1.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize(("args", "names"), [
    (["{missing}"], "no such recording"),
    (["{garbage}"], "garbage.mcap"),
    (["{own}", "--robot", "r9"], "--robot r9"),
    (["{own}", "--set", "controller.cruise_speed_mps=0.01"], "controller.cruise_speed_mps"),
    (["{own}", "--set", "detector.threshold_ut=abc"], "detector.threshold_ut"),
    (["{own}", "--set", "detector.no_such_key=1"], "no_such_key"),
    (["{own}", "--set", "detector.threshold_ut"], "--set"),
    (["{own}", "--plot", "/proc/virgort-x"], "--plot"),
])
def test_bad_input_is_one_line_exit_2(recs, tmp_path, args, names) -> None:
    """A missing or corrupt file, a robot not in it, a non-detector or bad --set, an
    unwritable --plot: exit 2, one line naming it, no traceback, no report."""
    garbage = tmp_path / "garbage.mcap"
    garbage.write_bytes(b"\x89MCAP0\r\n" + bytes(range(256)) * 4)
    files = {"missing": str(tmp_path / "none.mcap"), "garbage": str(garbage),
             "own": str(recs["own"])}
    res = virgort("replay", *[a.format(**files) for a in args])
    assert res.returncode == 2, (res.returncode, res.stderr[-1500:])
    assert "Traceback" not in res.stderr
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and names in lines[0], res.stderr
    assert res.stdout == ""


# ---------------------------------------------------------------- the pure parts


def _v(flags: str) -> list[Detection]:
    return [Detection(i * 0.1, i, f == "1", 0.1 * i, 1e-6 * (i + 1), 0.05)
            for i, f in enumerate(flags)]


@pytest.mark.parametrize(("flags", "spans"), [
    ("0000", []),
    ("0110", [(1, 2)]),
    ("1100111", [(0, 1), (4, 6)]),
    ("1", [(0, 0)]),
])
def test_encounters_are_rise_to_fall(flags, spans) -> None:
    got = encounters(_v(flags), [i * 0.1 for i in range(len(flags))])
    assert [(e.first, e.last) for e in got] == spans
    for e in got:  # α, |ΔB| of the rising sample, peak over the span
        assert e.alpha == pytest.approx(0.1 * e.first)
        assert e.peak == pytest.approx(1e-6 * (e.last + 1))


def _e(first: int, last: int, alpha: float = 0.0) -> Encounter:
    return Encounter(first, last, first * 0.1, alpha, 1e-5, 0.05, 1e-5)


@pytest.mark.parametrize(("rec", "rep", "statuses"), [
    ([_e(3, 9)], [_e(3, 9)], ["same"]),
    ([_e(3, 9)], [_e(5, 12)], ["differs"]),
    ([_e(3, 9)], [_e(3, 9, alpha=0.2)], ["differs"]),
    ([_e(3, 9)], [], ["missed"]),
    ([], [_e(3, 9)], ["new"]),
    ([_e(3, 9)], [_e(20, 25)], ["missed", "new"]),
    ([_e(3, 9), _e(30, 40)], [_e(31, 35)], ["missed", "differs"]),
])
def test_pairing_table(rec, rep, statuses) -> None:
    assert [r.status for r in pair(rec, rep)] == statuses


# ---------------------------------------------------------------- a scenario recording


@pytest.fixture(scope="module")
def paper(tmp_path_factory: pytest.TempPathFactory):
    out = tmp_path_factory.mktemp("paper") / "paper_right.mcap"
    res = virgort("scenario", str(ROOT / "config/scenarios/paper_right.toml"), "--quiet",
                  "--record", str(out))
    assert res.returncode == 0, res.stderr
    return out


def test_paper_right_recording_replays_exactly(paper) -> None:
    """`virgort scenario paper_right --record`: with its own parameters every recorded
    verdict comes back (flag, α, |ΔB|, distance as written), the encounter is `same`."""
    r = _json(virgort("replay", str(paper), "--json"))
    assert r["config"] == "recording" and r["speed_source"] == "detection"
    assert r["verdicts"]["exact"] is True and r["verdicts"]["compared"] == r["samples"] > 2000
    assert [row["status"] for row in r["encounters"]] == ["same"]
    rec = r["encounters"][0]["recorded"]
    assert rec["alpha_deg"] < 0  # the cube is at the right front


def test_paper_right_threshold_above_the_peak_is_missed(paper) -> None:
    peak_ut = max(m.data["magnitude_ut"] for m in load(paper).stream("r1", "detection"))
    r = _json(virgort("replay", str(paper), "--json",
                      "--set", f"detector.threshold_ut={math.ceil(peak_ut) + 1}"))
    assert [row["status"] for row in r["encounters"]] == ["missed"]


def test_config_keys_of_another_version(tmp_path) -> None:
    """A recorded config with a key this version lacks outside `detector` still replays
    exactly (only the detector section is taken); one inside `detector` is refused in
    one line naming it."""
    other = tmp_path / "other.mcap"
    approach_recording(other, seconds=12.0, config_extra={"zenoh": {"future_knob": 16}})
    r = _json(virgort("replay", str(other), "--json"))
    assert r["config"] == "recording" and r["verdicts"]["exact"] is True
    bad = tmp_path / "bad.mcap"
    approach_recording(bad, seconds=12.0, config_extra={"detector": {"future_knob": 1}})
    res = virgort("replay", str(bad))
    assert res.returncode == 2 and "detector.future_knob" in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1 and "Traceback" not in res.stderr


def test_a_recording_cut_short_is_replayed_up_to_the_damage(paper, tmp_path) -> None:
    """A file whose writer never closed it (cut at 60 %): the verdicts before the cut
    still come back exactly, and the report says the file ends early; a file with no
    readable record stays an error."""
    data = paper.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) * 6 // 10])
    r = _json(virgort("replay", str(cut), "--json"))
    assert any("ends early" in n for n in r["notes"])
    assert r["verdicts"]["exact"] is True and 500 < r["verdicts"]["compared"] < 2900
    res = virgort("plot", str(cut), "-o", str(tmp_path / "fig"))
    assert res.returncode == 0 and "ends early" in res.stderr, res.stderr
    stub = tmp_path / "stub.mcap"
    stub.write_bytes(data[:40])
    res = virgort("replay", str(stub))
    assert res.returncode == 2 and "stub.mcap" in res.stderr


def test_which_robot() -> None:
    """The only robot by default; with several, --robot must name one of them."""
    from pathlib import Path

    from virgort.errors import UsageError
    from virgort.record.reader import Loaded, Message
    from virgort.record.replay import robot_of

    one = Loaded(Path("f.mcap"), {("a", "mag"): [Message(0, {})]})
    two = Loaded(Path("f.mcap"), {("a", "mag"): [Message(0, {})], ("b", "mag"): []})
    assert robot_of(one, None) == "a" and robot_of(two, "b") == "b"
    with pytest.raises(UsageError, match="holds robots a, b; name one"):
        robot_of(two, None)
    with pytest.raises(UsageError, match=r"--robot c: not in f\.mcap"):
        robot_of(two, "c")
