"""`virgort sim`, `virgort run`, `virgort cmd`, `virgort router`: the processes that talk
Zenoh. Each opens its session through `virgort.transport.session`, so with no flags they
find each other on one machine with every packet on loopback.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import json
import logging
import math
import signal
import sys
import time
from typing import Any

from virgort.cli.common import EXIT_FAIL, EXIT_OK, EXIT_USAGE, config_from_args, ranged
from virgort.config import VirgoConfig, with_overrides
from virgort.errors import CommandError, VirgortError
from virgort.transport import client
from virgort.transport.commands import PRIORITY_VERBS
from virgort.transport.keys import VERB_RE, VERBS, check_robot_id
from virgort.transport.session import add_session_args, open_session, zenoh_config_from_args

log = logging.getLogger("virgort.net")

# Every signal whose default action ends a daemon and that can be caught: each one
# brakes the wheels to zero and exits 0, as SIGINT does. (SIGHUP: the terminal or ssh
# session closed; SIGQUIT: Ctrl-\; SIGUSR*/SIGALRM/SIGXCPU/SIGXFSZ/SIGPWR: a stray kill,
# a timer, a systemd CPU or file limit, a UPS. SIGKILL cannot be caught: the plant's
# watchdog stops the robot then. SIGPIPE stays ignored, as Python sets it.)
STOP_SIGNALS = tuple(getattr(signal, name) for name in (
    "SIGINT", "SIGTERM", "SIGHUP", "SIGQUIT", "SIGUSR1", "SIGUSR2", "SIGALRM", "SIGXCPU",
    "SIGXFSZ", "SIGPWR") if hasattr(signal, name))
STARTUP_QUERY_S = 1.0  # how long `virgort run` asks who else runs its robot
STARTUP_QUERIES = 3  # asked this many times within it (peers connect one by one)
CONNECT_WAIT_S = 3.0  # at most this long for a first peer or router before asking


def register(sub: argparse._SubParsersAction, parents: list[argparse.ArgumentParser]) -> None:
    p = sub.add_parser("sim", parents=parents, help="simulated plant(s) served over Zenoh",
                       description="Run a simulated world in real time and serve each robot's "
                       "plant keys (sensor/mag, state/pose, plant/status, drive/wheels).")
    p.add_argument("--robot", action="append", default=None, metavar="ID",
                   help="robot id to simulate (repeatable; default: config robot_id)")
    p.add_argument("--scenario", metavar="FILE", help="scenario TOML (robots and obstacles)")
    p.add_argument("--duration", type=ranged(float, 0, lo_open=True), default=None, metavar="S",
                   help="stop after this many seconds (default: run until signalled)")
    add_session_args(p)
    p.set_defaults(func=cmd_sim)

    p = sub.add_parser("run", parents=parents, help="the runtime daemon for one robot",
                       description="Run the four control tasks against the robot's plant "
                       "over Zenoh and answer remote commands under virgo/<robot>/cmd/*. "
                       "Repeat --robot to run several robots' runtimes in one process "
                       "(one event loop, one Zenoh session: far less CPU per robot).")
    p.add_argument("--robot", metavar="ID", action="append",
                   help="robot id (default: config robot_id); repeatable")
    p.add_argument("--scenario", metavar="FILE",
                   help="apply this scenario's config (speeds, [set]) to the runtime")
    add_session_args(p)
    p.set_defaults(func=cmd_run)

    p = sub.add_parser("cmd", parents=parents, help="send a remote command to a runtime",
                       formatter_class=argparse.RawDescriptionHelpFormatter,
                       description="Send one remote command and print the reply.",
                       epilog="verbs:\n"
                       "  goto X Y                 go to (X, Y) in metres\n"
                       "  waypoints X1 Y1 X2 Y2 …  follow these waypoints\n"
                       "  stop | resume | estop | reset | status\n"
                       "  config [KEY=VALUE …]     show or change run-time parameters\n"
                       "  wait-idle [--timeout S] [--mission ID]\n"
                       "                           wait for the mission (ID: the one a goto\n"
                       "                           replied with) to end (exit 0 reached,\n"
                       "                           1 not or superseded, 2 timeout/error)\n"
                       "  call VERB --payload TEXT send TEXT unchanged, print the raw reply\n"
                       "  call VERB --payload-file FILE|-  the same, read from FILE or stdin")
    p.add_argument("--robot", metavar="ID", help="robot id (default: config robot_id)")
    p.add_argument("--json", action="store_true", help="print the reply as JSON")
    p.add_argument("--timeout", type=float, default=None, metavar="S",
                   help="reply timeout (wait-idle: mission timeout, default 60 s)")
    p.add_argument("--payload", default=None, metavar="TEXT", help="payload for `call`")
    p.add_argument("--payload-file", default=None, metavar="FILE",
                   help="payload for `call`, read from FILE ('-': stdin)")
    p.add_argument("--mission", type=int, default=None, metavar="ID",
                   help="wait-idle: wait for this mission (its id from the goto reply)")
    p.add_argument("verb", nargs="?", help="command verb (see below)")
    p.add_argument("args", nargs="*", help="verb arguments")
    add_session_args(p)
    p.set_defaults(func=cmd_cmd)

    p = sub.add_parser("router", parents=parents, help="run a Zenoh router (loopback)",
                       description="A Zenoh router for clients; listens on --listen "
                       "(default: the discovery endpoint, tcp/127.0.0.1:7447).")
    add_session_args(p)
    p.set_defaults(func=cmd_router)


# ---------------------------------------------------------------------------
# helpers


def _robot_cfg(args: argparse.Namespace, robot: str | None) -> VirgoConfig:
    cfg = config_from_args(args)
    if robot is not None:  # an empty id is an error, not the default robot
        try:
            check_robot_id(robot)
        except ValueError as exc:
            raise CommandError("bad_request", f"--robot (robot_id): {exc}",
                               field="robot") from exc
        cfg = with_overrides(cfg, {"robot_id": robot})
    return cfg


def _run_loop(main: Any) -> Any:
    from virgort.runtime.clock import run_real

    return run_real(main)


def _finite(obj: Any) -> Any:
    """JSON has no Infinity or NaN: such numbers become null."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_finite(v) for v in obj]
    return obj


