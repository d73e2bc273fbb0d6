"""The runtime: four tasks at their own rates under one supervisor (paper Fig. 8).

- sensing      — each magnetometer sample → detector → on a new obstacle, the
                 avoidance interrupt and the stop go out at once, from here;
- commander    — the mission (waypoint list) → the current goal;
- controller   — pose + goal + avoidance state → input health and holds → wheel
                 targets (pure pursuit, protocol);
- drivetrain   — wheel targets → acceleration/deceleration limits → the plant.

Each piece of state is a frozen record changed by pure steps, its writers named in
docs/architecture.md. Commands change the latches, the mission and (reset) the safety
record at once, on the loop (an e-stop also preempts the drivetrain); besides them each
record has one task as its writer, but the drivetrain's: its task, and the stop that the
sensing path sends at once. Channels have one writer each but the protocol's state: the
sensing path, the controller and a new mission each update it in one synchronous pure
step (no await in between, so no update is interleaved). A stale input brings a
controlled stop; every way out of `run()` leaves the wheels at zero.
"""

from __future__ import annotations

import asyncio
import logging
from collections.abc import Callable
from dataclasses import asdict, dataclass, replace
from typing import Any

from virgort.config import VirgoConfig
from virgort.control import avoidance as av
from virgort.control import rules
from virgort.detector import Detector
from virgort.messages import Detection, MagSample, Pose
from virgort.runtime import journal as jr
from virgort.runtime import mission as ms
from virgort.runtime import neighbours as nb
from virgort.runtime import safety as sf
from virgort.runtime.channels import Latest, Stamped
from virgort.runtime.clock import Clock
from virgort.runtime.drivetrain import DriveLimits, Drivetrain, estop_decel
from virgort.runtime.loops import paced, periodic
from virgort.runtime.mission import Goal, MissionOutcome
from virgort.runtime.params import RUNTIME_PARAMS, Tuning, get_params, with_changes
from virgort.runtime.plant import Plant, PlantPorts
from virgort.runtime.stats import LoopStats
from virgort.runtime.status import HELD_MODE, MissionStatus, RuntimeStatus

__all__ = ["RUNTIME_PARAMS", "Goal", "Links", "Runtime"]  # (Goal: moved to mission.py)

log = logging.getLogger("virgort.runtime")


@dataclass(frozen=True, slots=True)
class Links:
    """The channels between the tasks (writers: docs/architecture.md)."""

    detection: Latest[Detection]  # sensing
    avoid: Latest[av.AvoidState]  # sensing, controller, a new mission
    goal: Latest[Goal | None]  # commander
    wheels: Latest[av.WheelTarget]  # controller

    def all(self) -> tuple[Latest[Any], ...]:
        return (self.detection, self.avoid, self.goal, self.wheels)


class _Shutdown(Exception):
    """Raised inside the task group to end it on request."""


