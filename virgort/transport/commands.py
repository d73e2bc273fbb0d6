"""Remote commands: one queryable under `virgo/<robot>/cmd/*` in front of the Runtime.

Every query gets exactly one JSON reply, `{"ok": true, "data": ...}` or `{"ok": false,
"error": {"code", "message", "field"}}`. The Zenoh thread does only cheap work: rate
limit, size cap, parse and validate. Valid commands cross into the asyncio loop with
`call_soon_threadsafe`; the loop calls the Runtime and sends the reply.

`estop` and `stop` (PRIORITY_VERBS) take their own path: no rate limit, no in-flight cap,
and they are executed before any queued ordinary command, so no other client, however
many queries it sends, can get a stop refused as `busy` or delayed behind its work.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import threading
import time
from collections import deque
from collections.abc import Callable
from typing import Any, Protocol

import zenoh
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from virgort.config import CommandsConfig
from virgort.errors import CommandError, ConfigError, VirgortError
from virgort.transport import codec
from virgort.transport.codec import jsonable
from virgort.transport.keys import VERB_RE, VERBS, RobotKeys, verb_of
from virgort.transport.publisher import RuntimePublisher as RuntimePublisher  # moved there
from virgort.transport.replies import PRIORITY_VERBS as PRIORITY_VERBS  # moved there
from virgort.transport.replies import parse_reply as parse_reply

log = logging.getLogger(__name__)

MOTION_VERBS = frozenset({"goto", "waypoints", "resume"})
MAX_IN_FLIGHT = 32  # ordinary commands handed to the loop and not yet answered


class CommandTarget(Protocol):
    """The part of `virgort.runtime.runtime.Runtime` that commands reach."""

    def goto(self, x: float, y: float) -> int: ...
    def set_waypoints(self, points: list[tuple[float, float]]) -> int: ...
    def stop(self) -> None: ...
    def resume(self) -> None: ...
    def estop(self) -> None: ...
    def reset(self) -> None: ...
    def status(self) -> dict: ...
    def reset_stats(self) -> None: ...
    def get_params(self) -> dict: ...
    def set_params(self, changes: dict) -> dict: ...


# ---------------------------------------------------------------------------
# Request models (strict: no strings for numbers, no booleans, no NaN/inf)


class _Req(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True, allow_inf_nan=False, frozen=True)


class Point(_Req):
    x_m: float
    y_m: float


class GotoReq(Point):
    pass


class WaypointsReq(_Req):
    points: list[Point] = Field(min_length=1)


class EmptyReq(_Req):
    pass


class StatusReq(_Req):
    # Start the task timing statistics afresh after this reply (benchmarks measure a
    # window, not the process's whole life with its start-up).
    reset_stats: bool = False


class ConfigReq(_Req):
    set: dict[str, Any] | None = None


REQUESTS: dict[str, type[_Req]] = {
    "goto": GotoReq, "waypoints": WaypointsReq, "stop": EmptyReq, "resume": EmptyReq,
    "estop": EmptyReq, "reset": EmptyReq, "status": StatusReq, "config": ConfigReq,
}
assert set(REQUESTS) == set(VERBS)


def parse_request(verb: str, payload: bytes, cfg: CommandsConfig) -> _Req:
    """Validate one request; raises CommandError (bad_request / unknown_verb) only."""
    if verb not in REQUESTS:
        raise CommandError("unknown_verb", f"no command {verb!r}; known: {', '.join(VERBS)}",
                           field="verb")
    if len(payload) > cfg.max_payload_bytes:
        raise CommandError("bad_request",
                           f"payload of {len(payload)} bytes exceeds {cfg.max_payload_bytes}",
                           field="payload")
    if payload.strip():
        try:
            data = codec.loads(payload)
        except codec.DecodeError as exc:
            raise CommandError("bad_request", str(exc), field="payload") from exc
    else:
        data = {}
    if not isinstance(data, dict):
        raise CommandError("bad_request", "payload must be a JSON object", field="payload")
    if verb == "waypoints":
        pts = data.get("points")
        # Count before validating: a huge list must cost nothing more than its length.
        if isinstance(pts, list) and len(pts) > cfg.max_waypoints:
            raise CommandError("bad_request",
                               f"{len(pts)} waypoints exceed the limit of {cfg.max_waypoints}",
                               field="points")
    try:
        req = REQUESTS[verb].model_validate(data)
    except ValidationError as exc:
        first = exc.errors()[0]
        field = ".".join(str(p) for p in first["loc"]) or None
        raise CommandError("bad_request", first["msg"], field=field) from exc
    b = cfg.bounds_m
    points = [req] if isinstance(req, GotoReq) else getattr(req, "points", [])
    for i, p in enumerate(points):
        for name in ("x_m", "y_m"):
            if abs(getattr(p, name)) > b:
                where = name if isinstance(req, GotoReq) else f"points.{i}.{name}"
                raise CommandError("bad_request", f"outside ±{b} m", field=where)
    return req


# ---------------------------------------------------------------------------
# Replies


def ok_reply(data: Any = None) -> bytes:
    return codec.dumps({"ok": True, "data": jsonable(data)})


def error_reply(code: str, message: str, field: str | None = None) -> bytes:
    return codec.dumps({"ok": False, "error": {"code": code, "message": message[:500],
                                               "field": field}})


_RATE_LIMITED = error_reply("busy", "rate limit exceeded; retry later")


class TokenBucket:
    """`rate` tokens per second up to `burst`; thread-safe; time from `now()`."""

    def __init__(self, rate: float, burst: int, now: Callable[[], float] = time.monotonic):
        self.rate = rate
        self.burst = burst
        self._now = now
        self._tokens = float(burst)
        self._last = now()
        self._lock = threading.Lock()

    def take(self) -> bool:
        with self._lock:
            t = self._now()
            self._tokens = min(self.burst, self._tokens + (t - self._last) * self.rate)
            self._last = t
            if self._tokens >= 1.0:
                self._tokens -= 1.0
                return True
            return False


# ---------------------------------------------------------------------------
# The server


class CommandServer:
    """Answer `cmd/*` queries for one robot on behalf of `target`, in `loop`."""

    def __init__(self, session: zenoh.Session, robot_id: str, target: CommandTarget,
                 cfg: CommandsConfig, loop: asyncio.AbstractEventLoop):
        self.keys = RobotKeys(robot_id)
        self._target = target
        self._cfg = cfg
        self._loop = loop
        self._bucket = TokenBucket(cfg.rate_limit_hz, cfg.burst)
        self._in_flight = 0
        self._lock = threading.Lock()
        self._priority: deque[tuple[zenoh.Query, str, _Req]] = deque()  # stops, not yet run
        self.counters: dict[str, int] = {"queries": 0, "ok": 0, "rejected": 0, "busy": 0,
                                         "internal": 0, "priority": 0, "bad_payload_stops": 0}
        try:
            self._queryable = session.declare_queryable(self.keys.cmd_all, self._on_query)
        except zenoh.ZError as exc:
            raise CommandError("internal", f"cannot declare queryable: {exc}") from exc

    def _count(self, name: str) -> None:
        with self._lock:
            self.counters[name] += 1

    def _answer(self, query: zenoh.Query, payload: bytes) -> None:
        # On this robot's own key, so the querier of a fleet command (`virgo/r$*/cmd/
        # estop`) can tell whose reply it is; a plain query's key is that key already.
        verb = verb_of(str(query.key_expr))
        key = self.keys.cmd(verb) if verb is not None and VERB_RE.match(verb) else query.key_expr
        try:
            query.reply(key, payload)
        except zenoh.ZError as exc:  # the querier went away; nothing more to do
            log.debug("reply not sent: %s", exc)
        finally:
            with contextlib.suppress(Exception):
                query.drop()  # sends the final marker now instead of at garbage collection

    def _on_query(self, query: zenoh.Query) -> None:
        """Zenoh's thread: cheap checks, then hand over. Never raises, never blocks."""
        self._count("queries")
        try:
            verb = verb_of(str(query.key_expr)) or ""
            if verb in PRIORITY_VERBS:
                self._on_priority(query, verb)
                return
            if not self._bucket.take():
                self._count("busy")
                self._answer(query, _RATE_LIMITED)  # built once: a flood is mostly these
                return
            payload = query.payload.to_bytes() if query.payload is not None else b""
            try:
                req = parse_request(verb, payload, self._cfg)
            except CommandError as exc:
                self._reject(query, exc)
                return
            with self._lock:
                if self._in_flight >= MAX_IN_FLIGHT:
                    self.counters["busy"] += 1
                    busy = True
                else:
                    self._in_flight += 1
                    busy = False
            if busy:
                self._answer(query, error_reply("busy", "too many commands in flight"))
                return
            try:
                self._loop.call_soon_threadsafe(self._execute, query, verb, req)
            except RuntimeError:
                with self._lock:
                    self._in_flight -= 1
                self._answer(query, error_reply("internal", "runtime is shutting down"))
        except Exception as exc:  # last line of defence: a query always gets a reply
            log.exception("command handler failed")
            self._count("internal")
            self._answer(query, error_reply("internal", f"{type(exc).__name__}: {exc}"))

    def _reject(self, query: zenoh.Query, exc: CommandError) -> None:
        self._count("rejected")
        self._answer(query, error_reply(exc.code, exc.message, exc.field))

    def _on_priority(self, query: zenoh.Query, verb: str) -> None:
        """A stop (Zenoh's thread): no bucket, no cap; queued ahead of ordinary work."""
        payload = query.payload.to_bytes() if query.payload is not None else b""
        req: _Req = EmptyReq()
        try:
            req = parse_request(verb, payload, self._cfg)
        except CommandError as exc:
            # A stop takes no arguments: a malformed one still stops the robot (an e-stop
            # must always get through); the payload is ignored and the log says why.
            log.warning("%s with an invalid payload (ignored, stopping anyway): %s", verb, exc)
            self._count("bad_payload_stops")
        with self._lock:
            self._priority.append((query, verb, req))
            self.counters["priority"] += 1
        try:
            self._loop.call_soon_threadsafe(self._run_priority)
        except RuntimeError:
            with self._lock, contextlib.suppress(ValueError):
                self._priority.remove((query, verb, req))
            self._answer(query, error_reply("internal", "runtime is shutting down"))

    def _run_priority(self) -> None:
        """The loop: execute every pending stop now. Each ordinary command calls this
        first too, so a stop that arrived behind queued work overtakes it."""
        while True:
            with self._lock:
                if not self._priority:
                    return
                query, verb, req = self._priority.popleft()
            self._answer(query, self._reply_for(verb, req))

    def _execute(self, query: zenoh.Query, verb: str, req: _Req) -> None:
        """The asyncio loop: run the command on the runtime and reply."""
        self._run_priority()
        try:
            reply = self._reply_for(verb, req)
        finally:
            with self._lock:
                self._in_flight -= 1
        self._answer(query, reply)

    def _reply_for(self, verb: str, req: _Req) -> bytes:
        """Run one validated command (on the loop); its reply, whatever happens."""
        try:
            data = self.dispatch(verb, req)
            self._count("ok")
            return ok_reply(data)
        except CommandError as exc:
            self._count("rejected")
            return error_reply(exc.code, exc.message, exc.field)
        except ConfigError as exc:
            self._count("rejected")
            return error_reply("bad_request", str(exc), exc.field)
        except VirgortError as exc:
            self._count("internal")
            return error_reply("internal", str(exc))
        except Exception as exc:
            log.exception("command %s failed", verb)
            self._count("internal")
            return error_reply("internal", f"{type(exc).__name__}: {exc}")

    def dispatch(self, verb: str, req: _Req) -> Any:
        """Call the runtime for one validated request (on the loop); returns reply data."""
        t = self._target
        if verb in MOTION_VERBS and _estopped(t):
            raise CommandError("estopped", "emergency stop is latched; send reset first")
        match req:  # parse_request made the model that belongs to the verb
            case GotoReq(x_m=x, y_m=y):
                return {"accepted": "goto", "mission": t.goto(x, y), "target": [x, y]}
            case WaypointsReq(points=points):
                mission = t.set_waypoints([(p.x_m, p.y_m) for p in points])
                return {"accepted": "waypoints", "mission": mission, "count": len(points)}
            case StatusReq(reset_stats=reset):
                data = t.status()
                if reset:
                    t.reset_stats()
                return data
            case ConfigReq(set=changes):
                return t.set_params(changes) if changes else t.get_params()
            case EmptyReq() if verb in ("stop", "resume", "estop", "reset"):
                getattr(t, verb)()
                return {"accepted": verb}
        raise CommandError("unknown_verb", f"no command {verb!r}")

    def close(self) -> None:
        with contextlib.suppress(zenoh.ZError):
            self._queryable.undeclare()

    async def __aenter__(self) -> CommandServer:
        return self

    async def __aexit__(self, *exc_info: object) -> None:
        self.close()


def _estopped(target: CommandTarget) -> bool:
    return bool(target.status().get("estop"))

