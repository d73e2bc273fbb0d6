"""`virgort.client` against real `virgort sim` + `virgort run` processes on loopback: a
mission driven through the API (its id in the reply, `wait` resolved by that mission's
end and no other's), streams that undeclare their subscriber on `break`, refusals raised
with the runtime's code, and an e-stop that gets through a flood of status queries."""

from __future__ import annotations

import asyncio
import contextlib
import json
import time
from collections.abc import AsyncIterator, Awaitable, Callable, Iterator
from typing import TypeVar

import pytest
import zenoh

import virgort.client as vc
from tests.helpers import RELAX, Procs, ready
from virgort.messages import Pose
from virgort.runtime import journal as jr
from virgort.runtime.mission import MissionOutcome
from virgort.transport import codec
from virgort.transport.keys import RobotKeys

pytestmark = [pytest.mark.zenoh, pytest.mark.slow]

T = TypeVar("T")


@pytest.fixture(scope="module")
def robot_procs() -> Iterator[Procs]:
    p = Procs("r1")
    ready(p)
    yield p
    p.close()


def run(p: Procs, body: Callable[[vc.Robot], Awaitable[T]], robot: str = "r1") -> T:
    """`body(robot)` on a fresh connection to `robot`, in a fresh event loop."""
    async def main() -> T:
        async with vc.connect(robot, connect=f"tcp/127.0.0.1:{p.port}",
                              reply_timeout=10.0) as r:
            return await body(r)
    return asyncio.run(main())


async def _fresh(r: vc.Robot) -> Pose:
    """The robot released (reset; a goto lifts the pause) and at rest; its pose."""
    await r.reset()
    st = await r.status()
    assert st.pose is not None, st
    return st.pose


async def _here(r: vc.Robot) -> int:
    """A mission to where the robot is (reached within a few commander cycles)."""
    pose = await _fresh(r)
    return await r.goto(pose.x, pose.y)


def test_goto_reply_carries_the_mission_id_and_wait_resolves_on_its_end(
        robot_procs: Procs) -> None:
    async def body(r: vc.Robot) -> None:
        pose = await _fresh(r)
        before = (await r.status()).mission.id
        mission = await r.goto(pose.x + 0.05, pose.y)  # the waypoint zone is 2 cm
        st = await r.status()
        assert mission == before + 1 == st.mission.id, (mission, before, st.mission)
        assert st.mission.state is MissionOutcome.ACTIVE
        result = await r.wait(mission, timeout=30)
        assert result == vc.MissionResult(mission, vc.Ending.REACHED), result
        after = await r.status()
        assert after.mission.id == mission and after.mission.state is MissionOutcome.REACHED
        assert after.pose is not None and after.pose.x - pose.x > 0.025, after.pose
    run(robot_procs, body)


def test_wait_is_for_its_own_mission_not_one_sent_a_moment_before(robot_procs: Procs) -> None:
    """goto A then goto B at once: A is cancelled by B, and wait(B) resolves only when B
    itself is reached (not on A's replacement, nor on a status that still shows A)."""
    async def body(r: vc.Robot) -> None:
        pose = await _fresh(r)
        async with vc.connect("r1", connect=f"tcp/127.0.0.1:{robot_procs.port}") as w:
            # A watcher that learns of both missions only from the runtime's events
            # (its waits start before either goto is sent).
            await w.status(timeout=10)
            first = (await w.status()).mission.id + 1
            watch_a = asyncio.create_task(w.wait(first, timeout=30))
            watch_b = asyncio.create_task(w.wait(first + 1, timeout=30))
            await asyncio.sleep(0.05)
            a = await r.goto(pose.x, pose.y)  # would be reached in ~0.2 s
            b = await r.goto(pose.x + 0.06, pose.y)  # > 1 s of driving (2 cm zone)
            assert (a, b) == (first, first + 1)
            t0 = time.monotonic()
            got_b = await r.wait(b, timeout=30)
            took = time.monotonic() - t0
            st = await r.status()
            assert got_b == vc.MissionResult(b, vc.Ending.REACHED), got_b
            assert st.mission.id == b and st.mission.state is MissionOutcome.REACHED, st
            assert took > 0.5, took  # B drove; it was not A's end that answered
            cancelled = vc.MissionResult(a, vc.Ending.CANCELLED, by=b)
            assert await r.wait(a, timeout=1) == cancelled
            assert await watch_a == cancelled
            assert await watch_b == got_b
        # A reached, then B at once: a status published while A was the mission (still
        # "reached" for A) may arrive after B started; it must not answer for B.
        a = await _here(r)
        assert (await r.wait(a, timeout=30)).reached
        b = await r.goto(pose.x, pose.y + 0.02)
        assert (await r.wait(b, timeout=30)).reached
        st = await r.status()
        assert st.mission.id == b and st.mission.state is MissionOutcome.REACHED, st.mission
    run(robot_procs, body)


