"""The shipped secured router config (user/password + access control) on loopback:
only the operator can command the robot, only the runtime can drive the wheels, only
the plant can publish what the robot measures; everyone authenticated can watch."""

from __future__ import annotations

import asyncio
import contextlib
import shutil
import subprocess
import threading
import time
from pathlib import Path

import pytest
import zenoh

from tests.helpers import ROOT, loop_thread, wait
from virgort.config import CommandsConfig, ZenohConfig
from virgort.errors import CommandError
from virgort.messages import Pose, WheelCommand
from virgort.transport import client, codec
from virgort.transport.commands import CommandServer
from virgort.transport.keys import RobotKeys
from virgort.transport.session import build_zenoh_config, free_tcp_port

pytestmark = pytest.mark.zenoh

ZDIR = ROOT / "config" / "zenoh"
K = RobotKeys("r1")


class Fake:
    def __init__(self):
        self.calls = []

    def goto(self, x, y):
        self.calls.append(("goto", x, y))

    def status(self):
        return {"estop": False}


def _conf(name: str, endpoint: str, **extra: str) -> zenoh.Config:
    zc = ZenohConfig(config_file=str(ZDIR / name))
    if name.startswith("router"):
        conf = build_zenoh_config(zc, listen=[endpoint])
        conf.insert_json5("transport/auth/usrpwd/dictionary_file",
                          f'"{ZDIR / "credentials.txt"}"')
    else:
        conf = build_zenoh_config(zc, connect=[endpoint])
    for k, v in extra.items():
        conf.insert_json5(k, v)
    return conf


@pytest.fixture(scope="module")
def net():
    ep = f"tcp/127.0.0.1:{free_tcp_port()}"
    with loop_thread() as loop:
        router = zenoh.open(_conf("router.json5", ep))
        sessions = {who: zenoh.open(_conf(f"client-{who}.json5", ep))
                    for who in ("runtime", "plant", "operator", "viewer")}
        fake = Fake()
        server = CommandServer(sessions["runtime"], "r1", fake, CommandsConfig(), loop)
        try:
            yield ep, sessions, fake
        finally:
            server.close()
            for s in sessions.values():
                s.close()
            router.close()


def test_operator_can_command(net):
    """The operator's goto reaches the runtime and is acknowledged."""
    _, s, fake = net
    rep = None
    for _ in range(30):  # routes form within a few hundred ms of connecting
        try:
            rep = client.call(s["operator"], "r1", "goto", {"x_m": 0.3, "y_m": 0.1},
                              timeout_s=1.0)
            break
        except CommandError:
            time.sleep(0.1)
    assert rep is not None and rep["ok"] is True
    assert fake.calls[-1] == ("goto", 0.3, 0.1)


def test_viewer_cannot_command(net):
    """A viewer's command is dropped by the router: no reply, and the runtime never sees it."""
    _, s, fake = net
    n = len(fake.calls)
    with pytest.raises(CommandError, match="no reply"):
        client.call(s["viewer"], "r1", "goto", {"x_m": 0.3, "y_m": 0.1}, timeout_s=1.0)
    assert len(fake.calls) == n


def test_unauthenticated_client_is_refused(net):
    """A client without credentials cannot even open a session to the router, while the
    same client with a role's credentials can (so the refusal is the router's, not a
    router that is down or an endpoint that is wrong)."""
    ep, _, _ = net
    control = zenoh.open(_conf("client-viewer.json5", ep, **{"connect/timeout_ms": "1000"}))
    control.close()
    zc = ZenohConfig(mode="client", connect=(ep,))
    conf = build_zenoh_config(zc)
    conf.insert_json5("connect/timeout_ms", "1000")
    with pytest.raises(zenoh.ZError):
        zenoh.open(conf).close()


def test_wrong_password_is_refused(net):
    """The operator's name with a wrong password gets no session; with the right one,
    the same config opens (the control in the same test)."""
    ep, _, _ = net
    zenoh.open(_conf("client-operator.json5", ep, **{"connect/timeout_ms": "1000"})).close()
    conf = _conf("client-operator.json5", ep, **{
        "transport/auth/usrpwd/password": '"guess"', "connect/timeout_ms": "1000"})
    with pytest.raises(zenoh.ZError):
        zenoh.open(conf).close()