def _install_stop(loop: asyncio.AbstractEventLoop, on_stop: Any) -> None:
    for sig in STOP_SIGNALS:
        loop.add_signal_handler(sig, on_stop)


# ---------------------------------------------------------------------------
# sim


def _build_world(cfg: VirgoConfig, robots: list[str] | None,
                 scenario: str | None) -> tuple[VirgoConfig, Any]:
    """The config in force (a scenario may change it) and the world to simulate."""
    from virgort.sim.world import SimWorld

    if scenario:
        from virgort.sim.scenario import load_scenario

        if robots:  # a single-robot scenario's robot takes the first --robot id
            cfg = with_overrides(cfg, {"robot_id": robots[0]})
        sc = load_scenario(scenario, cfg)
        cfg = sc.config(cfg)
        if robots:  # ... even over the scenario's own [set] robot_id
            cfg = with_overrides(cfg, {"robot_id": robots[0]})
        _refuse_duplicates(list(robots or []))
        world = sc.build_world(cfg)
        extra = [r for r in robots or [] if r not in world.robots]
        for i, rid in enumerate(extra):
            world.add_robot(rid, 0.0, -0.15 * (i + 1), 0.0)
        return cfg, world
    _refuse_duplicates(list(robots or []))
    world = SimWorld(cfg)
    for i, rid in enumerate(robots or [cfg.robot_id]):
        # Side by side, 15 cm apart: far enough not to touch, near enough to sense.
        world.add_robot(rid, 0.0, 0.15 * i, 0.0)
    return cfg, world


def cmd_sim(args: argparse.Namespace) -> int:
    cfg = config_from_args(args)
    cfg, world = _build_world(cfg, args.robot, args.scenario)
    zc = zenoh_config_from_args(cfg.zenoh, args)
    robots = [rid for rid, r in world.robots.items() if not r.parked]
    return int(_run_loop(_sim_main(cfg, zc, world, robots, args.duration)) or 0)


