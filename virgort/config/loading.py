"""Loading: TOML files, `--set section.key=value` overrides and strict validation,
with errors that name the file (or flag) and the dotted key."""

from __future__ import annotations

import json
import tomllib
from pathlib import Path
from typing import Any

from pydantic import ValidationError

from virgort.config.base import CrossFieldError
from virgort.config.model import VirgoConfig
from virgort.errors import ConfigError


def describe_error(err: ValidationError) -> tuple[str, str | None]:
    """(message, dotted field) of the first error: one line, never the whole input.

    A `CrossFieldError` names its own key; any other input is shown only when it is a
    single value (a table or list is cut to 60 characters)."""
    first = err.errors()[0]
    loc = [str(p) for p in first["loc"]]
    more = len(err.errors()) - 1
    cause = first.get("ctx", {}).get("error")
    if isinstance(cause, CrossFieldError):
        loc.append(cause.field)
        msg = str(cause)
    else:
        msg = first["msg"]
        if "input" in first and first["type"] != "missing":
            got = repr(first["input"])
            msg += f"; got {got if len(got) <= 60 else got[:57] + '...'}"
    if more:
        msg += f" (and {more} more)"
    return msg, ".".join(loc) or None


def _describe(err: ValidationError, source: str) -> ConfigError:
    msg, field = describe_error(err)
    return ConfigError(msg, source=source, field=field)


def strict_json(data: Any, path: str = "") -> str:
    """`data` as JSON text for strict validation. TOML values JSON has no type for
    (dates, times) are refused here, naming the dotted key."""
    def check(v: Any, where: str) -> None:
        if isinstance(v, dict):
            for k, x in v.items():
                check(x, f"{where}.{k}" if where else str(k))
        elif isinstance(v, (list, tuple)):
            for i, x in enumerate(v):
                check(x, f"{where}.{i}" if where else str(i))
        elif v is not None and not isinstance(v, (bool, int, float, str)):
            raise ConfigError(f"a {type(v).__name__} is not a setting (give a number, "
                              "boolean, string or array)", field=where or None)

    check(data, path)
    return json.dumps(data, ensure_ascii=False)


def read_toml(path: str | Path) -> dict[str, Any]:
    """Parse a TOML file, turning every failure into a ConfigError naming the file."""
    p = Path(path)
    try:
        with p.open("rb") as fh:
            return tomllib.load(fh)
    except UnicodeDecodeError as exc:
        raise ConfigError(f"not a text file (TOML must be UTF-8; byte {exc.object[exc.start]:#04x}"
                          f" at offset {exc.start} is not)", source=str(p)) from exc
    except FileNotFoundError as exc:
        raise ConfigError("file not found", source=str(p)) from exc
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"not valid TOML: {exc}", source=str(p)) from exc
    except OSError as exc:
        raise ConfigError(f"cannot read: {exc}", source=str(p)) from exc


def parse_override(text: str) -> tuple[list[str], Any]:
    """`section.key=value` → (["section", "key"], value). The value is read as TOML
    (so `true`, `1.5`, `[1, 2]`, `"text"`), falling back to a bare string."""
    if "=" not in text:
        raise ConfigError("expected section.key=value", source=f"--set {text}")
    key, raw = text.split("=", 1)
    path = [k.strip() for k in key.strip().split(".")]
    if not all(path):
        raise ConfigError("empty key", source=f"--set {text}")
    try:
        value = tomllib.loads(f"v = {raw.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw.strip()
    return path, value


def apply_overrides(data: dict[str, Any], overrides: list[str] | tuple[str, ...]) -> None:
    for text in overrides:
        path, value = parse_override(text)
        node = data
        for k in path[:-1]:
            child = node.setdefault(k, {})
            if not isinstance(child, dict):
                raise ConfigError(f"{k} is not a section", source=f"--set {text}")
            node = child
        node[path[-1]] = value


def merge(base: dict[str, Any], top: dict[str, Any]) -> dict[str, Any]:
    out = dict(base)
    for k, v in top.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = merge(out[k], v)
        else:
            out[k] = v
    return out


def build_config(data: dict[str, Any], *, source: str = "config") -> VirgoConfig:
    """Validate `data` strictly (see the module doc); errors name `source` and the field."""
    try:
        text = strict_json(data)
    except ConfigError as exc:
        raise ConfigError(exc.message, source=source, field=exc.field) from exc
    try:
        cfg = VirgoConfig.model_validate_json(text, strict=True)
    except ValidationError as exc:
        raise _describe(exc, source) from exc
    # The catalogue imports `virgort.config` (for `read_toml`), and the sections' defaults
    # are built at import time, so the magnet's name is checked here rather than in
    # MagnetsConfig.
    from virgort.magnetics.catalog import CATALOG

    if cfg.magnets.magnet not in CATALOG:
        raise ConfigError(f"unknown magnet {cfg.magnets.magnet!r} (known: "
                          f"{', '.join(sorted(CATALOG))})", source=source, field="magnets.magnet")
    return cfg


def load_config(
    path: str | Path | None = None, overrides: list[str] | tuple[str, ...] = ()
) -> VirgoConfig:
    """Defaults, then the file (if any), then the overrides. The file is validated on
    its own first, so an error in it names the file alone; then the whole, once more,
    with the overrides applied."""
    data: dict[str, Any] = read_toml(path) if path else {}
    source = str(path) if path else "defaults"
    build_config(data, source=source)
    if overrides:
        apply_overrides(data, overrides)
        source += " + --set " + " ".join(overrides)
    return build_config(data, source=source)


def with_overrides(
    cfg: VirgoConfig, overrides: dict[str, Any] | list[str], *, source: str | None = None
) -> VirgoConfig:
    """A copy of `cfg` with overrides (a nested dict or a list of `section.key=value`),
    validated strictly like a file: `"0.04"` or `true` is not a number, `0` is not a
    boolean (`config.set` over Zenoh comes through here). `source` names them in errors."""
    data = cfg.model_dump(mode="json")
    if isinstance(overrides, dict):
        data = merge(data, overrides)
        source = source or "overrides"
    else:
        apply_overrides(data, overrides)
        source = source or "--set " + " ".join(overrides)
    return build_config(data, source=source)
