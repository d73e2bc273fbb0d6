"""Zenoh sessions: a zenoh.Config built from `ZenohConfig` and the usual Zenoh CLI flags.

Every session virgort opens comes from here, so every one has multicast scouting off,
a short lease (a frozen peer is seen in about a second) and, by default, loopback-only
endpoints. A config file loads first; virgort's settings and the flags override it.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any, NamedTuple

import zenoh

from virgort.errors import TransportError

if TYPE_CHECKING:
    from virgort.config import ZenohConfig

ZENOH_DATA_QUEUE = 2  # Zenoh's own default for transport/link/tx/queue/size/data


class ZenohSettings(NamedTuple):
    """The `[zenoh]` section as plain values, with the fields set on purpose
    (`explicit`, which counts only over a `config_file`). What a session needs, built
    without the config model (pydantic), so that `virgort cmd` and `virgort watch` start
    fast (a NamedTuple: `dataclasses` alone would add a sixth to that start-up). The
    defaults are `ZenohConfig`'s (tests/test_startup.py holds them equal)."""

    mode: str = "peer"
    connect: tuple[str, ...] = ()
    listen: tuple[str, ...] = ()
    discovery_endpoint: str = "tcp/127.0.0.1:7447"
    multicast_scouting: bool = False
    gossip_scouting: bool = True
    lease_ms: int = 1000
    tx_queue_batches: int = 16
    config_file: str | None = None
    explicit: frozenset[str] = frozenset()


_DEFAULTS = ZenohSettings()
FIELDS = tuple(n for n in ZenohSettings._fields if n != "explicit")


def _differing(zc: ZenohConfig | ZenohSettings) -> set[str]:
    return {n for n in FIELDS if getattr(zc, n) != getattr(_DEFAULTS, n)}


def settings_of(zc: ZenohConfig | ZenohSettings) -> ZenohSettings:
    """`zc` as plain settings; a `ZenohConfig`'s explicit fields are those it was given."""
    if isinstance(zc, ZenohSettings):
        return zc
    return ZenohSettings(**{n: getattr(zc, n) for n in FIELDS},
                         explicit=frozenset(zc.model_fields_set))


def _get(conf: zenoh.Config, key: str) -> Any:
    try:
        return json.loads(conf.get_json(key))
    except Exception:  # an unknown key in this zenoh version
        return None


def add_session_args(parser: argparse.ArgumentParser) -> None:
    """The flags of Zenoh's own tools: --mode, --connect, --listen, --zenoh-config."""
    g = parser.add_argument_group("zenoh")
    g.add_argument("--mode", "-m", choices=["peer", "client", "router"], default=None,
                   help="Zenoh session mode (default from config: peer)")
    g.add_argument("--connect", "-e", action="append", default=None, metavar="ENDPOINT",
                   help="endpoint to connect to, e.g. tcp/127.0.0.1:7447 (repeatable)")
    g.add_argument("--listen", "-l", action="append", default=None, metavar="ENDPOINT",
                   help="endpoint to listen on, e.g. tcp/127.0.0.1:7448 (repeatable)")
    g.add_argument("--zenoh-config", default=None, metavar="FILE.json5",
                   help="Zenoh JSON5 config loaded first; flags override it")
    g.add_argument("--no-multicast-scouting", action="store_true",
                   help="keep multicast scouting off (it is off unless the config enables it)")


def _flag_changes(args: argparse.Namespace) -> dict[str, Any]:
    changes: dict[str, Any] = {}
    if getattr(args, "mode", None):
        changes["mode"] = args.mode
    if getattr(args, "connect", None):
        changes["connect"] = tuple(args.connect)
    if getattr(args, "listen", None):
        changes["listen"] = tuple(args.listen)
    if getattr(args, "zenoh_config", None):
        changes["config_file"] = args.zenoh_config
    if getattr(args, "no_multicast_scouting", False):
        changes["multicast_scouting"] = False
    return changes


def zenoh_config_from_args(base: ZenohConfig, args: argparse.Namespace) -> ZenohConfig:
    """`base` with whatever session flags were given on the command line."""
    from virgort.config import ZenohConfig

    # Rebuilt so that "set" means set on purpose: what differs from the built-in defaults
    # (TOML, --set) plus every flag given, even one equal to a default (--mode peer over
    # a client file). A config that went through a --set has all its fields marked set.
    data = {n: getattr(base, n) for n in _differing(base)}
    data.update(_flag_changes(args))
    return ZenohConfig.model_validate(data)