async def _sim_main(cfg: VirgoConfig, zc: Any, world: Any, robots: list[str],
                    duration: float | None) -> int:
    from virgort.runtime.clock import MonotonicClock
    from virgort.sim.plant import run_world
    from virgort.transport.plant_server import PlantServer

    loop = asyncio.get_running_loop()
    clock = MonotonicClock()
    stop = asyncio.Event()
    _install_stop(loop, stop.set)
    session = open_session(zc)
    servers: list[PlantServer] = []
    try:
        for rid in robots:
            server = PlantServer(session, rid)
            servers.append(server)
            world.subscribe(rid, on_mag=lambda _r, s, sv=server: sv.publish_mag(s),
                            on_pose=lambda _r, s, sv=server: sv.publish_pose(s),
                            on_status=lambda _r, s, sv=server: sv.publish_status(s))

            def on_wheels(cmd: Any, rid: str = rid) -> None:
                world.command(rid, cmd.left, cmd.right, now=clock.now())

            server.on_wheels(on_wheels, loop=loop)
        log.info("sim: serving %s", ", ".join(robots))
        sys.stderr.write(f"virgort sim: serving {', '.join(robots)}\n")
        sys.stderr.flush()
        world_task = asyncio.create_task(run_world(world, clock), name="world")
        waits: list[asyncio.Task[object]] = [asyncio.create_task(stop.wait(), name="stop")]
        if duration is not None:
            waits.append(asyncio.create_task(asyncio.sleep(duration), name="duration"))
        done, _pending = await asyncio.wait([world_task, *waits],
                                           return_when=asyncio.FIRST_COMPLETED)
        for t in (world_task, *waits):
            t.cancel()
        for t in (world_task, *waits):
            with contextlib.suppress(asyncio.CancelledError):
                await t
        world_exc = world_task.exception() if world_task in done else None
        if world_exc is not None:
            raise world_exc
        summary = world.summary()
        sys.stderr.write("virgort sim: " + json.dumps(_finite(summary), default=str) + "\n")
        return EXIT_OK
    finally:
        for s in servers:
            s.close()
        session.close()


# ---------------------------------------------------------------------------
# run


def _refuse_duplicates(ids: list[str]) -> None:
    """One process must not serve a robot twice (checked after every override)."""
    twice = sorted({r for r in ids if ids.count(r) > 1})
    if twice:
        raise CommandError("bad_request", f"robot id {', '.join(twice)} given twice "
                           f"(robots: {', '.join(ids)})", field="robot")


def cmd_run(args: argparse.Namespace) -> int:
    robots = args.robot or [None]
    cfgs = []
    for robot in robots:
        cfg = _robot_cfg(args, robot)
        if args.scenario:
            from virgort.sim.scenario import load_scenario

            cfg = load_scenario(args.scenario, cfg).config(cfg)
            if robot:  # --robot on the command line wins over the scenario's [set]
                cfg = with_overrides(cfg, {"robot_id": robot})
        cfgs.append(cfg)
    _refuse_duplicates([c.robot_id for c in cfgs])
    zc = zenoh_config_from_args(cfgs[0].zenoh, args)
    return int(_run_loop(_run_main(cfgs, zc)) or 0)


async def _serve_robot(session: Any, cfg: VirgoConfig, loop: asyncio.AbstractEventLoop,
                       runtimes: list[Any]) -> None:
    """One robot's runtime with its plant link, status publisher and command server."""
    from virgort.runtime.clock import MonotonicClock
    from virgort.runtime.runtime import Runtime
    from virgort.transport.commands import CommandServer, RuntimePublisher
    from virgort.transport.zenoh_plant import ZenohPlant

    rid = cfg.robot_id
    plant = server = pub = None
    try:
        def on_link(alive: bool) -> None:
            if pub is not None:
                pub.publish_event({"type": "plant_link", "alive": alive,
                                   "reason": None if alive else "plant liveliness lost"})
            if alive:
                log.info("plant %s: alive", rid)
            else:
                log.warning("plant %s: GONE (liveliness lost)", rid)

        plant = ZenohPlant(session, rid, on_link_change=on_link)
        runtime = Runtime(cfg, plant, MonotonicClock())
        runtimes.append(runtime)
        pub = RuntimePublisher(session, rid, runtime, loop)
        runtime.add_event_listener(pub.publish_event)
        server = CommandServer(session, rid, runtime, cfg.commands, loop)
        sys.stderr.write(f"virgort run: robot {rid} up\n")
        sys.stderr.flush()
        status_task = asyncio.create_task(pub.run(cfg.commands.status_hz),
                                          name=f"status:{rid}")
        try:
            await runtime.run()
        finally:
            status_task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await status_task
            pub.publish_status()  # the last word: wheels at zero, running false
    finally:
        for e in (server, pub, plant):
            if e is not None:
                e.close()