def test_only_runtime_drives_wheels(net):
    """Wheel commands from the runtime reach the plant; from a viewer or operator, not.
    The route is proven first (a runtime command arrives), the forbidden puts go out,
    then a runtime fence: once the fence arrives, anything let through would have too."""
    _, s, _ = net
    got: list[WheelCommand] = []
    sub = s["plant"].declare_subscriber(
        K.wheels, lambda smp: got.append(codec.decode_wheels(smp.payload.to_bytes())))
    try:
        seq = 0
        while not got and seq < 300:  # the route forms within a moment of declaring
            seq += 1
            s["runtime"].put(K.wheels, codec.encode_wheels(
                WheelCommand(0.0, seq, 0.0, 0.0, "rt")))
            wait(lambda: bool(got), 0.02)
        assert got, "the runtime's wheel commands never reached the plant"
        for who in ("viewer", "operator"):
            s[who].put(K.wheels, codec.encode_wheels(WheelCommand(0.0, 1, 0.06, 0.06, who)))
        s["runtime"].put(K.wheels, codec.encode_wheels(
            WheelCommand(0.0, 10_000, 0.0, 0.0, "fence")))
        assert wait(lambda: any(c.reason == "fence" for c in got))
        assert {c.reason for c in got} == {"rt", "fence"}, [c.reason for c in got]
    finally:
        sub.undeclare()


def test_only_plant_publishes_state_and_viewer_reads_it(net):
    """Viewer and runtime receive the plant's pose; poses faked by others are dropped
    (a session's own put is delivered to itself locally, without the router)."""
    _, s, _ = net
    fakers = ("runtime", "operator", "viewer")
    got: dict[str, list[int]] = {"viewer": [], "runtime": []}
    subs = [s[who].declare_subscriber(
        K.pose, lambda smp, w=who: got[w].append(codec.decode_pose(smp.payload.to_bytes()).seq))
        for who in got]
    try:
        # The route first: the plant's pose (seq 100) is sent until both receive it.
        assert wait(lambda: (s["plant"].put(K.pose, codec.encode_pose(
            Pose(0.0, 100, 0.1, 0.2, 0.3))), all(100 in v for v in got.values()))[1])
        for seq, who in enumerate(fakers):
            s[who].put(K.pose, codec.encode_pose(Pose(0.0, seq, 9.0, 9.0, 0.0)))
        # Then a fence from the plant: once it arrives, a fake let through would have.
        s["plant"].put(K.pose, codec.encode_pose(Pose(0.0, 10, 0.1, 0.2, 0.3)))
        assert wait(lambda: all(10 in v for v in got.values()))
        for who, seqs in got.items():
            own = fakers.index(who)
            assert {q for q in seqs if q != own} == {100, 10}, (who, seqs)
    finally:
        for sub in subs:
            sub.undeclare()


def _tls_conf(name: str, certs: Path, endpoint: str) -> zenoh.Config:
    conf = zenoh.Config.from_file(str(ZDIR / name))
    conf.insert_json5("scouting/multicast/enabled", "false")
    tls = "transport/link/tls/"
    conf.insert_json5(tls + "root_ca_certificate", f'"{certs / "ca.pem"}"')
    if name.startswith("router"):
        conf.insert_json5("listen/endpoints", f'["{endpoint}"]')
        conf.insert_json5(tls + "listen_private_key", f'"{certs / "router.key"}"')
        conf.insert_json5(tls + "listen_certificate", f'"{certs / "router.pem"}"')
    else:
        who = name.removeprefix("client-tls-").removesuffix(".json5")
        conf.insert_json5("connect/endpoints", f'["{endpoint}"]')
        conf.insert_json5(tls + "connect_private_key", f'"{certs / (who + ".key")}"')
        conf.insert_json5(tls + "connect_certificate", f'"{certs / (who + ".pem")}"')
        conf.insert_json5("connect/timeout_ms", "2000")
    return conf


@pytest.mark.skipif(shutil.which("openssl") is None, reason="needs the openssl command")
def test_mutual_tls_router_roles(tmp_path):
    """Over mTLS with certificates from make-certs.sh: the operator's certificate may
    command, the viewer's may not, and a client with no certificate gets no session."""
    certs = tmp_path / "certs"
    subprocess.run(["bash", str(ZDIR / "make-certs.sh"), str(certs)], check=True,
                   capture_output=True, timeout=60)
    ep = f"tls/127.0.0.1:{free_tcp_port()}"
    loop = asyncio.new_event_loop()
    th = threading.Thread(target=loop.run_forever, daemon=True)
    th.start()
    opened: list[zenoh.Session] = []
    try:
        opened.append(zenoh.open(_tls_conf("router-tls.json5", certs, ep)))
        s = {}
        for who in ("runtime", "operator", "viewer"):
            s[who] = zenoh.open(_tls_conf(f"client-tls-{who}.json5", certs, ep))
            opened.append(s[who])
        fake = Fake()
        server = CommandServer(s["runtime"], "r1", fake, CommandsConfig(), loop)
        rep = None
        for _ in range(30):
            try:
                rep = client.call(s["operator"], "r1", "goto", {"x_m": 0.2, "y_m": 0.0},
                                  timeout_s=1.0)
                break
            except CommandError:
                time.sleep(0.1)
        assert rep is not None and rep["ok"] is True
        assert fake.calls == [("goto", 0.2, 0.0)]
        with pytest.raises(CommandError, match="no reply"):
            client.call(s["viewer"], "r1", "goto", {"x_m": 0.5, "y_m": 0.0}, timeout_s=1.0)
        assert len(fake.calls) == 1
        anon = zenoh.Config.from_file(str(ZDIR / "client-tls-viewer.json5"))
        anon.insert_json5("scouting/multicast/enabled", "false")
        anon.insert_json5("connect/endpoints", f'["{ep}"]')
        anon.insert_json5("transport/link/tls/root_ca_certificate", f'"{certs / "ca.pem"}"')
        anon.insert_json5("transport/link/tls/connect_private_key", "null")
        anon.insert_json5("transport/link/tls/connect_certificate", "null")
        anon.insert_json5("transport/link/tls/enable_mtls", "false")
        anon.insert_json5("connect/timeout_ms", "1000")
        with pytest.raises(zenoh.ZError):
            zenoh.open(anon).close()
        server.close()
    finally:
        for sess in reversed(opened):
            sess.close()
        loop.call_soon_threadsafe(loop.stop)
        th.join(2)
        loop.close()