def test_wait_on_a_new_connection_for_a_mission_that_already_ended(robot_procs: Procs) -> None:
    """The end happened before this connection existed: one status query answers."""
    async def drive(r: vc.Robot) -> int:
        mission = await _here(r)
        assert (await r.wait(mission, timeout=30)).reached
        return mission

    mission = run(robot_procs, drive)

    async def later(r: vc.Robot) -> vc.MissionResult:
        return await r.wait(mission, timeout=5)

    assert run(robot_procs, later) == vc.MissionResult(mission, vc.Ending.REACHED)


def test_wait_returns_on_the_runtime_event_not_a_later_status(robot_procs: Procs) -> None:
    """`wait` returns within a few ms of the mission's end event reaching this process
    (a plain Zenoh callback on the same key timestamps it); the status publications (5 Hz)
    alone would answer up to 200 ms later."""
    async def body(r: vc.Robot) -> None:
        arrived: dict[int, float] = {}

        def on_event(sample: zenoh.Sample) -> None:
            ev = codec.decode_event(sample.payload.to_bytes())
            if ev.get("type") == "mission_reached":
                arrived[ev["mission"]] = time.monotonic()

        with robot_procs.session() as s:
            sub = s.declare_subscriber(RobotKeys("r1").events, on_event)
            await asyncio.sleep(0.3)  # the subscriber reaches the runtime
            lags = []
            for _ in range(3):
                mission = await _here(r)
                assert (await r.wait(mission, timeout=30)).reached
                returned = time.monotonic()
                t0 = time.monotonic()
                while mission not in arrived:
                    assert time.monotonic() - t0 < 2, "the end event never came"
                    await asyncio.sleep(0.001)
                lags.append(returned - arrived[mission])
            sub.undeclare()
        assert max(lags) < 0.03, lags
    run(robot_procs, body)


def test_a_mission_that_ended_unseen_is_answered_by_one_status_query(
        robot_procs: Procs) -> None:
    """A stand-in runtime that publishes nothing and answers `status` with mission 7
    reached: `wait(7)` is answered by that one query, `wait(5)` (older) at once."""
    status = run(robot_procs, lambda r: r.call("status"))["data"]
    status["mission"] = {"state": "reached", "id": 7, "index": 0, "waypoints": 1,
                         "goal": None}
    queries: list[str] = []

    def answer(q: zenoh.Query) -> None:
        queries.append(str(q.key_expr))
        q.reply(q.key_expr, json.dumps({"ok": True, "data": status}))
        q.drop()

    async def body(r: vc.Robot) -> None:
        assert await r.wait(7, timeout=5) == vc.MissionResult(7, vc.Ending.REACHED)
        assert await r.wait(5, timeout=5) == vc.MissionResult(5, vc.Ending.CANCELLED, by=7)

    with robot_procs.session() as s:
        qable = s.declare_queryable(RobotKeys("standin2").cmd_all, answer)
        try:
            run(robot_procs, body, robot="standin2")
        finally:
            qable.undeclare()
    assert queries == ["virgo/standin2/cmd/status"], queries