def _live_runtimes(session: Any, robot_id: str, timeout_s: float) -> list[str]:
    """Keys of the runtime liveliness tokens alive for `robot_id` now.

    A query sent before the session has any peer or router reaches nobody and finds
    nothing (seen on a loaded machine: 3 of 4 duplicates started). So first wait, up to
    CONNECT_WAIT_S, for a first connection, then ask a few times over `timeout_s`: a peer
    learnt by gossip may connect a moment after the first one."""
    from virgort.transport.keys import RobotKeys

    deadline = time.monotonic() + CONNECT_WAIT_S
    while not (list(session.info.peers_zid()) or list(session.info.routers_zid())):
        if time.monotonic() >= deadline:
            return []  # alone: nobody to ask (a later one is caught as a conflict)
        time.sleep(0.02)
    found: set[str] = set()
    end = time.monotonic() + timeout_s
    for _ in range(STARTUP_QUERIES):
        try:
            for reply in session.liveliness().get(RobotKeys(robot_id).alive_runtime,
                                                  timeout=max(0.1, end - time.monotonic())):
                if reply.ok is not None:
                    found.add(str(reply.ok.key_expr))
        except Exception as exc:  # zenoh.ZError; the conflict check in the loop still holds
            log.warning("run: liveliness query for %s failed: %s", robot_id, exc)
        if found or time.monotonic() >= end:
            break
        time.sleep(timeout_s / (2 * STARTUP_QUERIES))
    return sorted(found)


async def _run_main(cfgs: list[VirgoConfig], zc: Any) -> int:
    loop = asyncio.get_running_loop()
    session = open_session(zc)
    runtimes: list[Any] = []
    try:
        # One runtime per robot: refuse to start beside a live one. (Two starting at
        # the same instant both pass this; each then sees the other's token and holds
        # the robot in a `conflict:runtime` safe stop until one is gone.)
        for cfg in cfgs:
            live = await loop.run_in_executor(None, _live_runtimes, session, cfg.robot_id,
                                              STARTUP_QUERY_S)
            if live:
                sys.stderr.write(f"virgort run: error: robot {cfg.robot_id} already has a "
                                 f"runtime ({', '.join(live)}); stop it first\n")
                return EXIT_USAGE
        def on_signal() -> None:
            log.warning("run: stop signal; stopping the wheels and exiting")
            for rt in runtimes:
                rt.shutdown()

        _install_stop(loop, on_signal)
        async with asyncio.TaskGroup() as tg:
            for cfg in cfgs:
                tg.create_task(_serve_robot(session, cfg, loop, runtimes),
                               name=f"robot:{cfg.robot_id}")
        return EXIT_OK
    finally:
        session.close()


# ---------------------------------------------------------------------------
# cmd


def _floats(args: list[str], what: str) -> list[float]:
    try:
        vals = [float(a) for a in args]
    except ValueError as exc:
        raise CommandError("bad_request", f"{what}: numbers expected, got {args}") from exc
    if not all(math.isfinite(v) for v in vals):
        raise CommandError("bad_request", f"{what}: finite numbers expected")
    return vals


def _request(verb: str, rest: list[str]) -> tuple[str, Any]:
    """CLI words → (verb, JSON body)."""
    if verb == "goto":
        if len(rest) != 2:
            raise CommandError("bad_request", "usage: goto X Y (metres)")
        x, y = _floats(rest, "goto")
        return verb, {"x_m": x, "y_m": y}
    if verb == "waypoints":
        vals = _floats(rest, "waypoints")
        if not vals or len(vals) % 2:
            raise CommandError("bad_request", "usage: waypoints X1 Y1 [X2 Y2 ...] (metres)")
        return verb, {"points": [{"x_m": vals[i], "y_m": vals[i + 1]}
                                 for i in range(0, len(vals), 2)]}
    if verb == "config":
        if not rest:
            return verb, {}
        changes: dict[str, Any] = {}
        for word in rest:
            if "=" not in word:
                raise CommandError("bad_request", f"config: KEY=VALUE expected, got {word!r}")
            k, v = word.split("=", 1)
            try:
                changes[k] = json.loads(v)
            except ValueError:
                changes[k] = v
        return verb, {"set": changes}
    if rest:
        raise CommandError("bad_request", f"{verb} takes no arguments")
    return verb, None