def settings_from_args(base: ZenohConfig | ZenohSettings,
                       args: argparse.Namespace) -> ZenohSettings:
    """`zenoh_config_from_args` without the config model: the same values and the same
    fields set on purpose (what differs from the defaults, and every flag given)."""
    changes = _flag_changes(args)
    values = {n: getattr(base, n) for n in FIELDS} | changes
    return ZenohSettings(**values, explicit=frozenset(_differing(base) | set(changes)))


def _insert(conf: zenoh.Config, key: str, value: Any) -> None:
    try:
        conf.insert_json5(key, json.dumps(value))
    except Exception as exc:  # zenoh raises its own ZError (and ValueError on bad JSON)
        raise TransportError(f"zenoh config {key}={value!r} refused: {_zenoh_words(exc)}"
                             ) from exc


def _zenoh_words(exc: BaseException) -> str:
    """The human part of a Zenoh error: its inner message, no Rust source paths."""
    text = str(exc)
    inner = re.search(r'msg: "(.*?)"', text)
    if inner:
        text = inner.group(1)
    return _RUST_WHERE.sub("", text).strip().rstrip(".")


def build_zenoh_config(
    zc: ZenohConfig | ZenohSettings,
    *,
    listen: Sequence[str] | None = None,
    connect: Sequence[str] | None = None,
) -> zenoh.Config:
    """A zenoh.Config for `zc`; `listen`/`connect` (when given) replace zc's endpoints."""
    zc = settings_of(zc)
    if zc.config_file:
        try:
            conf = zenoh.Config.from_file(zc.config_file)
        except Exception as exc:
            raise TransportError(f"cannot load zenoh config {zc.config_file}: {exc}") from exc
    else:
        conf = zenoh.Config()
    # Over a file, only what was set explicitly (flags, --set, TOML) overrides it (see
    # `zenoh_config_from_args`; a config with every field marked set, as any re-validated
    # one is, counts only what differs from the defaults).
    fields = set(FIELDS)
    explicit = set(zc.explicit) if zc.config_file else fields
    if explicit == fields and zc.config_file:
        explicit = _differing(zc)
    if "mode" in explicit:
        _insert(conf, "mode", zc.mode)
    lis = list(listen if listen is not None else zc.listen)
    con = list(connect if connect is not None else zc.connect)
    if lis or not zc.config_file:
        _insert(conf, "listen/endpoints", lis)
    if con or not zc.config_file:
        _insert(conf, "connect/endpoints", con)
    # ...except multicast scouting: it leaves the loopback, so only virgort's own
    # setting (off by default) decides, whatever a file says.
    _insert(conf, "scouting/multicast/enabled", bool(zc.multicast_scouting))
    if "gossip_scouting" in explicit:
        _insert(conf, "scouting/gossip/enabled", bool(zc.gossip_scouting))
    if "lease_ms" in explicit:
        _insert(conf, "transport/link/tx/lease", int(zc.lease_ms))
    # Each express sample (mag, pose, wheels) is a batch of its own: Zenoh's two slots
    # fill in ~10 ms at the plant's rates, and a sender (or a router forwarding) held
    # up that long on a loaded machine then drops (congestion control DROP), seen as
    # seq gaps. So over a file too, unless the file sizes the queue itself.
    queue = "transport/link/tx/queue/size/data"
    if "tx_queue_batches" in explicit or _get(conf, queue) == ZENOH_DATA_QUEUE:
        _insert(conf, queue, int(zc.tx_queue_batches))
    return conf


_RUST_WHERE = re.compile(r"\s+at\s+\S+\.rs:\d+(:\d+)?")


def _secured(conf: zenoh.Config) -> str | None:
    """"user/password" or "TLS" when `conf` authenticates that way, else None."""
    def get(key: str) -> Any:
        try:
            return json.loads(conf.get_json(key))
        except Exception:  # an unknown key in this zenoh version: not configured
            return None

    tls = get("transport/link/tls") or {}
    if isinstance(tls, dict) and any(tls.get(k) for k in (
            "root_ca_certificate", "connect_certificate", "listen_certificate")):
        return "TLS"
    if get("transport/auth/usrpwd/user"):
        return "user/password"
    return None


