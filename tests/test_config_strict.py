"""Strict types and meaningful bounds: in files, `--set`, a scenario's [set] and the
run-time `config.set` (Runtime.set_params, which goes through `with_overrides`); and the
command-line face of it: exit 2, one stderr line naming the field, no traceback."""

from __future__ import annotations

import subprocess
import sys

import pytest

from tests.helpers import ROOT
from tests.test_runtime import _setup
from virgort.config import VirgoConfig, load_config, with_overrides
from virgort.errors import ConfigError
from virgort.runtime.clock import run_virtual

PAPER = ROOT / "config" / "scenarios" / "paper_right.toml"


def virgort(*args: str, timeout: float = 120) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "virgort", *args], capture_output=True,
                          text=True, cwd=ROOT, timeout=timeout)


def one_line_error(res: subprocess.CompletedProcess[str], *words: str) -> None:
    """Exit 2, a single stderr line that holds every word, no traceback."""
    assert res.returncode == 2, (res.returncode, res.stderr)
    assert "Traceback" not in res.stderr
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1, res.stderr
    for w in words:
        assert w in lines[0], (w, lines[0])


# (override dict as JSON would give it, the field the error must name)
WRONG_TYPES = [
    ({"controller": {"cruise_speed_mps": "0.04"}}, "controller.cruise_speed_mps"),
    ({"avoidance": {"stability_speed_mps": True}}, "avoidance.stability_speed_mps"),
    ({"avoidance": {"enabled": "false"}}, "avoidance.enabled"),
    ({"avoidance": {"enabled": 0}}, "avoidance.enabled"),
    ({"detector": {"min_run": 3.5}}, "detector.min_run"),
    ({"detector": {"vertical_axis": 1}}, "detector.vertical_axis"),
]


@pytest.mark.parametrize(("changes", "field"), WRONG_TYPES)
def test_with_overrides_refuses_wrong_types(changes: dict, field: str) -> None:
    """A string or a boolean is not a number, a number is not a boolean."""
    with pytest.raises(ConfigError) as err:
        with_overrides(VirgoConfig(), changes)
    assert err.value.field == field


def test_with_overrides_still_takes_ints_for_floats_and_arrays_for_tuples() -> None:
    """JSON has one number type: an integer is a valid float; arrays fill tuples."""
    cfg = with_overrides(VirgoConfig(), {"detector": {"threshold_ut": 30},
                                         "magnets": {"sensor_offset_m": [0, 0.001, 0]},
                                         "avoidance": {"enabled": False}})
    assert cfg.detector.threshold_ut == 30.0 and isinstance(cfg.detector.threshold_ut, float)
    assert cfg.magnets.sensor_offset_m == (0.0, 0.001, 0.0)
    assert cfg.avoidance.enabled is False


# (--set text, field) — values that parse and type-check but mean nothing
NONSENSE = [
    ("detector.threshold_ut=1e300", "detector.threshold_ut"),
    ("detector.threshold_ut=5000", "detector.threshold_ut"),
    ("avoidance.stability_speed_mps=1.0", "avoidance.stability_speed_mps"),
    ("controller.waypoint_zone_m=1000", "controller.waypoint_zone_m"),
    ("avoidance.detour_m=1e6", "avoidance.detour_m"),
    ("controller.lookahead_max_m=1e9", "controller.lookahead_max_m"),
    ("safety.startup_grace_s=1e12", "safety.startup_grace_s"),
    ("safety.target_max_age_s=5", "safety.target_max_age_s"),
    ("zenoh.lease_ms=100000000000", "zenoh.lease_ms"),
    ("serial.watchdog_s=1e9", "serial.watchdog_s"),
    ("sim.seed=-1", "sim.seed"),
    ('magnets.magnet="nosuch"', "magnets.magnet"),
    ("detector.release_ut=99", "detector.release_ut"),
    ("sim.seed=1979-05-27", "sim.seed"),
]


@pytest.mark.parametrize(("override", "field"), NONSENSE)
def test_nonsense_values_are_refused_naming_the_key(override: str, field: str) -> None:
    with pytest.raises(ConfigError) as err:
        load_config(None, [override])
    assert err.value.field == field
    assert len(str(err.value)) < 300  # never the whole config


def test_every_age_is_capped_at_two_seconds() -> None:
    """The README's "maximum input ages are capped at 2 s" holds for every age field."""
    from virgort.config import SafetyConfig

    for name, f in SafetyConfig.model_fields.items():
        if name.endswith("_max_age_s") or name == "startup_grace_s":
            le = [m.le for m in f.metadata if getattr(m, "le", None) is not None]
            assert le == [2.0], name
            with pytest.raises(ConfigError):
                load_config(None, [f"safety.{name}=2.01"])
            load_config(None, [f"safety.{name}=2.0"])


def test_stability_speed_at_the_motor_limit_is_accepted() -> None:
    """The bound leaves "never brake" expressible: the motors' top speed itself."""
    vmax = VirgoConfig().robot.max_wheel_speed_mps
    cfg = load_config(None, [f"avoidance.stability_speed_mps={vmax}"])
    assert cfg.avoidance.stability_speed_mps == vmax


def test_the_same_bounds_hold_in_a_config_file(tmp_path) -> None:
    p = tmp_path / "c.toml"
    p.write_text('[detector]\nthreshold_ut = "30"\n')
    with pytest.raises(ConfigError) as err:
        load_config(p)
    assert err.value.field == "detector.threshold_ut" and str(p) in str(err.value)
    p.write_text("[controller]\nwaypoint_zone_m = 1000\n")
    with pytest.raises(ConfigError) as err:
        load_config(p)
    assert err.value.field == "controller.waypoint_zone_m"