def _call_retrying(session: Any, rid: str, verb: str, body: Any, raw: bytes | None,
                   timeout_s: float) -> dict:
    """One command; while nobody answers yet (routes still forming just after the session
    opened), ask again until `timeout_s`. An empty answer means it was not delivered.
    `estop` and `stop` are also asked again while the answer is `busy` (an older runtime
    rate-limits them with everything else): a stop must get through."""
    t0 = time.monotonic()
    deadline = t0 + timeout_s
    while True:
        left = deadline - time.monotonic()
        try:
            reply = client.call(session, rid, verb, body, raw=raw, timeout_s=max(0.2, left))
        except CommandError as exc:
            if time.monotonic() + 0.1 >= deadline:
                if exc.code != "internal":
                    raise
                raise CommandError(
                    "internal", f"no reply from {rid}/cmd/{verb} in "
                    f"{time.monotonic() - t0:.1f} s (runtime not running, or access denied)"
                ) from exc
            time.sleep(0.1)
            continue
        busy = not reply.get("ok") and (reply.get("error") or {}).get("code") == "busy"
        if not (busy and verb in PRIORITY_VERBS) or time.monotonic() + 0.02 >= deadline:
            return reply
        time.sleep(0.02)


def _print_reply(reply: dict, as_json: bool) -> None:
    if as_json:
        json.dump(reply, sys.stdout, indent=2)
        sys.stdout.write("\n")
    elif reply.get("ok"):
        data = reply.get("data")
        sys.stdout.write(("ok" if data is None else json.dumps(data, indent=2)) + "\n")
    else:
        err = reply.get("error") or {}
        field = f" [{err.get('field')}]" if err.get("field") else ""
        sys.stdout.write(f"error {err.get('code')}{field}: {err.get('message')}\n")


CMD_USAGE = ("usage: virgort cmd [--robot ID] VERB [ARGS]; VERB is one of goto X Y, "
             "waypoints X1 Y1 …, stop, resume, estop, reset, status, config [KEY=VALUE …], "
             "wait-idle, call VERB --payload TEXT (virgort cmd --help for more)")
CLI_VERBS = (*VERBS, "wait-idle", "call")


def _check_cmd_args(args: argparse.Namespace) -> None:
    """Refuse what `virgort cmd` would otherwise ignore or misread (one-line errors)."""
    if not args.verb:
        raise CommandError("bad_request", CMD_USAGE, field="verb")
    if args.verb not in CLI_VERBS:
        raise CommandError("unknown_verb", f"unknown verb {args.verb!r}; known: "
                           f"{', '.join(CLI_VERBS)}", field="verb")
    t = args.timeout
    if t is not None and not (math.isfinite(t) and t >= 0):
        raise CommandError("bad_request", f"--timeout: a finite number ≥ 0 expected, got {t}",
                           field="timeout")
    if args.verb != "call" and (args.payload is not None or args.payload_file is not None):
        raise CommandError("bad_request", "--payload/--payload-file are only for `call`",
                           field="payload")
    if args.verb != "wait-idle" and args.mission is not None:
        raise CommandError("bad_request", "--mission is only for `wait-idle`",
                           field="mission")
    if args.verb == "wait-idle" and args.args:
        raise CommandError("bad_request", f"wait-idle takes no arguments, got {args.args}")
    if args.mission is not None and args.mission < 0:
        raise CommandError("bad_request", "--mission: an id ≥ 0 expected", field="mission")


def _call_payload(args: argparse.Namespace) -> tuple[str, bytes]:
    """`call VERB` and its raw payload bytes (argv bytes kept as they came)."""
    if len(args.args) != 1:
        raise CommandError("bad_request", "usage: call VERB --payload TEXT")
    verb = args.args[0]
    if not VERB_RE.match(verb):
        raise CommandError("bad_request", f"call: invalid verb {verb!r} (lower-case "
                           "letters, digits, '_' and '-', up to 32)", field="verb")
    if args.payload is not None and args.payload_file is not None:
        raise CommandError("bad_request", "give --payload or --payload-file, not both",
                           field="payload")
    if args.payload_file is not None:
        try:
            if args.payload_file == "-":
                return verb, sys.stdin.buffer.read()
            with open(args.payload_file, "rb") as f:
                return verb, f.read()
        except OSError as exc:
            raise CommandError("bad_request", f"--payload-file {args.payload_file}: "
                               f"{exc.strerror or exc}", field="payload_file") from exc
    try:
        return verb, (args.payload or "").encode("utf-8")
    except UnicodeEncodeError as exc:  # argv bytes that are not UTF-8 (surrogate escapes)
        raise CommandError("bad_request", "--payload: not UTF-8 text (send raw bytes with "
                           "--payload-file FILE or -)", field="payload") from exc