class Runtime:
    """The four tasks for one robot, and the records they own."""

    def __init__(self, cfg: VirgoConfig, plant: Plant, clock: Clock) -> None:
        self._tuning = Tuning.of(cfg)
        self.plant = plant
        self.clock = clock
        self.ports = PlantPorts.create(clock)
        self.links = Links(Latest("detection", clock), Latest("avoid_state", clock),
                           Latest("goal", clock), Latest("wheel_target", clock))
        self.links.avoid.send(av.AvoidState(), t=0.0)  # no clock call: built outside a loop?
        r = cfg.rates
        self.stats = {name: LoopStats(name, hz) for name, hz in (
            ("sensing", r.sensing_hz), ("commander", r.commander_hz),
            ("controller", r.controller_hz), ("drivetrain", r.drivetrain_hz))}
        self.detector = Detector(cfg.detector)
        self.journal = jr.Journal()
        self.drivetrain = Drivetrain(plant, DriveLimits.from_config(cfg, self.p))
        self.mission = ms.MissionState()  # commands (apply) and the commander (advance)
        self.latches = sf.Latches()  # commands only
        self.safety = sf.SafetyState()  # the controller (assess); `reset` clears it
        self._watch = rules.FlagWatch()  # the sensing task
        self._shutdown = asyncio.Event()
        self.running = False

    @property
    def cfg(self) -> VirgoConfig:
        return self._tuning.cfg

    @property
    def p(self) -> av.AvoidParams:
        return self._tuning.avoid

    @property
    def avoid(self) -> Latest[av.AvoidState]:
        return self.links.avoid

    @property
    def mission_state(self) -> MissionOutcome:
        return self.mission.outcome

    @property
    def safe_stop(self) -> str | None:  # its name, e.g. `stale:pose`
        return None if self.safety.stop is None else str(self.safety.stop)

    @property
    def events(self) -> list[dict[str, Any]]:  # (these three: in their wire form)
        return [e.as_dict() for e in self.journal.events]

    @property
    def detections(self) -> list[dict[str, Any]]:
        return [d.as_dict() for d in self.journal.detections]

    @property
    def avoidance_events(self) -> list[dict[str, Any]]:
        return [a.as_dict() for a in self.journal.avoidances]

    # ------------------------------------------------------------------ lifetime

    async def run(self) -> None:
        """Run every task until `shutdown()` or cancellation; the wheels end at zero."""
        self.running = True
        self.safety = replace(self.safety, started_at=self.clock.now())
        try:
            async with asyncio.TaskGroup() as tg:
                tg.create_task(self.plant.run(self.ports), name="plant")
                # sensing: paced by the magnetometer's own data rate
                tg.create_task(paced(self.clock, self.stats["sensing"], self.ports.mag,
                                     self._on_sample), name="sensing")
                for name, body in (("commander", self._commander_tick),
                                   ("controller", self._controller_tick),
                                   ("drivetrain", self._drivetrain_tick)):
                    tg.create_task(periodic(self.clock, self.stats[name], body), name=name)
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
        # The drivetrain brakes to a standstill under the shutdown hold (a ball stopped
        # abruptly above its stability speed tumbles), then the tasks end; bounded.
        await self.drivetrain.wait_stopped(self.clock)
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
        try:
            now = self.clock.now()
        except RuntimeError:  # built and given a mission before the loop runs
            now = 0.0
        self.mission = ms.apply(self.mission, tuple(points))
        self.latches = replace(self.latches, paused=False)
        fresh = rules.on_new_goal(self._avoid_state(), now, self._watch.flagged)
        if fresh is not None:
            self.links.avoid.send(fresh, t=now)
        self.journal.emit(jr.MissionStarted(self.clock.now(), self.mission.id,
                                            len(self.mission.points)))
        return self.mission.id

    def stop(self) -> None:
        self.latches = replace(self.latches, paused=True)
        self.journal.emit(jr.Stopped(self.clock.now()))

    def resume(self) -> None:
        """Lift a pause (from `stop` or `reset`). Refused while held, like `goto`."""
        self._refuse_motion_if_held()
        self.latches = replace(self.latches, paused=False)
        self.journal.emit(jr.Resumed(self.clock.now()))
        log.info("%s: resumed by command", self.cfg.robot_id)

    def hold_reason(self) -> str | None:
        """Why the robot may not start moving now, or None."""
        return sf.hold_reason(self.latches, self.safety, self.drivetrain.state.controller_stale,
                              self.plant.link_ok())

    def _refuse_motion_if_held(self) -> None:
        sf.refuse_motion(self.latches, self.hold_reason())

    def estop(self) -> None:
        """Latched emergency stop: wheels to zero now, from the caller's context, as fast as
        the ball allows without tumbling: at or below the stability speed at once, else a ramp."""
        self.latches = replace(self.latches, estop=True)
        dt = self.drivetrain
        stop = av.WheelTarget(0.0, 0.0, estop_decel(dt.state, dt.limits), "estop")
        dt.preempt(self.clock.now(), stop, self.links.wheels.statistics().sent)
        self.journal.emit(jr.Estopped(self.clock.now()))

    def reset(self) -> None:
        """Clear the e-stop latch and a latched safe stop (a pose jump). As ISO 13850
        asks, clearing never starts motion by itself: the robot is left paused until a
        fresh `resume` or `goto`. A stop for inputs that are still stale stays."""
        was = jr.Reset(self.clock.now(), self.latches.estop, self.safe_stop)
        self.latches = sf.Latches(estop=False, paused=True)
        self.safety = sf.cleared(self.safety, self.drivetrain.state.controller_stale)
        self.journal.emit(was)
        log.info("%s: reset (%s); paused until resume or goto", self.cfg.robot_id,
                 {"estop": was.estop, "safe_stop": was.safe_stop})

    def get_params(self) -> dict[str, Any]:
        return get_params(self.cfg)

    def set_params(self, changes: dict[str, Any]) -> dict[str, Any]:
        tuning = with_changes(self._tuning, changes)  # ConfigError before any change
        self._tuning = tuning
        self.drivetrain.limits = DriveLimits.from_config(tuning.cfg, tuning.avoid)
        if any(k.startswith("detector.") for k in changes):
            self.detector.retune(tuning.cfg.detector)  # keeps the learnt Earth field
        self.journal.emit(jr.ConfigChanged(self.clock.now(), changes))
        return self.get_params()

    def reset_stats(self) -> None:  # every task's timing statistics afresh
        for s in self.stats.values():
            s.reset()

    def add_event_listener(self, fn: Callable[[dict[str, Any]], None]) -> None:
        self.journal.add_listener(fn)

    # ------------------------------------------------------------------ status

    def status(self) -> dict[str, Any]:
        """The status in its wire form (`RuntimeStatus.as_dict`)."""
        return self.status_record().as_dict()

    def status_record(self) -> RuntimeStatus:
        pose, state = self.ports.pose.peek(), self.links.avoid.peek()
        goal, plant = self.links.goal.peek(), self.ports.status.peek()
        avoid_mode = state.value.mode if state else av.Mode.IDLE
        hold = sf.hold(self.latches, self.safety.stop)
        wheels = self.drivetrain.state
        channels: tuple[Latest[Any], ...] = (self.ports.mag, self.ports.pose, *self.links.all())
        return RuntimeStatus(
            robot=self.cfg.robot_id, t=self.clock.now(), running=self.running,
            mode=avoid_mode if hold is None else HELD_MODE[hold.kind],
            avoid_mode=avoid_mode, hold=self.hold_reason(),
            mission=MissionStatus.of(self.mission, None if goal is None else goal.value),
            paused=self.latches.paused, estop=self.latches.estop, safe_stop=self.safe_stop,
            stale=sf.stale_inputs(self.safety, wheels.controller_stale),
            conflicts=self.safety.conflicts,
            pose=None if pose is None else pose.value, pose_age=self.ports.pose.age(),
            wheels=(wheels.left, wheels.right), obstacle_flag=self._watch.flagged,
            avoidance_events=self.journal.avoidance_total, link_ok=self.plant.link_ok(),
            plant=None if plant is None else plant.value,
            # Recomputed at most once a second of cycles: percentiles cost ~0.2 ms.
            tasks={k: s.summary(max_stale_cycles=int(s.rate_hz)).as_dict()
                   for k, s in self.stats.items()},
            channels={c.name: asdict(c.statistics()) for c in channels},
            right_of_way=nb.duty_of(self.links.wheels.peek()))

    def _avoid_state(self) -> av.AvoidState:
        item = self.links.avoid.peek()
        assert item is not None  # sent in __init__
        return item.value

    # ------------------------------------------------------------------ loops

    def _on_sample(self, now: float, sample: MagSample) -> None:
        pose_item = self.ports.pose.peek()
        v = None if pose_item is None else pose_item.value.v
        det = self.detector.update(sample, v)
        self.links.detection.send(det)
        tuning, state = self._tuning, self._avoid_state()
        self._watch, new = rules.watch_flag(self._watch, det.flagged, det.magnitude, det.alpha,
                                         v, state.mode, tuning.avoid, tuning.frontal)
        if new:
            self.journal.detection(jr.DetectionRecord.of(
                now, det, None if pose_item is None else pose_item.value))
        if careful := rules.caution(state, self._watch, now, tuning.avoid):
            self.links.avoid.send(careful)  # steel may be near: slow down before a flag
        if det.flagged and self._watch.pending:
            self._on_obstacle(now, det.alpha)

    def _on_obstacle(self, now: float, alpha: float) -> None:
        """Start the protocol for a flagged obstacle if it can take one now, also while
        held: the hold keeps the wheels still, and the protocol carries on once released."""
        pose_item = self.ports.pose.peek()
        if pose_item is None:
            return
        pose = pose_item.value
        alpha = nb.flag_bearing(self._tuning.right_of_way, self.ports.neighbours, now, pose, alpha)
        new, out, ev = av.on_detection(self._avoid_state(), now, pose, alpha, self.p)
        if out is None:
            return
        self._watch = rules.obstacle_taken(self._watch)
        self.links.avoid.send(new)
        self.drivetrain.interrupt(now, self.clock.now(), out,  # now, not at the next tick
                                  self.links.wheels.statistics().sent)
        if ev is not None:
            self.journal.transition(self.clock.now(), ev)
            self.journal.avoidance(jr.AvoidanceRecord.of(now, alpha, ev, pose))

    def _commander_tick(self, now: float) -> None:
        plant = self.ports.status.peek()
        tumbled = plant is not None and plant.value.tumbled
        mode = self._avoid_state().mode
        # (the pose is read only while it can matter: a read may take a posted pose)
        item = (self.ports.pose.peek() if self.mission.outcome is MissionOutcome.ACTIVE
                and not tumbled else None)
        pose = None if item is None else item.value
        self.mission, events = ms.advance(self.mission, now, pose, mode, tumbled,
                                          self.cfg.controller.waypoint_zone_m)
        for ev in events:
            self.journal.emit(ev)
        self.links.goal.send(self.mission.goal())

    def _controller_tick(self, now: float) -> None:
        pose_item, mag = self.ports.pose.get(), self.ports.mag.peek()
        goal_item = self.links.goal.peek()
        self._assess(now, pose_item, mag, goal_item)
        state = self._avoid_state()
        wheels = self.links.wheels
        if pose_item is None:
            wheels.send(av.WheelTarget(0.0, 0.0, av.protective_decel(0.0, self.p), "no pose"))
            return
        pose = pose_item.value
        goal = None if goal_item is None else goal_item.value
        hold = sf.hold(self.latches, self.safety.stop,
                       waiting=sf.waiting(mag is not None, self.safety.link_seen))
        hold_since, shifted = rules.track_hold(state, self.safety.hold_since, hold is not None,
                                            now)
        if hold_since != self.safety.hold_since:
            self.safety = replace(self.safety, hold_since=hold_since)
        if shifted is not None:
            state = shifted
            self.links.avoid.send(state)
        if hold is not None or goal is None:
            if goal is None and state.mode is not av.Mode.IDLE:
                self._protocol_step(now, state, pose, None)
            reason = "idle" if hold is None else hold.reason
            wheels.send(av.WheelTarget(0.0, 0.0, av.protective_decel(pose.v, self.p), reason))
            return
        wheels.send(self._protocol_step(now, state, pose, goal))

    def _protocol_step(self, now: float, state: av.AvoidState, pose: Pose,
                       goal: Goal | None) -> av.WheelTarget:
        new, out, events = (av.step(state, now, pose, None, self.p) if goal is None else
                            av.step(state, now, pose, (goal.x, goal.y), self.p, goal.final))
        for ev in events:
            self.journal.transition(self.clock.now(), ev)
        if new is not state:
            self.links.avoid.send(new)
        return nb.yielded(self._tuning.right_of_way, self.ports.neighbours, now, pose, state.mode,
                          out, self.p, self.links.wheels.peek(), self.journal)  # who gives way

    def _assess(self, now: float, pose: Stamped[Pose] | None, mag: Stamped[MagSample] | None,
                goal: Stamped[Goal | None] | None) -> None:
        """The inputs' health and the safe stop, for this cycle."""
        dt = self.drivetrain.state
        inputs = sf.Inputs(now, pose, None if mag is None else mag.t,
                           None if goal is None else goal.t, self.plant.link_ok(),
                           tuple(self.plant.conflicts()), dt.controller_stale,
                           self.mission.outcome is MissionOutcome.ACTIVE, dt.moving)
        old = self.safety
        self.safety, events = sf.assess(old, inputs, self._tuning.safety)
        for note in sf.health_notes(old, self.safety):
            log.warning("%s: %s", self.cfg.robot_id, note)
        resuming = (self.mission.id if events and self.mission.outcome is MissionOutcome.ACTIVE
                    and not self.latches.paused else None)
        for ev in events:
            self.journal.emit(ev)
            log.warning("%s: %s", self.cfg.robot_id,
                        sf.stop_note(ev, self._tuning.safety.recover, resuming))

    def _drivetrain_tick(self, now: float) -> None:
        dt = self.drivetrain
        item = self.links.wheels.get()
        was = dt.state.controller_stale
        overdue = item is None and sf.never_came(self.safety, now, dt.limits.max_age,
                                                 self._tuning.safety)
        target = dt.select(item, now, overdue)
        if dt.state.controller_stale != was:
            log.warning("%s: input %s: controller", self.cfg.robot_id,
                        "stale" if dt.state.controller_stale else "ok again")
        hold = sf.hold(self.latches, self.safety.stop, shutting_down=self._shutdown.is_set())
        dt.tick(now, target if hold is None else dt.enforce(hold, target))
