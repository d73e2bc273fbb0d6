"""The runtime: four tasks at their own rates under one supervisor (paper Fig. 8).

- sensing      — each magnetometer sample → detector → on a new obstacle, the
                 avoidance interrupt and the stop go out at once, from here;
- commander    — the mission (waypoint list) and remote commands → the current goal;
- controller   — pose + goal + avoidance state → wheel targets (pure pursuit, protocol);
- drivetrain   — wheel targets → acceleration/deceleration limits → the plant.

The tasks share state only through typed channels and have no order between them. The
avoidance state is a latest-value channel that the sensing path and the controller
both update, each with one synchronous pure transition (no await in between), so an
update is never interleaved. Every input has a maximum age; a stale one brings a
controlled stop. Every way out of `run()` leaves the wheels commanded to zero.
"""

from __future__ import annotations

import asyncio
import logging
import math
import time
from collections.abc import Callable
from dataclasses import asdict
from typing import Any

from virgort.config import VirgoConfig, with_overrides
from virgort.control import avoidance as av
from virgort.detector import Detector
from virgort.errors import CommandError, ConfigError
from virgort.messages import Detection, MagSample, Pose
from virgort.runtime import journal as jr
from virgort.runtime import mission as ms
from virgort.runtime.channels import Latest
from virgort.runtime.clock import Clock
from virgort.runtime.drivetrain import (
    DriveLimits,
    Drivetrain,
    brake_time,
    estop_decel,
    protective_decel,
    shutdown_target,
)
from virgort.runtime.mission import Goal, MissionOutcome
from virgort.runtime.plant import Plant, PlantPorts
from virgort.runtime.stats import LoopStats

log = logging.getLogger("virgort.runtime")

# Parameters a remote operator may change while the robot runs.
RUNTIME_PARAMS = (
    "controller.cruise_speed_mps",
    "controller.lookahead_max_m",
    "controller.waypoint_zone_m",
    "avoidance.enabled",
    "avoidance.stability_speed_mps",
    "avoidance.brake_decel_mps2",
    "avoidance.detour_m",
    "detector.threshold_ut",
    "detector.release_ut",
)


# A pose farther than the robot can move since the last one (a restarted or a second
# simulator, a relocalised robot) is not a pose to steer by: margin on top of the motion.
POSE_JUMP_MARGIN_M = 0.02


class _Shutdown(Exception):
    """Raised inside the task group to end it on request."""