def cmd_cmd(args: argparse.Namespace) -> int:
    try:
        _check_cmd_args(args)
        cfg = _robot_cfg(args, args.robot)
    except CommandError as exc:
        sys.stderr.write(f"virgort cmd: error: {exc}\n")
        return EXIT_USAGE
    zc = zenoh_config_from_args(cfg.zenoh, args)
    rid = cfg.robot_id
    timeout_s = cfg.commands.reply_timeout_s if args.timeout is None else args.timeout
    try:
        if args.verb == "call":
            call_verb, raw = _call_payload(args)
            with open_session(zc) as session:
                reply = _call_retrying(session, rid, call_verb, None, raw, timeout_s)
            sys.stdout.write(json.dumps(reply, separators=(",", ":")) + "\n")
            return EXIT_OK if reply.get("ok") else EXIT_USAGE
        if args.verb == "wait-idle":
            with open_session(zc) as session:
                return _wait_idle(session, rid, 60.0 if args.timeout is None else args.timeout,
                                  cfg.commands.reply_timeout_s, args.json, args.mission)
        verb, body = _request(args.verb, args.args)
        with open_session(zc) as session:
            reply = _call_retrying(session, rid, verb, body, None, timeout_s)
    except CommandError as exc:
        sys.stderr.write(f"virgort cmd: error: {exc}\n")
        return EXIT_USAGE
    _print_reply(reply, args.json)
    return EXIT_OK if reply.get("ok") else EXIT_USAGE


def _wait_idle(session: Any, rid: str, timeout: float, reply_timeout: float,
               as_json: bool, mission: int | None = None) -> int:
    """Poll status until the mission is no longer active: 0 reached, 1 not, 2 timeout.
    With `mission`, wait for that one: an older one still shown is waited past, a newer
    one means it was superseded (1). Timeout 0: one status check."""
    deadline = time.monotonic() + timeout
    status: dict = {}
    first = True
    while True:
        # The first check may take the whole reply timeout (routes still forming).
        wait = reply_timeout if first else min(reply_timeout,
                                               max(0.2, deadline - time.monotonic()))
        first = False
        try:
            reply = _call_retrying(session, rid, "status", None, None, wait)
        except CommandError as exc:
            sys.stderr.write(f"virgort cmd: error: {exc}\n")
            return EXIT_USAGE
        busy = not reply.get("ok") and (reply.get("error") or {}).get("code") == "busy"
        if not reply.get("ok") and not busy:
            _print_reply(reply, as_json)
            return EXIT_USAGE
        if not busy:
            status = reply.get("data") or {}
            m = status.get("mission") or {}
            state, mid = m.get("state"), m.get("id")
            if mission is not None and isinstance(mid, int) and mid > mission:
                state = "superseded"
            waiting = state == "active" or (
                mission is not None and isinstance(mid, int) and mid < mission)
            if not waiting:
                out = {"state": state, "mission": mid, "pose": status.get("pose"),
                       "safe_stop": status.get("safe_stop"), "estop": status.get("estop")}
                sys.stdout.write(json.dumps(out, indent=2 if as_json else None) + "\n")
                return EXIT_OK if state == "reached" else EXIT_FAIL
        if time.monotonic() + 0.2 >= deadline:
            break
        time.sleep(0.2)
    what = "mission" if mission is None else f"mission {mission}"
    sys.stderr.write(f"virgort cmd: error: wait-idle: {what} still active after "
                     f"{timeout:g} s\n")
    return EXIT_USAGE


# ---------------------------------------------------------------------------
# router


def cmd_router(args: argparse.Namespace) -> int:
    cfg = config_from_args(args)
    zc = zenoh_config_from_args(cfg.zenoh, args)
    changes: dict[str, Any] = {"mode": "router"}
    if not zc.listen and not zc.config_file:
        changes["listen"] = (zc.discovery_endpoint,)
    zc = zc.model_copy(update=changes)
    return int(_run_loop(_router_main(zc)) or 0)


async def _router_main(zc: Any) -> int:
    loop = asyncio.get_running_loop()
    stop = asyncio.Event()
    _install_stop(loop, stop.set)
    try:
        session = open_session(zc)
    except VirgortError as exc:
        sys.stderr.write(f"virgort router: error: {exc}\n")
        return EXIT_USAGE
    try:
        where = ", ".join(zc.listen) if zc.listen else "(from config file)"
        sys.stderr.write(f"virgort router: listening on {where}\n")
        sys.stderr.flush()
        await stop.wait()
        return EXIT_OK
    finally:
        session.close()