def test_wait_times_out_as_a_timeout_error(robot_procs: Procs) -> None:
    async def body(r: vc.Robot) -> None:
        pose = await _fresh(r)
        mission = await r.goto(pose.x + 0.5, pose.y)
        t0 = time.monotonic()
        with pytest.raises(vc.WaitTimeout) as err:
            await r.wait(mission, timeout=0.3)
        assert isinstance(err.value, TimeoutError) and err.value.mission == mission
        assert 0.25 < time.monotonic() - t0 < 2.0
        await r.stop()
    run(robot_procs, body)


def test_remote_refusals_raise_the_leaf_for_their_code(robot_procs: Procs) -> None:
    async def body(r: vc.Robot) -> None:
        await _fresh(r)
        await r.estop()
        assert (await r.status()).estop is True
        with pytest.raises(vc.Estopped) as err:
            await r.goto(0.1, 0.0)
        e = err.value
        assert (e.code, e.robot, e.verb) == ("estopped", "r1", "goto"), e
        assert isinstance(e, vc.RemoteError) and "reset" in e.message
        with pytest.raises(vc.Estopped):
            await r.waypoints([(0.1, 0.0), (0.2, 0.0)])
        await r.reset()
        with pytest.raises(vc.BadRequest) as bad:
            await r.goto(1e6, 0.0)
        assert bad.value.code == "bad_request" and bad.value.field == "x_m", bad.value
        with pytest.raises(vc.BadRequest) as cfg:
            await r.set_params({"controller.no_such_key": 1.0})
        assert cfg.value.field == "controller.no_such_key", cfg.value
        reply = await r.call("fly")
        assert reply["ok"] is False and reply["error"]["code"] == "unknown_verb", reply
    run(robot_procs, body)


def test_params_round_trip(robot_procs: Procs) -> None:
    async def body(r: vc.Robot) -> None:
        before = await r.get_params()
        speed = before["controller.cruise_speed_mps"]
        after = await r.set_params({"controller.cruise_speed_mps": speed / 2})
        assert after["controller.cruise_speed_mps"] == pytest.approx(speed / 2)
        assert (await r.get_params()) == after
        await r.set_params({"controller.cruise_speed_mps": speed})
    run(robot_procs, body)


def test_no_runtime_is_a_no_reply_timeout(robot_procs: Procs) -> None:
    async def body(r: vc.Robot) -> None:
        t0 = time.monotonic()
        with pytest.raises(vc.NoReply) as err:
            await r.status(timeout=0.5)
        assert isinstance(err.value, TimeoutError) and err.value.robot == "nobody"
        assert time.monotonic() - t0 < 3.0
    run(robot_procs, body, robot="nobody")


# --------------------------------------------------------------------------- streams


def test_pose_stream_undeclares_its_subscriber_on_break() -> None:
    """A publisher on the poses key sees a subscriber while the stream is open and none
    after `break` (Zenoh's own matching status, not the client's word). Only a sim runs
    here: a runtime follows every robot's pose key (right of way), so it would match the
    publisher too."""
    key = RobotKeys("ghost").pose
    robot_procs = Procs("r9", run=False)  # (a sim of another robot: the hub)

    async def body(r: vc.Robot) -> None:
        with robot_procs.session() as other:
            pub = other.declare_publisher(key)
            stop = asyncio.Event()

            async def publish() -> None:
                seq = 0
                while not stop.is_set():
                    seq += 1
                    pub.put(codec.encode_pose(Pose(time.monotonic(), seq, 0.01 * seq, 0.0,
                                                   0.0)))
                    await asyncio.sleep(0.02)

            task = asyncio.create_task(publish())
            got: list[Pose] = []
            try:
                async for pose in r.poses():
                    got.append(pose)
                    assert pub.matching_status.matching
                    if len(got) == 3:
                        break
                assert [p.seq for p in got] == sorted(p.seq for p in got)
                t0 = time.monotonic()
                while pub.matching_status.matching:
                    assert time.monotonic() - t0 < 3.0, "the subscriber was never undeclared"
                    await asyncio.sleep(0.01)
                assert r.statistics()["pose"]["open"] == 0
                # and again, closed deterministically with aclosing
                async with contextlib.aclosing(r.poses()) as poses:
                    async for _pose in poses:
                        break
                assert r.statistics()["pose"]["open"] == 0
            finally:
                stop.set()
                await task
                pub.undeclare()
    try:
        run(robot_procs, body, robot="ghost")
    finally:
        robot_procs.close()