def _missing_tls_files(conf: zenoh.Config) -> list[str]:
    """The TLS certificate and key files the config names and that do not exist."""
    import os

    try:
        tls = json.loads(conf.get_json("transport/link/tls")) or {}
    except Exception:
        return []
    names = ("root_ca_certificate", "connect_certificate", "connect_private_key",
             "listen_certificate", "listen_private_key")
    return [str(tls[k]) for k in names
            if isinstance(tls.get(k), str) and not os.path.exists(tls[k])]


def explain_open_error(conf: zenoh.Config, exc: BaseException) -> str:
    """Zenoh's open error in words for a user: no Rust source paths, and a hint when
    the session authenticates (a wrong password or certificate only shows as
    "Unable to connect")."""
    msg = _RUST_WHERE.sub("", str(exc)).strip()
    missing = _missing_tls_files(conf)
    if missing:
        return (f"cannot open zenoh session: TLS file(s) not found: {', '.join(missing)} "
                f"({msg})")
    how = _secured(conf)
    if how is not None and "connect" in msg.lower():
        what = "the user and password" if how == "user/password" else "the certificates"
        msg += (f" (the router refused the session or is not there: {how} authentication "
                f"failed? check {what} in the zenoh config)")
    return f"cannot open zenoh session: {msg}"


def _open(conf: zenoh.Config) -> zenoh.Session:
    try:
        return zenoh.open(conf)
    except Exception as exc:
        raise TransportError(explain_open_error(conf, exc)) from exc


def _info(msg: str, *args: object) -> None:
    """Log at info level if logging is in use. Importing `logging` costs `virgort cmd` a
    tenth of its start-up, and unless something set logging up an info line goes
    nowhere anyway."""
    logging = sys.modules.get("logging")
    if logging is not None:
        logging.getLogger(__name__).info(msg, *args)


def open_session(zc: ZenohConfig | ZenohSettings) -> zenoh.Session:
    """Open a session. With no endpoints anywhere (no flags, no file), the first process
    on the machine takes `discovery_endpoint` and later ones connect to it: processes
    find each other with every packet on loopback and no multicast."""
    auto = not zc.listen and not zc.connect and not zc.config_file
    if not auto:
        if zc.mode == "peer" and zc.connect and not zc.listen and not zc.config_file:
            # A peer that only connects cannot be reached by the other peers gossip
            # tells it about (Zenoh links peers directly): give it a loopback port.
            return _open(build_zenoh_config(zc, listen=["tcp/127.0.0.1:0"]))
        return _open(build_zenoh_config(zc))
    hub = zc.discovery_endpoint
    if zc.mode == "client":
        return _open(build_zenoh_config(zc, listen=[], connect=[hub]))
    try:
        session = zenoh.open(build_zenoh_config(zc, listen=[hub], connect=[]))
        _info("zenoh: listening on %s (discovery endpoint)", hub)
        return session
    except Exception as exc:  # most likely: another virgort process already holds it
        _info("zenoh: %s taken (%s); connecting to it", hub, str(exc).split(" at ")[0])
    host = hub.split("/", 1)[1].rsplit(":", 1)[0] if "/" in hub else "127.0.0.1"
    proto = hub.split("/", 1)[0] if "/" in hub else "tcp"
    return _open(build_zenoh_config(zc, listen=[f"{proto}/{host}:0"], connect=[hub]))


def free_tcp_port() -> int:
    """A TCP port on 127.0.0.1 that was free a moment ago (for tests and tools)."""
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def loopback_pair(port: int, **changes: Any) -> tuple[ZenohConfig, ZenohConfig]:
    """Two peer configs on 127.0.0.1: the first listens on `port`, the second connects."""
    from virgort.config import ZenohConfig

    hub = f"tcp/127.0.0.1:{port}"
    a = ZenohConfig(listen=(hub,), **changes)
    b = ZenohConfig(listen=("tcp/127.0.0.1:0",), connect=(hub,), **changes)
    return a, b
