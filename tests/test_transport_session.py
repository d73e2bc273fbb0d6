"""Session configuration: loopback defaults, multicast always off, file then flags, the
no-flags discovery rule, and `virgort router` as a process."""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time

import pytest
import zenoh

from tests.helpers import ROOT
from virgort.config import ZenohConfig
from virgort.transport.session import (
    add_session_args,
    build_zenoh_config,
    free_tcp_port,
    open_session,
    zenoh_config_from_args,
)

SHIPPED = sorted((ROOT / "config" / "zenoh").glob("*.json5"))


def _get(conf: zenoh.Config, key: str):
    return json.loads(conf.get_json(key))


def _args(*argv: str) -> argparse.Namespace:
    p = argparse.ArgumentParser()
    add_session_args(p)
    return p.parse_args(list(argv))


def test_defaults_are_loopback_without_multicast():
    """The default config listens on 127.0.0.1 only, scouts without multicast, lease 1 s."""
    zc = ZenohConfig()
    conf = build_zenoh_config(zc, listen=[zc.discovery_endpoint], connect=[])
    assert _get(conf, "scouting/multicast/enabled") is False
    assert _get(conf, "scouting/gossip/enabled") is True
    assert _get(conf, "transport/link/tx/lease") == 1000
    assert _get(conf, "listen/endpoints") == ["tcp/127.0.0.1:7447"]
    assert zc.discovery_endpoint.startswith("tcp/127.0.0.1:")


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: p.name)
def test_shipped_configs_stay_on_loopback(path):
    """Every shipped Zenoh config turns multicast off and names only 127.0.0.1 endpoints."""
    raw = zenoh.Config.from_file(str(path))
    assert _get(raw, "scouting/multicast/enabled") is False
    eps = _get(raw, "listen/endpoints") + _get(raw, "connect/endpoints")
    assert eps and all("/127.0.0.1:" in e for e in eps), eps


def test_file_first_then_flags():
    """A config file loads first; its mode stays unless a flag changes it; flags override."""
    f = str(ROOT / "config" / "zenoh" / "client-viewer.json5")
    zc = zenoh_config_from_args(ZenohConfig(), _args("--zenoh-config", f))
    conf = build_zenoh_config(zc)
    assert _get(conf, "mode") == "client"
    assert _get(conf, "connect/endpoints") == ["tcp/127.0.0.1:7447"]
    zc = zenoh_config_from_args(ZenohConfig(), _args(
        "--zenoh-config", f, "--mode", "peer", "--connect", "tcp/127.0.0.1:9000",
        "--no-multicast-scouting"))
    conf = build_zenoh_config(zc)
    assert _get(conf, "mode") == "peer"
    assert _get(conf, "connect/endpoints") == ["tcp/127.0.0.1:9000"]
    assert _get(conf, "scouting/multicast/enabled") is False


def test_file_cannot_turn_multicast_on(tmp_path):
    """Even a file that enables multicast scouting gets it switched off."""
    f = tmp_path / "z.json5"
    f.write_text('{ scouting: { multicast: { enabled: true } } }')
    conf = build_zenoh_config(ZenohConfig(config_file=str(f)))
    assert _get(conf, "scouting/multicast/enabled") is False


@pytest.mark.zenoh
def test_no_flags_processes_find_each_other():
    """With no endpoints set, the first session takes the discovery endpoint and the
    second connects to it: a put from one reaches the other."""
    zc = ZenohConfig(discovery_endpoint=f"tcp/127.0.0.1:{free_tcp_port()}")
    got: list[bytes] = []
    with open_session(zc) as a, open_session(zc) as b:
        b.declare_subscriber("virgo/t/x", lambda s: got.append(s.payload.to_bytes()))
        deadline = time.monotonic() + 3
        while not got and time.monotonic() < deadline:
            a.put("virgo/t/x", b"hello")
            time.sleep(0.05)
    assert got and got[0] == b"hello"


@pytest.mark.zenoh
def test_router_process_serves_clients():
    """`virgort router --listen` relays between two client-mode sessions; SIGTERM → 0."""
    ep = f"tcp/127.0.0.1:{free_tcp_port()}"
    proc = subprocess.Popen([sys.executable, "-m", "virgort", "router", "--listen", ep],
                            cwd=ROOT, stderr=subprocess.PIPE, text=True)
    try:
        assert "listening" in proc.stderr.readline()
        zc = ZenohConfig(mode="client", connect=(ep,))
        got: list[bytes] = []
        with open_session(zc) as a, open_session(zc) as b:
            b.declare_subscriber("virgo/t/y", lambda s: got.append(s.payload.to_bytes()))
            deadline = time.monotonic() + 3
            while not got and time.monotonic() < deadline:
                a.put("virgo/t/y", b"via router")
                time.sleep(0.05)
        assert got and got[0] == b"via router"
    finally:
        proc.terminate()
        rc = proc.wait(5)
    assert rc == 0
