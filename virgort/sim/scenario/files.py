"""Scenario files: reading and validating one (`load_scenario`, `parse_scenario`) and
writing one back as TOML (`scenario_to_toml`, `reproducible_toml`, for
`virgort batch --failures`). Format: docs/scenarios.md."""

from __future__ import annotations

import json
import tomllib
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from pydantic import ValidationError

from virgort.config import (
    VirgoConfig,
    describe_error,
    read_toml,
    strict_json,
    toml_value,
)
from virgort.errors import ConfigError, ScenarioError
from virgort.sim.scenario.model import Scenario


def _describe(err: ValidationError) -> tuple[str, str | None]:
    msg, field = describe_error(err)
    if field == "overrides" or (field or "").startswith("overrides."):
        field = "set" + field.removeprefix("overrides")  # type: ignore[union-attr]
    return msg, field


def parse_scenario(data: dict[str, Any], *, source: str = "scenario") -> Scenario:
    """Validate a scenario dict strictly (as config files: `"0.3"` is not a number);
    errors name `source` and the dotted field."""
    try:
        scen = Scenario.model_validate_json(strict_json(data), strict=True)
    except ConfigError as exc:
        raise ScenarioError(exc.message, source=source, field=exc.field) from exc
    except ValidationError as exc:
        msg, field = _describe(exc)
        raise ScenarioError(msg, source=source, field=field) from exc
    if not scen.name:
        scen = scen.model_copy(update={"name": Path(source).stem})
    return scen


def load_scenario(path: str | Path, base: VirgoConfig | None = None) -> Scenario:
    """Read and validate a scenario file: its keys, its [sim]/[robot]/[set] over `base`
    (default: the built-in config), and its layout (`Scenario.check_layout`)."""
    p = Path(path)
    try:
        data = read_toml(p)
    except ConfigError as exc:
        raise ScenarioError(exc.message, source=str(p)) from exc
    scen = parse_scenario(data, source=str(p))
    try:
        cfg = scen.config(base or VirgoConfig())
    except ScenarioError as exc:
        raise ScenarioError(exc.message, source=str(p), field=exc.field) from exc
    scen.check_layout(cfg, source=str(p))
    return scen


# ---------------------------------------------------------------------------
# Writing a scenario back as TOML (for `virgort batch --failures`)


def _flat(d: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(_flat(v, key + "."))
        else:
            out[key] = v
    return out


def scenario_to_toml(scen: Scenario, *, comments: Sequence[str] = ()) -> str:
    """`scen` as a scenario file that `load_scenario` reads back to an equal Scenario
    (checked here: a value this small writer cannot express is an error, not a wrong
    file). Unset optional keys are left out; [set] keys are written quoted and dotted."""
    lines = [f"# {c}" for c in comments]
    if scen.name:
        lines.append(f"name = {toml_value(scen.name)}")
    if scen.description:
        lines.append(f"description = {toml_value(scen.description)}")

    def table(header: str, values: dict[str, Any]) -> None:
        lines.extend(["", header])
        for k, v in values.items():
            if v is not None:
                lines.append(f"{k} = {toml_value(v)}")

    if scen.robots:
        for r in scen.robots:
            d = r.model_dump()
            wps = d.pop("waypoints")
            table("[[robots]]", d)
            lines.append("waypoints = [" + ", ".join(
                f"{{ x_m = {toml_value(w['x_m'])}, y_m = {toml_value(w['y_m'])} }}"
                for w in wps) + "]")
    else:
        table("[robot]", scen.robot.model_dump())
        for w in scen.waypoints:
            table("[[waypoints]]", w.model_dump())
    for ob in scen.obstacles:
        table("[[obstacles]]", ob.model_dump())
    table("[sim]", scen.sim.model_dump())
    if scen.overrides:
        lines.extend(["", "[set]"])
        for k, v in _flat(scen.overrides).items():
            lines.append(f"{json.dumps(k)} = {toml_value(v)}")
    text = "\n".join(lines) + "\n"
    back = parse_scenario(tomllib.loads(text), source=scen.name or "scenario")
    if back.model_dump() != scen.model_dump():
        raise ScenarioError("cannot be written as TOML faithfully", source=scen.name or None)
    return text


def reproducible_toml(scen: Scenario, cfg: VirgoConfig, *,
                      comments: Sequence[str] = ()) -> str:
    """A scenario file that runs `scen` with exactly `cfg` from the built-in defaults:
    every key where `cfg` differs from them goes into [set] (so a `--config` file,
    the scenario's own [set] and `--set` are all kept), its noise seed into [sim]."""
    ours = _flat(cfg.model_dump(mode="json"))
    defaults = _flat(VirgoConfig().model_dump(mode="json"))
    # The cruise speed always: [robot] would set it otherwise, even to a non-default.
    sets = {k: v for k, v in ours.items() if v is not None and k != "sim.seed"
            and (v != defaults.get(k) or k == "controller.cruise_speed_mps")}
    sim = scen.sim.model_copy(update={"seed": cfg.sim.seed, "mag_noise_ut": None})
    out = scen.model_copy(update={"overrides": sets, "sim": sim})
    text = scenario_to_toml(out, comments=comments)
    if parse_scenario(tomllib.loads(text)).config(VirgoConfig()) != cfg:
        raise ScenarioError("the written file would not give the same config",
                            source=scen.name or None)
    return text