def test_streams_give_the_runtime_types(robot_procs: Procs) -> None:
    """Status publications as `RuntimeStatus`, mission events as journal records, with
    the mission id, from a real run."""
    async def body(r: vc.Robot) -> None:
        async def first(stream: AsyncIterator[T]) -> T:
            async with contextlib.aclosing(stream) as s:  # type: ignore[type-var]
                async for item in s:
                    return item
            raise AssertionError("stream ended")

        st = await asyncio.wait_for(first(r.statuses()), 5)
        assert st.robot == "r1" and st.running and st.pose is not None
        events = r.events(vc.MISSION)
        pending = asyncio.ensure_future(first(events))
        await asyncio.sleep(0.3)  # the subscriber reaches the runtime
        mission = await _here(r)
        ev = await asyncio.wait_for(pending, 5)
        assert ev == jr.MissionStarted(ev.t, mission, 1), ev  # type: ignore[union-attr]
        end = await asyncio.wait_for(first(r.events(["mission_reached"])), 10)
        assert isinstance(end, jr.MissionReached) and end.mission == mission, end
        mag = await asyncio.wait_for(first(r.mag()), 5)
        assert abs(mag.bz) > 0.0
    run(robot_procs, body)


# --------------------------------------------------------------------------- stops


def test_estop_gets_through_a_flood_of_status_queries(robot_procs: Procs) -> None:
    async def body(r: vc.Robot) -> None:
        pose = await _fresh(r)
        await r.goto(pose.x + 0.5, pose.y)
        busy = 0
        done = asyncio.Event()

        async def flood(f: vc.Robot) -> None:
            nonlocal busy
            while not done.is_set():
                try:
                    await f.status(timeout=2.0)
                except vc.Busy:
                    busy += 1

        async with vc.connect("r1", connect=f"tcp/127.0.0.1:{robot_procs.port}") as f:
            await f.status(timeout=10)
            floods = [asyncio.create_task(flood(f)) for _ in range(16)]
            await asyncio.sleep(0.5)
            t0 = time.monotonic()
            await r.estop(timeout=2.0)
            took = time.monotonic() - t0
            done.set()
            await asyncio.gather(*floods)
        assert busy > 0, "no flood: the status queries were never refused as busy"
        assert took < 1.0, took
        await asyncio.sleep(0.3)  # the rate limit refills
        assert (await r.status()).estop is True
        await r.reset()
    run(robot_procs, body)


def test_busy_is_retried_with_back_off_for_stops_only(robot_procs: Procs) -> None:
    """A stand-in runtime answers `busy` twice, then ok: estop and stop get through,
    goto raises `Busy` at the first refusal."""
    asked: dict[str, list[float]] = {}

    def answer(q: zenoh.Query) -> None:
        verb = str(q.key_expr).rsplit("/", 1)[1]
        times = asked.setdefault(verb, [])
        times.append(time.monotonic())
        ok = len(times) > 2 and verb != "goto"
        q.reply(q.key_expr, json.dumps({"ok": True, "data": {"accepted": verb}} if ok else
                                       {"ok": False, "error": {"code": "busy", "message":
                                                               "rate limit", "field": None}}))
        q.drop()

    async def body(r: vc.Robot) -> None:
        await r.estop(timeout=5)
        await r.stop(timeout=5)
        with pytest.raises(vc.Busy):
            await r.goto(0.1, 0.0, timeout=5)

    with robot_procs.session() as s:
        qable = s.declare_queryable(RobotKeys("standin").cmd_all, answer)
        try:
            run(robot_procs, body, robot="standin")
        finally:
            qable.undeclare()
    assert len(asked["estop"]) == len(asked["stop"]) == 3 and len(asked["goto"]) == 1, asked
    gaps = [b - a for a, b in zip(asked["estop"], asked["estop"][1:], strict=False)]
    assert all(g >= vc.robot.BUSY_FIRST_S * 0.9 for g in gaps), gaps  # backed off