def test_runtime_config_set_is_strict() -> None:
    """`config.set` reaches Runtime.set_params with JSON values: a string, a boolean for
    a number, a number for a boolean and a nonsense threshold are refused, the config is
    unchanged, and a good change still works."""
    cfg = load_config()

    async def main() -> None:
        _clock, _world, _plant, rt = _setup(cfg)
        before = rt.cfg
        for bad, field in [({"controller.cruise_speed_mps": "0.04"}, "cruise_speed_mps"),
                           ({"avoidance.stability_speed_mps": True}, "stability_speed_mps"),
                           ({"detector.threshold_ut": 1e300}, "threshold_ut")]:
            with pytest.raises(ConfigError, match=field):
                rt.set_params(bad)
            assert rt.cfg is before
        assert rt.set_params({"controller.cruise_speed_mps": 0.02})[
            "controller.cruise_speed_mps"] == 0.02

    run_virtual(main())


# ---------------------------------------------------------------------------- CLI


def test_cli_set_number_string_is_refused_and_number_taken() -> None:
    """`--set x=0.04` is a float; `--set x="0.04"` is a string and refused for a number."""
    ok = virgort("config", "show", "--json", "--set", "controller.cruise_speed_mps=0.04")
    assert ok.returncode == 0 and '"cruise_speed_mps": 0.04' in ok.stdout
    one_line_error(virgort("config", "show", "--set", 'controller.cruise_speed_mps="0.04"'),
                   "controller.cruise_speed_mps", "valid number")


def test_cross_field_error_names_key_and_is_short() -> None:
    """B1: the cruise-above-motors error names the key and does not dump the config."""
    res = virgort("config", "show", "--set", "controller.cruise_speed_mps=0.07")
    one_line_error(res, "controller.cruise_speed_mps: ", "above the motors")
    assert "robot_id" not in res.stderr and len(res.stderr) < 300


@pytest.mark.parametrize("content", [bytes(range(256)) * 8, b"\xff\xfe[robot]\n"])
@pytest.mark.parametrize("cmd", [("config", "check", "{f}"), ("config", "show", "--config", "{f}"),
                                 ("scenario", "{f}")])
def test_binary_or_non_utf8_file_is_one_line(tmp_path, content: bytes, cmd) -> None:
    f = tmp_path / "garbage.toml"
    f.write_bytes(content)
    one_line_error(virgort(*[a.format(f=f) for a in cmd]), str(f), "UTF-8")


def test_config_check_refuses_what_the_commands_refuse(tmp_path) -> None:
    """A11: an unknown magnet and a negative seed fail `config check`, not only a run."""
    f = tmp_path / "c.toml"
    f.write_text('[magnets]\nmagnet = "nosuch"\n')
    one_line_error(virgort("config", "check", str(f)), str(f), "magnets.magnet", "nosuch")
    f.write_text("[sim]\nseed = -1\n")
    one_line_error(virgort("config", "check", str(f)), str(f), "sim.seed")


def test_seed_minus_one_on_a_scenario_run_is_one_line() -> None:
    one_line_error(virgort("scenario", str(PAPER), "--set", "sim.seed=-1"), "sim.seed")



@pytest.mark.zenoh
@pytest.mark.slow
def test_config_set_over_zenoh_is_strict() -> None:
    """A5 end to end: a real `virgort run` on a private loopback endpoint refuses
    `config.set` values of the wrong type or beyond their bound (bad_request naming the
    field, exit 2), keeps its value, and still takes a good one."""
    import json
    import os
    import signal

    from virgort.transport.session import free_tcp_port

    common = ["--set", f'zenoh.discovery_endpoint="tcp/127.0.0.1:{free_tcp_port()}"']
    run = subprocess.Popen([sys.executable, "-m", "virgort", "run", "--robot", "r1", *common],
                           cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)

    def cmd(*words: str) -> subprocess.CompletedProcess[str]:
        # A generous reply timeout: the machine is shared and loaded.
        return virgort("cmd", "--robot", "r1", *words, *common, "--set",
                       "commands.reply_timeout_s=15", timeout=120)

    try:
        first = cmd("config", "--json")  # `cmd` retries until the runtime answers
        assert first.returncode == 0, first.stderr
        for body, field in [({"controller.cruise_speed_mps": "0.04"}, "cruise_speed_mps"),
                            ({"avoidance.stability_speed_mps": True}, "stability_speed_mps"),
                            ({"avoidance.enabled": 0}, "avoidance.enabled"),
                            ({"detector.threshold_ut": 1e300}, "threshold_ut"),
                            ({"controller.waypoint_zone_m": 1000}, "waypoint_zone_m")]:
            res = cmd("call", "config", "--payload", json.dumps({"set": body}))
            assert res.returncode == 2 and res.stdout, (body, res.stdout, res.stderr)
            err = json.loads(res.stdout)["error"]
            assert err["code"] == "bad_request" and field in err["field"], err
        now = json.loads(cmd("config", "--json").stdout)
        assert now["data"] == json.loads(first.stdout)["data"]
        ok = cmd("config", "controller.cruise_speed_mps=0.04", "--json")
        assert json.loads(ok.stdout)["data"]["controller.cruise_speed_mps"] == 0.04
    finally:
        os.kill(run.pid, signal.SIGINT)
        run.wait(timeout=30)
