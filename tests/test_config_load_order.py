"""`load_config` validates the file on its own before any `--set` applies: an error in the
file names the file alone, and an override cannot paper over a bad value in it."""

from __future__ import annotations

from pathlib import Path

import pytest

from virgort.config import load_config
from virgort.errors import ConfigError


def _bad_file(tmp_path: Path) -> Path:
    f = tmp_path / "bad.toml"
    f.write_text('[controller]\ncruise_speed_mps = "fast"\n')
    return f


def test_an_error_in_the_file_names_the_file_alone(tmp_path: Path) -> None:
    """With overrides given, a bad value in the file is reported against the file, not
    against "file + --set …"."""
    f = _bad_file(tmp_path)
    with pytest.raises(ConfigError) as err:
        load_config(f, ["sim.seed=3"])
    assert err.value.source == str(f)
    assert err.value.field == "controller.cruise_speed_mps"


def test_an_override_does_not_hide_a_bad_value_in_the_file(tmp_path: Path) -> None:
    """`--set` of the very key that is wrong in the file still leaves the file refused."""
    f = _bad_file(tmp_path)
    with pytest.raises(ConfigError) as err:
        load_config(f, ["controller.cruise_speed_mps=0.03"])
    assert err.value.source == str(f)


def test_a_good_file_with_overrides_loads(tmp_path: Path) -> None:
    """The two-step validation refuses nothing good: file, then overrides on top."""
    f = tmp_path / "good.toml"
    f.write_text("[controller]\ncruise_speed_mps = 0.03\n")
    cfg = load_config(f, ["controller.cruise_speed_mps=0.04"])
    assert cfg.controller.cruise_speed_mps == 0.04