def test_fleet_over_one_session(robot_procs: Procs) -> None:
    """A fleet of r1 and a robot with no runtime: each gets its own answer."""
    async def main() -> None:
        async with vc.connect_fleet(["r1", "nobody"], connect=f"tcp/127.0.0.1:{robot_procs.port}",
                                    reply_timeout=10.0) as fleet:
            assert fleet.robot_ids == ("r1", "nobody") and fleet["r1"].robot_id == "r1"
            await _fresh(fleet["r1"])
            stops = await fleet.stop(timeout=1.0)
            assert stops["r1"] is None and isinstance(stops["nobody"], vc.NoReply), stops
            async with contextlib.aclosing(fleet.statuses()) as statuses:
                async for rid, st in statuses:
                    assert rid == "r1" and st.robot == "r1" and st.paused
                    break
            await fleet["r1"].reset()
    asyncio.run(main())


def test_a_runtime_restart_fails_the_waits_for_its_missions() -> None:
    """The runtime is killed and started again: a wait for one of its missions raises
    `RuntimeRestarted` (not a hang), and the new runtime's mission 1 is waited for
    afresh (not taken for an old, replaced one)."""
    p = Procs("r7")
    try:
        ready(p)

        async def main() -> None:
            async with vc.connect("r7", connect=f"tcp/127.0.0.1:{p.port}",
                                  reply_timeout=10.0) as r:
                pose = await _fresh(r)
                await r.goto(pose.x, pose.y)
                far = await r.goto(pose.x + 0.5, pose.y)
                assert far == 2
                waiting = asyncio.create_task(r.wait(far, timeout=60))
                await asyncio.sleep(0.2)
                p.procs["run"].kill()
                p.procs["run"].wait(10)
                p.start("run", ["run", "--robot", "r7", *RELAX])
                with pytest.raises(vc.RuntimeRestarted):
                    await asyncio.wait_for(waiting, 30)
                deadline = time.monotonic() + 30
                while (st := await r.status()).hold is not None or st.pose is None:
                    assert time.monotonic() < deadline, st.hold
                    await asyncio.sleep(0.1)
                mission = await r.goto(st.pose.x, st.pose.y)
                assert mission == 1
                assert await r.wait(mission, timeout=30) == vc.MissionResult(
                    1, vc.Ending.REACHED)
        asyncio.run(main())
    finally:
        p.close()


def test_closing_the_connection_ends_streams_and_waits(robot_procs: Procs) -> None:
    """A stream being read ends (no exception) and a pending wait raises `ClientClosed`
    when the connection closes; afterwards the robot refuses to be used."""
    async def main() -> None:
        conn = vc.connect("ghost2", connect=f"tcp/127.0.0.1:{robot_procs.port}",
                          reply_timeout=0.5)
        r = await conn
        got: list[Pose] = []

        async def read() -> str:
            async for pose in r.poses():
                got.append(pose)
            return "ended"

        reading = asyncio.create_task(read())
        waiting = asyncio.create_task(r.wait(99, timeout=30))
        await asyncio.sleep(0.3)
        await conn.aclose()
        assert await asyncio.wait_for(reading, 5) == "ended" and not got
        with pytest.raises(vc.ClientClosed):
            await asyncio.wait_for(waiting, 5)
        with pytest.raises(vc.ClientClosed):
            await r.status()
    asyncio.run(main())