def test_plant_link_through_secured_router(net):
    """Through the ACL router, the runtime's ZenohPlant sees the plant's liveliness and
    samples, and the plant receives the runtime's wheel commands."""
    from virgort.runtime.clock import MonotonicClock
    from virgort.runtime.plant import PlantPorts
    from virgort.transport.plant_server import PlantServer
    from virgort.transport.zenoh_plant import ZenohPlant

    _, s, _ = net
    got: list[WheelCommand] = []
    server = PlantServer(s["plant"], "r9")
    server.on_wheels(got.append)

    async def main():
        plant = ZenohPlant(s["runtime"], "r9")
        ports = PlantPorts.create(MonotonicClock())
        task = asyncio.create_task(plant.run(ports))
        try:
            for _ in range(300):
                if plant.link_ok() and server.runtime_alive:
                    break
                await asyncio.sleep(0.01)
            assert plant.link_ok() and server.runtime_alive
            for i in range(300):
                server.publish_pose(Pose(0.0, i, 0.1, 0.0, 0.0))
                plant.command_wheels(WheelCommand(0.0, i, 0.01, 0.01, "t"))
                if ports.pose.peek() is not None and got:
                    break
                await asyncio.sleep(0.01)
            assert ports.pose.peek() is not None and got
        finally:
            task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await task
            plant.close()

    try:
        asyncio.run(main())
    finally:
        server.close()


@pytest.mark.slow
def test_cli_processes_with_the_shipped_role_configs(tmp_path):
    """The README's security walkthrough as processes: router, sim and run each on its
    role's client file; the operator's `cmd goto` is accepted and moves the robot, the
    viewer's gets no reply (exit 2). (Each file's own mode and settings are kept: the
    CLI overrides only what was given on purpose, here the endpoint.)"""
    import sys

    root = Path(__file__).resolve().parents[1]
    zdir = root / "config" / "zenoh"
    ep = f"tcp/127.0.0.1:{free_tcp_port()}"
    base = [sys.executable, "-m", "virgort"]

    def start(*argv: str) -> subprocess.Popen:
        return subprocess.Popen([*base, *argv], cwd=root, stdout=subprocess.DEVNULL,
                                stderr=subprocess.PIPE, text=True)

    def cmd(role: str, *words: str) -> subprocess.CompletedProcess:
        return subprocess.run(
            [*base, "cmd", "--robot", "r1", "--zenoh-config",
             str(zdir / f"client-{role}.json5"), "--connect", ep,
             "--set", "commands.reply_timeout_s=3.0", *words],
            cwd=root, capture_output=True, text=True, timeout=30)

    procs = [start("router", "--zenoh-config", str(zdir / "router.json5"), "--listen", ep)]
    try:
        # The router is up when its port accepts a connection (not after a fixed time).
        import socket

        host, port = ep.removeprefix("tcp/").rsplit(":", 1)

        def listening() -> bool:
            with socket.socket() as sock:
                return sock.connect_ex((host, int(port))) == 0

        assert wait(listening, 15.0), "the router never listened"
        procs.append(start("sim", "--robot", "r1", "--zenoh-config",
                           str(zdir / "client-plant.json5"), "--connect", ep))
        procs.append(start("run", "--robot", "r1", "--zenoh-config",
                           str(zdir / "client-runtime.json5"), "--connect", ep))
        ok = None
        for _ in range(20):  # the runtime needs a moment to come up
            ok = cmd("operator", "goto", "0.3", "0")
            if ok.returncode == 0:
                break
            time.sleep(0.5)
        assert ok is not None and ok.returncode == 0, ok.stderr if ok else ""
        denied = cmd("viewer", "goto", "0.3", "0")
        assert denied.returncode == 2 and "no reply" in denied.stderr
        status = cmd("operator", "status", "--json")
        assert status.returncode == 0 and '"active"' in status.stdout
    finally:
        for p in reversed(procs):
            p.terminate()
        for p in procs:
            with contextlib.suppress(Exception):
                p.wait(timeout=10)
