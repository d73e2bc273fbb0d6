"""Configuration: the shipped file matches the models, every key is documented, and bad
files or overrides are rejected naming the file and field."""

from __future__ import annotations

import subprocess
import sys

import pytest
from pydantic import BaseModel

from tests.helpers import ROOT
from virgort.config import (
    VirgoConfig,
    load_config,
    parse_override,
    to_toml,
    with_overrides,
)
from virgort.errors import ConfigError


def test_shipped_virgo_toml_is_the_generated_defaults() -> None:
    """config/virgo.toml is exactly what `virgort config show` prints for the defaults
    (regenerate it with `virgort config show > config/virgo.toml`)."""
    assert (ROOT / "config" / "virgo.toml").read_text() == to_toml(VirgoConfig())


def test_every_key_is_documented_with_a_unit_or_meaning() -> None:
    """Every field of every section has a description."""
    for name, f in VirgoConfig.model_fields.items():
        section = getattr(VirgoConfig(), name)
        if isinstance(section, BaseModel):
            assert type(section).__doc__, name  # a section is documented by its docstring
            for key, sub in type(section).model_fields.items():
                assert sub.description, f"{name}.{key}"
        else:
            assert f.description, name


def test_defaults_follow_the_paper() -> None:
    """Table 2 hardware and the paper's look-ahead rule are the defaults."""
    cfg = VirgoConfig()
    assert cfg.robot.shell_radius_m == 0.03 and cfg.robot.track_m == 0.030
    assert abs(cfg.robot.max_wheel_speed_mps - 0.0623) < 1e-3
    assert cfg.controller.lookahead_min_m == pytest.approx(2 * cfg.robot.diameter_m)
    assert cfg.rates.sensing_hz == 80.0 and cfg.rates.commander_hz == 10.0
    assert cfg.rates.controller_hz == 50.0 and cfg.rates.drivetrain_hz == 100.0


@pytest.mark.parametrize(
    ("text", "value"),
    [("a.b=1", 1), ("a.b=1.5", 1.5), ("a.b=true", True), ("a.b=[1, 2]", [1, 2]),
     ('a.b="x y"', "x y"), ("a.b=bare", "bare")],
)
def test_parse_override_values(text: str, value: object) -> None:
    """--set values are read as TOML, falling back to a bare string."""
    assert parse_override(text) == (["a", "b"], value)


@pytest.mark.parametrize(
    ("override", "field"),
    [
        ("controller.cruise_speed_mps=-1", "controller.cruise_speed_mps"),
        ("detector.no_such_key=1", "detector.no_such_key"),
        ("rates.sensing_hz=fast", "rates.sensing_hz"),
        ("detector.release_ut=99", "detector"),
        ("safety.sensor_max_age_s=inf", "safety.sensor_max_age_s"),
        ("safety.pose_max_age_s=5", "safety.pose_max_age_s"),
        ("controller.cruise_speed_mps=inf", "controller.cruise_speed_mps"),
        ("sim.watchdog_s=nan", "sim.watchdog_s"),
        ("magnets.sensor_offset_m=[nan, 0.0, 0.0]", "magnets.sensor_offset_m"),
    ],
)
def test_bad_override_names_field(override: str, field: str) -> None:
    """An invalid override raises ConfigError whose field names the key."""
    with pytest.raises(ConfigError) as err:
        load_config(None, [override])
    assert err.value.field is not None and err.value.field.startswith(field)


def test_bad_file_names_file_and_field(tmp_path) -> None:
    """A bad value in a file names the file and the dotted field."""
    p = tmp_path / "bad.toml"
    p.write_text("[avoidance]\nbrake_decel_mps2 = 0\n")
    with pytest.raises(ConfigError) as err:
        load_config(p)
    assert str(p) in str(err.value) and err.value.field == "avoidance.brake_decel_mps2"


def test_not_toml_is_a_config_error(tmp_path) -> None:
    """Broken TOML is a ConfigError naming the file, not a traceback."""
    p = tmp_path / "broken.toml"
    p.write_text("[robot\n")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_config(p)


def test_with_overrides_keeps_the_original() -> None:
    """Overrides make a new config; the old one is unchanged (frozen)."""
    a = VirgoConfig()
    b = with_overrides(a, ["controller.cruise_speed_mps=0.02"])
    assert a.controller.cruise_speed_mps == 0.03 and b.controller.cruise_speed_mps == 0.02


def test_config_cli_show_and_check(tmp_path) -> None:
    """`virgort config show --set` prints the override; `config check` exits 2 on a bad
    file with the field in the message, 0 on a good one."""
    run = [sys.executable, "-m", "virgort", "config"]
    out = subprocess.run([*run, "show", "--set", "controller.cruise_speed_mps=0.025"],
                         capture_output=True, text=True, check=True).stdout
    assert "cruise_speed_mps = 0.025" in out
    bad = tmp_path / "bad.toml"
    bad.write_text("[rates]\ncontroller_hz = -5\n")
    res = subprocess.run([*run, "check", str(bad)], capture_output=True, text=True)
    assert res.returncode == 2 and "rates.controller_hz" in res.stderr
    ok = subprocess.run([*run, "check", str(ROOT / "config" / "virgo.toml")],
                        capture_output=True, text=True)
    assert ok.returncode == 0


@pytest.mark.parametrize(
    ("override", "words"),
    [("controller.cruise_speed_mps=0.5", "above the motors"),
     ("avoidance.brake_decel_mps2=3.0", "must not exceed drivetrain.max_decel_mps2")],
)
def test_inconsistent_combinations_are_rejected(override: str, words: str) -> None:
    """Settings no single section can judge (cruise faster than the motors, braking
    harder than an abrupt stop) are rejected with a message naming the keys."""
    with pytest.raises(ConfigError, match=words):
        load_config(None, [override])