class Runtime:
    """The four tasks and their shared state for one robot."""

    def __init__(self, cfg: VirgoConfig, plant: Plant, clock: Clock) -> None:
        self.cfg = cfg
        self.plant = plant
        self.clock = clock
        self.ports = PlantPorts.create(clock)
        # Channels between the tasks.
        self.detection: Latest[Detection] = Latest("detection", clock)
        self.avoid: Latest[av.AvoidState] = Latest("avoid_state", clock)
        self.goal: Latest[Goal | None] = Latest("goal", clock)
        self.wheels: Latest[av.WheelTarget] = Latest("wheel_target", clock)
        self.avoid.send(av.AvoidState(), t=0.0)  # no clock call: may be built outside a loop
        self.stats = {
            "sensing": LoopStats("sensing", cfg.rates.sensing_hz),
            "commander": LoopStats("commander", cfg.rates.commander_hz),
            "controller": LoopStats("controller", cfg.rates.controller_hz),
            "drivetrain": LoopStats("drivetrain", cfg.rates.drivetrain_hz),
        }
        self.p = av.AvoidParams.from_config(cfg)
        self.detector = Detector(cfg.detector)
        self.mission = ms.MissionState()
        self._paused = False
        self._estop = False
        # Safety.
        self._stale: dict[str, bool] = {}
        self.safe_stop: str | None = None
        self._fresh_since: float | None = None
        self._started_at: float | None = None
        self._first_input_t: float | None = None  # when any input first arrived
        self._link_seen = False
        self._conflicts: tuple[str, ...] = ()
        self._pose_jump: str | None = None  # latched until reset
        self._last_pose: tuple[int, float, Pose] | None = None  # seq, arrival, pose
        self.drivetrain = Drivetrain(plant, DriveLimits.from_config(cfg, self.p))
        self._watch = av.FlagWatch()  # the sensing task's
        self._hold_since: float | None = None
        self.journal = jr.Journal()
        self._shutdown = asyncio.Event()
        self.running = False

    # ------------------------------------------------------------------ lifetime

    async def run(self) -> None:
        """Run every task until `shutdown()` or cancellation; the wheels end at zero."""
        self.running = True
        self._started_at = self.clock.now()
        try:
            async with asyncio.TaskGroup() as tg:
                tg.create_task(self.plant.run(self.ports), name="plant")
                tg.create_task(self._sensing(), name="sensing")
                tg.create_task(self._periodic("commander", self._commander_tick), name="commander")
                tg.create_task(
                    self._periodic("controller", self._controller_tick), name="controller"
                )
                tg.create_task(
                    self._periodic("drivetrain", self._drivetrain_tick), name="drivetrain"
                )
                tg.create_task(self._watch_shutdown(), name="shutdown")
        except* _Shutdown:
            pass
        finally:
            self.running = False
            # An error or a cancellation ended the tasks mid-motion: brake here (the
            # tasks are gone) rather than stop abruptly and tumble the ball; then zero.
            await self.drivetrain.brake_to_stop(self.clock)

    def shutdown(self) -> None:
        self._shutdown.set()

    async def _watch_shutdown(self) -> None:
        await self._shutdown.wait()
        # Brake to a standstill first (a ball that is stopped abruptly from above its
        # stability speed tumbles), then end the tasks; bounded so exit stays prompt.
        dt = self.drivetrain
        deadline = self.clock.now() + brake_time(dt.state, dt.limits)
        while dt.state.moving and self.clock.now() < deadline:
            await self.clock.sleep(dt.limits.period)
        raise _Shutdown

    # ------------------------------------------------------------------ commands

    def goto(self, x: float, y: float) -> int:
        """Start a one-waypoint mission now; returns its id. Refused (CommandError
        `estopped` or `held`) while the robot may not move: a mission accepted while the
        plant is absent would start the robot long afterwards, when nobody expects it."""
        return self.set_waypoints([(x, y)])

    def set_waypoints(self, points: list[tuple[float, float]]) -> int:
        """Replace the mission with `points` at once (status shows it as soon as this
        returns); returns the new mission's id. Refused like `goto`."""
        self._refuse_motion_if_held()
        return self._start_mission(tuple(points))

    def stop(self) -> None:
        self._paused = True
        self.journal.emit(jr.Stopped(self.clock.now()))

    def resume(self) -> None:
        """Lift a pause (from `stop` or `reset`). Refused while held, like `goto`."""
        self._refuse_motion_if_held()
        self._paused = False
        self.journal.emit(jr.Resumed(self.clock.now()))
        log.info("%s: resumed by command", self.cfg.robot_id)

    def hold_reason(self) -> str | None:
        """Why the robot may not start moving now, or None."""
        if self._estop:
            return "estop"
        if self.safe_stop is not None:
            return f"safe_stop:{self.safe_stop}"
        problem = self._problem()
        if problem is not None:
            return problem
        if not self.plant.link_ok():
            return "plant link down"
        return None

    def _refuse_motion_if_held(self) -> None:
        if self._estop:
            raise CommandError("estopped", "emergency stop is latched; send reset first")
        why = self.hold_reason()
        if why is not None:
            raise CommandError("held", f"the robot is held ({why}); command not accepted")

    def estop(self) -> None:
        """Latched emergency stop: the wheels go to zero now, from the caller's context,
        as fast as the ball allows without tumbling (a tumble is the worse outcome):
        at or below the stability speed the command is zero at once (the motors then stop
        as fast as they can); above it, a braking ramp."""
        self._estop = True
        dt = self.drivetrain
        dt.preempt(self.clock.now(), av.WheelTarget(0.0, 0.0, estop_decel(dt.state, dt.limits),
                                                    "estop"), self.wheels.statistics().sent)
        self.journal.emit(jr.Estopped(self.clock.now()))

    def reset(self) -> None:
        """Clear the e-stop latch and a latched safe stop (a pose jump). As ISO 13850
        asks, clearing never starts motion by itself: the robot is left paused until a
        fresh `resume` or `goto`. A stop for inputs that are still stale stays."""
        was = jr.Reset(self.clock.now(), self._estop, self.safe_stop)
        self._estop = False
        self._pose_jump = None
        self._paused = True
        if self.safe_stop is not None and self._problem() is None:
            self.safe_stop = None
        self.journal.emit(was)
        log.info("%s: reset (%s); paused until resume or goto", self.cfg.robot_id,
                 {"estop": was.estop, "safe_stop": was.safe_stop})

    def get_params(self) -> dict[str, Any]:
        out = {}
        for key in RUNTIME_PARAMS:
            section, name = key.split(".")
            out[key] = getattr(getattr(self.cfg, section), name)
        return out

    def set_params(self, changes: dict[str, Any]) -> dict[str, Any]:
        bad = [k for k in changes if k not in RUNTIME_PARAMS]
        if bad:
            raise ConfigError(
                f"not changeable at run time (allowed: {', '.join(RUNTIME_PARAMS)})",
                source="config set", field=bad[0],
            )
        nested: dict[str, dict[str, Any]] = {}
        for key, value in changes.items():
            section, name = key.split(".")
            nested.setdefault(section, {})[name] = value
        cfg = with_overrides(self.cfg, nested)  # raises ConfigError naming the field
        params = av.AvoidParams.from_config(cfg)  # may reject a combination: before any change
        self.cfg, self.p = cfg, params
        self.drivetrain.limits = DriveLimits.from_config(cfg, params)
        if any(k.startswith("detector.") for k in changes):
            self.detector.retune(cfg.detector)  # keeps the learnt Earth field
        self.journal.emit(jr.ConfigChanged(self.clock.now(), changes))
        return self.get_params()

    def reset_stats(self) -> None:
        """Start every task's timing statistics afresh."""
        for s in self.stats.values():
            s.reset()

    @property
    def mission_state(self) -> MissionOutcome:
        return self.mission.outcome

    def add_event_listener(self, fn: Callable[[dict[str, Any]], None]) -> None:
        self.journal.add_listener(fn)

    @property
    def events(self) -> list[dict[str, Any]]:
        """The recent events, in their wire form."""
        return [e.as_dict() for e in self.journal.events]

    @property
    def detections(self) -> list[dict[str, Any]]:
        return [d.as_dict() for d in self.journal.detections]

    @property
    def avoidance_events(self) -> list[dict[str, Any]]:
        return [a.as_dict() for a in self.journal.avoidances]

    # ------------------------------------------------------------------ status

    def status(self) -> dict[str, Any]:
        pose = self.ports.pose.peek()
        state = self.avoid.peek()
        goal = self.goal.peek()
        plant = self.ports.status.peek()
        avoid_mode = state.value.mode.value if state else "idle"
        # What the robot is doing: a hold wins over the protocol's mode, which is kept
        # (it carries on from there once the hold is lifted).
        mode = ("estopped" if self._estop else "safe_stop" if self.safe_stop is not None
                else "paused" if self._paused else avoid_mode)
        return {
            "robot": self.cfg.robot_id,
            "t": self.clock.now(),
            "running": self.running,
            "mode": mode,
            "avoid_mode": avoid_mode,
            "hold": self.hold_reason(),
            "mission": {
                "state": self.mission.outcome.value,
                "id": self.mission.id,
                "index": self.mission.index,
                "waypoints": len(self.mission.points),
                "goal": None if goal is None or goal.value is None
                else [goal.value.x, goal.value.y],
            },
            "paused": self._paused,
            "estop": self._estop,
            "safe_stop": self.safe_stop,
            "stale": self._stale_inputs(),
            "conflicts": list(self._conflicts),
            "pose": None if pose is None else {
                "x_m": pose.value.x, "y_m": pose.value.y,
                "yaw_deg": math.degrees(pose.value.yaw), "v_mps": pose.value.v,
                "age_s": self.ports.pose.age(),
            },
            "wheels": {"left_mps": self.drivetrain.state.left,
                       "right_mps": self.drivetrain.state.right},
            "obstacle_flag": self._watch.flagged,
            "avoidance_events": self.journal.avoidance_total,
            "link_ok": self.plant.link_ok(),
            "plant": None if plant is None else {
                "tumbled": plant.value.tumbled, "contact": plant.value.contact,
                "watchdog_stopped": plant.value.watchdog_stopped,
                "faults": list(plant.value.faults), "counters": dict(plant.value.counters),
            },
            # Recomputed at most once a second of cycles: percentiles cost ~0.2 ms.
            "tasks": {k: s.summary(max_stale_cycles=int(s.rate_hz)).as_dict()
                      for k, s in self.stats.items()},
            "channels": {
                c.name: asdict(c.statistics())
                for c in (self.ports.mag, self.ports.pose, self.detection, self.avoid,
                          self.goal, self.wheels)
            },
        }

    # ------------------------------------------------------------------ loops

    async def _periodic(self, name: str, body: Callable[[float], None]) -> None:
        """Run `body` on absolute deadlines; a late cycle skips missed ones, never bursts."""
        stats = self.stats[name]
        period = stats.period
        # Deadlines on the clock's own grid (multiples of the period), so the tasks of
        # several robots in one process wake in the same loop iteration, not one by one.
        next_t = math.floor(self.clock.now() / period) * period
        while True:
            next_t += period
            await self.clock.sleep_until(next_t)
            now = self.clock.now()
            late = now - next_t
            if late > period:
                next_t += math.floor(late / period) * period
            w0 = time.perf_counter()
            body(now)
            stats.record(late, time.perf_counter() - w0)

    # -- sensing: paced by the magnetometer's own data rate

    async def _sensing(self) -> None:
        # The sample's age is watched by the controller's tick, not by a timeout here:
        # a timer armed and cancelled per sample cost ~5 % of a run.
        stats = self.stats["sensing"]
        last_seq = 0
        last_t: float | None = None
        while True:
            item = await self.ports.mag.wait_newer(last_seq)
            w0 = time.perf_counter()
            now = self.clock.now()
            if last_t is not None:
                stats.record(max(0.0, (now - last_t) - stats.period), 0.0)
            last_t = now
            last_seq = item.seq
            self._on_sample(now, item.value)
            stats.record_exec(time.perf_counter() - w0)

    def _on_sample(self, now: float, sample: MagSample) -> None:
        pose_item = self.ports.pose.peek()
        v = None if pose_item is None else pose_item.value.v
        det = self.detector.update(sample, v)
        self.detection.send(det)
        mode = self.avoid.peek().value.mode  # type: ignore[union-attr]
        frontal = math.radians(self.cfg.detector.frontal_sector_deg)
        self._watch, new = av.watch_flag(self._watch, det.flagged, det.magnitude, det.alpha,
                                         v, mode, self.p, frontal)
        if new:
            self._record_detection(now, det)
        if det.flagged and self._watch.pending:
            self._on_obstacle(now, det)

    def _record_detection(self, now: float, det: Detection) -> None:
        pose_item = self.ports.pose.peek()
        self.journal.detection(jr.DetectionRecord(
            now, det.alpha, det.magnitude, det.distance,
            None if pose_item is None else pose_item.value.x,
            None if pose_item is None else pose_item.value.y))

    def _on_obstacle(self, now: float, det: Detection) -> None:
        """Start the protocol for a flagged obstacle, if it can take one now. Also while
        e-stopped or paused: the hold keeps the wheels still, and the protocol carries
        on from where it is once released."""
        pose_item = self.ports.pose.peek()
        if pose_item is None:
            return
        state = self.avoid.peek()
        assert state is not None
        new, out, ev = av.on_detection(state.value, now, pose_item.value, det.alpha, self.p)
        if out is None:
            return
        self._watch = av.obstacle_taken(self._watch)
        self.avoid.send(new)
        sent = self.wheels.statistics().sent
        if out.max_decel < self.p.max_decel and self.drivetrain.state.last_t == now:
            # A braking ramp, and the drivetrain has already taken its step at this
            # instant: a second step now would double the deceleration within one
            # physics step (0.3 m/s² each in the sim, tumble at 0.5). Hold the ramp
            # for the next tick instead (≤ one drivetrain period later).
            self.drivetrain.hold(out, sent)
        else:
            # The stop goes out now, not at the controller's next tick.
            self.drivetrain.preempt(self.clock.now(), out, sent)
        if ev is not None:
            self._record_transition(ev)
            self.journal.avoidance(jr.AvoidanceRecord(
                now, det.alpha, ev.turn, ev.speed_at_detection_mps, bool(ev.braked),
                pose_item.value.x, pose_item.value.y))

    def _record_transition(self, ev: av.Transition) -> None:
        self.journal.transition(self.clock.now(), ev)

    # -- commander

    def _start_mission(self, points: tuple[tuple[float, float], ...]) -> int:
        """The commander's mission changes here, synchronously on the loop, so a
        command's reply and the next status already describe the new mission."""
        try:
            now = self.clock.now()
        except RuntimeError:  # built and given a mission before the loop runs
            now = 0.0
        self.mission = ms.apply(self.mission, points)
        self._paused = False
        fresh = av.on_new_goal(self.avoid.peek().value, now,  # type: ignore[union-attr]
                               self._watch.flagged)
        if fresh is not None:
            self.avoid.send(fresh, t=now)
        self.journal.emit(jr.MissionStarted(self.clock.now(), self.mission.id,
                                            len(self.mission.points)))
        return self.mission.id

    def _commander_tick(self, now: float) -> None:
        plant = self.ports.status.peek()
        tumbled = plant is not None and plant.value.tumbled
        mode = self.avoid.peek().value.mode  # type: ignore[union-attr]
        # (the pose is read only while it can matter: a read may take a posted pose)
        item = (self.ports.pose.peek() if self.mission.outcome is MissionOutcome.ACTIVE
                and not tumbled else None)
        pose = None if item is None else item.value
        self.mission, events = ms.advance(self.mission, now, pose, mode, tumbled,
                                          self.cfg.controller.waypoint_zone_m)
        for ev in events:
            self.journal.emit(ev)
        self.goal.send(self.mission.goal())

    # -- controller

    def _controller_tick(self, now: float) -> None:
        safety = self.cfg.safety
        pose_item = self.ports.pose.get()
        mag = self.ports.mag.peek()
        link = self.plant.link_ok()
        self._link_seen = self._link_seen or link
        if self._first_input_t is None and (pose_item or mag or link):
            self._first_input_t = now
        self._set_stale("pose", now - pose_item.t > safety.pose_max_age_s if pose_item
                        else self._never_came(now, safety.pose_max_age_s))
        self._set_stale("sensor", now - mag.t > safety.sensor_max_age_s if mag
                        else self._never_came(now, safety.sensor_max_age_s))
        goal_item = self.goal.peek()
        self._set_stale("goal", now - goal_item.t > safety.target_max_age_s if goal_item
                        else self._never_came(now, safety.target_max_age_s))
        self._set_stale("link", not link and (
            self._link_seen or self._never_came(now, safety.pose_max_age_s)))
        if pose_item is not None:
            self._check_pose_jump(now, pose_item.seq, pose_item.value)
        self._set_conflicts(tuple(self.plant.conflicts()))
        self._update_safe_stop(now)
        state_item = self.avoid.peek()
        assert state_item is not None
        state = state_item.value
        if pose_item is None:
            self.wheels.send(av.WheelTarget(0.0, 0.0, av.protective_decel(0.0, self.p), "no pose"))
            return
        pose = pose_item.value
        goal = None if goal_item is None or goal_item.value is None else goal_item.value
        # Never start on the strength of some inputs only: until the magnetometer and
        # the link have each been heard once, the robot waits (the detector is blind).
        waiting = [name for name, ok in (("sensor", mag is not None),
                                         ("link", self._link_seen)) if not ok]
        hold = self._estop or self._paused or self.safe_stop is not None or bool(waiting)
        self._hold_since, shifted = av.track_hold(state, self._hold_since, hold, now)
        if shifted is not None:
            state = shifted
            self.avoid.send(state)
        if hold or goal is None:
            if goal is None and state.mode is not av.Mode.IDLE:
                new, _, events = av.step(state, now, pose, None, self.p)
                for ev in events:
                    self._record_transition(ev)
                self.avoid.send(new)
            reason = "estop" if self._estop else ("paused" if self._paused else (
                f"safe_stop:{self.safe_stop}" if self.safe_stop else (
                    "waiting:" + ",".join(waiting) if waiting else "idle")))
            self.wheels.send(
                av.WheelTarget(0.0, 0.0, av.protective_decel(pose.v, self.p), reason)
            )
            return
        new, out, events = av.step(state, now, pose, (goal.x, goal.y), self.p, goal.final)
        for ev in events:
            self._record_transition(ev)
        if new is not state:
            self.avoid.send(new)
        self.wheels.send(out)

    # -- drivetrain

    def _drivetrain_tick(self, now: float) -> None:
        dt, max_age = self.drivetrain, self.cfg.safety.wheels_max_age_s
        item = self.wheels.get()
        was = dt.state.controller_stale
        target = dt.select(item, now, item is None and self._never_came(now, max_age))
        if dt.state.controller_stale != was:
            self._log_stale("controller", dt.state.controller_stale)
        if self._shutdown.is_set():
            target = shutdown_target(dt.state, dt.limits)
        elif self._estop:
            target = av.WheelTarget(0.0, 0.0, estop_decel(dt.state, dt.limits), "estop")
        elif self.safe_stop is not None:
            target = av.WheelTarget(0.0, 0.0, protective_decel(dt.state, dt.limits),
                                    f"safe_stop:{self.safe_stop}")
        dt.tick(now, target)

    # ------------------------------------------------------------------ safety

    def _never_came(self, now: float, max_age: float) -> bool:
        """Is an input that has not arrived yet overdue? After the start-up grace, yes;
        and once any other input has arrived, it is held to its own maximum age from
        then (a dead sensor beside a live pose is not given the whole grace)."""
        start = self._started_at if self._started_at is not None else now
        if now - start > self.cfg.safety.startup_grace_s:
            return True
        return self._first_input_t is not None and now - self._first_input_t > max_age

    def _set_stale(self, what: str, stale: bool) -> None:
        was = self._stale.get(what, False)
        if stale == was:
            return
        self._stale[what] = stale
        self._log_stale(what, stale)

    def _log_stale(self, what: str, stale: bool) -> None:
        if stale:
            log.warning("%s: input stale: %s", self.cfg.robot_id, what)
        else:
            log.warning("%s: input ok again: %s", self.cfg.robot_id, what)

    def _set_conflicts(self, conflicts: tuple[str, ...]) -> None:
        if conflicts == self._conflicts:
            return
        if conflicts:
            log.warning("%s: conflict: %s", self.cfg.robot_id, ", ".join(conflicts))
        else:
            log.warning("%s: conflict gone (was %s)", self.cfg.robot_id,
                        ", ".join(self._conflicts))
        self._conflicts = conflicts

    def _check_pose_jump(self, now: float, seq: int, pose: Pose) -> None:
        last = self._last_pose
        if last is not None and seq == last[0]:
            return
        self._last_pose = (seq, now, pose)
        if last is None or self._pose_jump is not None:
            return
        _, t_prev, prev = last
        # The plant's own stamps and our arrival times: the larger gap bounds the motion
        # (a stamp that went backwards is a restarted plant: only the margin is allowed).
        dt = max(now - t_prev, pose.t - prev.t, 0.0)
        reach = 1.5 * self.cfg.robot.max_wheel_speed_mps * dt + POSE_JUMP_MARGIN_M
        jump = math.hypot(pose.x - prev.x, pose.y - prev.y)
        if jump > reach:
            self._pose_jump = (f"pose jumped {jump * 100:.1f} cm in {dt:.3f} s "
                               f"(at most {reach * 100:.1f} cm possible)")
            log.warning("%s: %s: a restarted or second plant? held until reset",
                        self.cfg.robot_id, self._pose_jump)

    def _problem(self) -> str | None:
        """What the inputs say is wrong now (for the safe stop's name), or None."""
        parts = []
        if self._pose_jump is not None:
            parts.append("pose_jump")
        if self._conflicts:
            parts.append("conflict:" + ",".join(self._conflicts))
        stale = self._stale_inputs()
        if stale:
            parts.append("stale:" + ",".join(stale))
        return ";".join(parts) or None

    def _update_safe_stop(self, now: float) -> None:
        problem = self._problem()
        if problem is not None:
            self._fresh_since = None
            # Stale inputs matter while there is something to stop; a conflict or a
            # jump holds even an idle robot, so that no command starts it.
            latch = (self._pose_jump is not None or bool(self._conflicts)
                     or self.mission.outcome is MissionOutcome.ACTIVE
                     or self.drivetrain.state.moving)
            if self.safe_stop != problem and (self.safe_stop is not None or latch):
                was, self.safe_stop = self.safe_stop, problem
                self.journal.emit(jr.SafeStopped(now, problem, was))
                log.warning("%s: safe stop: %s", self.cfg.robot_id, problem)
            return
        if self.safe_stop is not None:
            if self._fresh_since is None:
                self._fresh_since = now
            elif now - self._fresh_since >= self.cfg.safety.recover_s:
                self.journal.emit(jr.Recovered(now, self.safe_stop))
                resuming = self.mission.outcome is MissionOutcome.ACTIVE and not self._paused
                log.warning("%s: recovered from safe stop (%s): inputs fresh for %.2f s%s",
                            self.cfg.robot_id, self.safe_stop, self.cfg.safety.recover_s,
                            f"; resuming mission {self.mission.id}" if resuming else "")
                self.safe_stop = None

    def _stale_inputs(self) -> list[str]:
        names = [k for k, v in self._stale.items() if v]
        if self.drivetrain.state.controller_stale:
            names.append("controller")
        return sorted(names)
