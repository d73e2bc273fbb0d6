"""The simulated world: robots and obstacles on one fixed physics grid, the magnetometer
each robot would read, and the samples it hands to subscribers. Pure stepping on the
world's own time; no clock or I/O — `virgort.sim.plant` puts it on a clock and delivers
its samples.

The world composes its parts: `sim.geometry` (obstacles), `sim.field` (what they and other
robots add to the field), `sim.ball` (one ball's physics step: motors, watchdog brake,
tumble, pose), `sim.contacts` (contacts and non-penetration) and `sim.robot` (each robot's
record). Names callers have always imported from here are re-exported (`__all__`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from typing import Any, Literal

import numpy as np

from virgort.config import VirgoConfig
from virgort.errors import VirgortError
from virgort.messages import MagSample, PlantStatus, Pose
from virgort.sim.ball import BallParams, BallState, Drive, step_ball
from virgort.sim.contacts import resolve_contacts
from virgort.sim.field import (
    FieldModel,
    LawFieldModel,
    MagneticsFieldModel,
    TabulatedFieldModel,
    make_field_model,
)
from virgort.sim.geometry import Box, Obstacle, Wall, nearest_point
from virgort.sim.robot import SimRobot, TumbleEvent
from virgort.units import UT

# The world's own names, and those of the modules split out of it that callers have always
# imported from here (`from virgort.sim.world import Box, SimWorld`).
__all__ = [
    "UT",
    "Box",
    "FieldModel",
    "LawFieldModel",
    "MagneticsFieldModel",
    "Obstacle",
    "SimRobot",
    "SimWorld",
    "TabulatedFieldModel",
    "TumbleEvent",
    "Wall",
    "make_field_model",
    "nearest_point",
]

MagCallback = Callable[[str, MagSample], None]
PoseCallback = Callable[[str, Pose], None]
StatusCallback = Callable[[str, PlantStatus], None]
SampleKind = Literal["mag", "pose", "status"]


class SimWorld:
    """Robots and obstacles on one fixed physics grid (`sim.physics_hz`).

    `advance_to(t)` integrates whole steps up to `t` and emits, to subscribers, each
    robot's MagSample (`mag_hz`), Pose (`pose_hz`) and PlantStatus (`status_hz`, and at
    once on a tumble, contact or watchdog edge). Deterministic for a given seed.
    """

    def __init__(
        self, cfg: VirgoConfig, obstacles: Iterable[Obstacle] = (), seed: int | None = None,
        *, start: float = 0.0, field_model: FieldModel | None = None, keep_trace: bool = True,
    ) -> None:
        self.cfg = cfg
        # Each robot's (t, x, y, yaw, v) trace, for a scenario's report and plots; a
        # plant that runs for days (`virgort sim`, the mock firmware) keeps none.
        self.keep_trace = keep_trace
        self.obstacles: list[Obstacle] = list(obstacles)
        self.seed = cfg.sim.seed if seed is None else seed
        self.field = field_model if field_model is not None else make_field_model(cfg)
        sim = cfg.sim
        self.dt = 1.0 / sim.physics_hz
        self.radius = cfg.robot.shell_radius_m
        self.track = cfg.robot.track_m
        self.max_wheel = cfg.robot.max_wheel_speed_mps
        self.ball = BallParams.from_config(cfg)
        self.robots: dict[str, SimRobot] = {}
        self._order: list[SimRobot] = []
        self._rngs: list[np.random.Generator] = []
        self._earth = tuple(float(c) * UT for c in sim.earth_field_ut)
        self._noise_buf: list[list[float]] = []
        self._residual = tuple(float(c) for c in self.field.self_residual())
        self._ranges()
        # robot id → one {kind: callback} per subscription, in subscription order.
        self._subs: dict[str, list[dict[SampleKind, Callable[[str, Any], None]]]] = {}
        self._samplers: dict[SampleKind, Callable[[SimRobot, float], object]] = {
            "mag": self.sample_mag, "pose": self.sample_pose, "status": self.status}
        self.started = False
        self.reset_time(start)

    # -- setup --------------------------------------------------------------

    def reset_time(self, start: float) -> None:
        """Put the world's time origin at `start` (before the first step)."""
        self.t0 = float(start)
        self.k = 0
        sim = self.cfg.sim
        self._due = {
            "mag": self.t0 + 1.0 / sim.mag_hz,
            "pose": self.t0 + 1.0 / sim.pose_hz,
            "status": self.t0,
            "trace": self.t0,
        }
        self._period = {
            "mag": 1.0 / sim.mag_hz, "pose": 1.0 / sim.pose_hz,
            "status": 1.0 / sim.status_hz, "trace": 1.0 / sim.trace_hz,
        }

    def start(self, t: float) -> None:
        """Begin at time `t` (once): from now on commands may carry `now`."""
        if not self.started:
            self.reset_time(t)
            self.started = True

    @property
    def t(self) -> float:
        return self.t0 + self.k * self.dt

    def add_robot(self, robot_id: str, x: float, y: float, yaw: float, *,
                  parked: bool = False) -> SimRobot:
        if robot_id in self.robots:
            raise VirgortError(f"robot {robot_id!r} is already in the world")
        r = SimRobot(robot_id, len(self._order), float(x), float(y), float(yaw), parked=parked)
        self.robots[robot_id] = r
        self._order.append(r)
        # One stream per robot, so adding a robot never changes another robot's noise.
        self._rngs.append(np.random.default_rng([self.seed, r.index]))
        self._noise_buf.append([])
        return r

    def subscribe(self, robot_id: str, *, on_mag: MagCallback | None = None,
                  on_pose: PoseCallback | None = None,
                  on_status: StatusCallback | None = None) -> None:
        """Call `on_x(robot_id, sample)` as each of the robot's samples is produced.
        Callbacks run inside `advance_to` and must not block."""
        if robot_id not in self.robots:
            raise VirgortError(f"no robot {robot_id!r} in the world")
        given: tuple[tuple[SampleKind, Callable[[str, Any], None] | None], ...] = (
            ("mag", on_mag), ("pose", on_pose), ("status", on_status))
        callbacks = {kind: cb for kind, cb in given if cb is not None}
        self._subs.setdefault(robot_id, []).append(callbacks)

    # -- commands -------------------------------------------------------------

    def command(self, robot_id: str, left: float, right: float, now: float | None = None) -> None:
        """Set a robot's wheel targets (latest wins) and feed its watchdog. With `now`,
        the world first catches up to that time, so the command takes effect on time."""
        if now is not None and self.started:
            self.advance_to(now)
        r = self.robots[robot_id]
        r.target_left = float(left)
        r.target_right = float(right)
        r.cmd_t = self.t
        r.commands += 1

    # -- stepping ---------------------------------------------------------------

    def next_emit_time(self) -> float:
        """Grid time of the next sample (when a plant loop should wake)."""
        due = min(self._due["mag"], self._due["pose"], self._due["status"])
        steps = math.ceil((due - self.t0) / self.dt - 1e-9)
        return self.t0 + max(steps, self.k + 1) * self.dt

    def advance_to(self, t: float) -> None:
        """Integrate every whole physics step up to `t`, emitting samples as they fall due."""
        while self.t0 + (self.k + 1) * self.dt <= t + 1e-9:
            self.step()

    def step(self, dt: float | None = None) -> None:
        """One physics step (of the grid's dt; a `dt` argument must match it)."""
        if dt is not None and abs(dt - self.dt) > 1e-12:
            raise VirgortError(f"step dt {dt} differs from the physics grid {self.dt}")
        dt = self.dt
        self.k += 1
        now = self.t
        for r in self._order:
            self._move(r, now, dt)
        self._collide()
        due, period = self._due, self._period
        if self.keep_trace and now >= due["trace"] - 1e-9:
            for r in self._order:
                if not r.parked:
                    r.trace.append((now, r.x, r.y, r.yaw, r.v))
            due["trace"] += period["trace"]
        for name in ("mag", "pose"):
            if now >= due[name] - 1e-9:
                self._emit(name, now)
                while due[name] <= now + 1e-9:
                    due[name] += period[name]
        periodic = now >= due["status"] - 1e-9
        if periodic:
            while due["status"] <= now + 1e-9:
                due["status"] += period["status"]
        self._emit("status", now, periodic)

    def _move(self, r: SimRobot, now: float, dt: float) -> None:
        """Step robot r's ball (`virgort.sim.ball.step_ball`) and record what changed."""
        was_stopped = r.watchdog_stopped
        state, tumble = step_ball(
            BallState(r.x, r.y, r.yaw, r.left, r.right, r.v, r.omega, was_stopped,
                      r.tumble is not None),
            Drive(r.target_left, r.target_right, now - r.cmd_t, r.commands > 0),
            dt, self.ball,
        )
        if state.watchdog_stopped != was_stopped:
            r.watchdog_stopped = state.watchdog_stopped
            r._status_dirty = True
            if state.watchdog_stopped:
                r.watchdog_trips += 1
        r.x, r.y, r.yaw = state.x, state.y, state.yaw
        r.left, r.right, r.v, r.omega = state.left, state.right, state.v, state.omega
        if tumble is not None:
            r.tumble = TumbleEvent(now, tumble.speed_mps, tumble.decel_mps2)
            r.target_left = r.target_right = 0.0
            r._status_dirty = True
        r.path_length_m += abs(state.v) * dt

    def _collide(self) -> None:
        """Contacts and non-penetration (`virgort.sim.contacts`)."""
        # Both this robot and any other may close in by one full-speed step.
        shrink = 2.0 * self.max_wheel * self.dt * 1.5
        resolve_contacts(self._order, self.obstacles, self.radius, shrink)

    # -- samples -------------------------------------------------------------

    def _ranges(self) -> None:
        """How far each kind of obstacle reaches before its field drops under the floor."""
        floor = self.cfg.sim.field_floor_ut * UT
        cap = self.cfg.sim.field_cutoff_m
        fm = self.field

        def reach(strength: Callable[[float], float], start: float) -> float:
            d = start
            while d < cap and strength(d) >= floor:
                d += 0.005
            return min(d, cap)

        self._reach_wall = reach(lambda d: float(np.linalg.norm(fm.wall(d, 0.0))), 0.03)
        self._reach_robot = reach(lambda d: float(np.linalg.norm(fm.robot((d, 0.0), 0.0))),
                                  2 * self.radius)

        def reach_box(sz: float) -> float:
            return reach(lambda d: float(np.linalg.norm(fm.box((d + sz / 2, 0.0), sz, 0.0))),
                         0.03)

        self._reach_box = {
            size: reach_box(size)
            for size in {ob.size_m for ob in self.obstacles if isinstance(ob, Box)}
        }

    def mag_field(self, r: SimRobot) -> tuple[float, float, float]:
        """The true body-frame field at robot `r`'s sensor, T (no noise)."""
        c, s = math.cos(r.yaw), math.sin(r.yaw)
        e = self._earth
        bx = c * e[0] + s * e[1] + self._residual[0]
        by = -s * e[0] + c * e[1] + self._residual[1]
        bz = e[2] + self._residual[2]
        field = self.field
        for ob in self.obstacles:
            if isinstance(ob, Box):
                dx, dy = ob.x - r.x, ob.y - r.y
                # Cheap reject before the exact distance: centre distance minus half diagonal.
                if math.hypot(dx, dy) - 0.7072 * ob.size_m > self._reach_box[ob.size_m]:
                    continue
                v = field.box((c * dx + s * dy, -s * dx + c * dy), ob.size_m, ob.yaw - r.yaw)
            else:
                qx, qy, d = nearest_point(ob, r.x, r.y)
                if d > self._reach_wall:
                    continue
                # A finite wall counts as the infinite wall through its nearest point
                # (edge effects ignored); for an infinite wall that is exact.
                v = field.wall(max(d, 1e-4), math.atan2(qy - r.y, qx - r.x) - r.yaw)
            bx += v[0]
            by += v[1]
            bz += v[2]
        reach2 = self._reach_robot * self._reach_robot
        for o in self._order:
            if o is r:
                continue
            dx, dy = o.x - r.x, o.y - r.y
            if dx * dx + dy * dy > reach2:
                continue
            v = field.robot((c * dx + s * dy, -s * dx + c * dy), o.yaw - r.yaw)
            bx += v[0]
            by += v[1]
            bz += v[2]
        return bx, by, bz

    def _normals(self, r: SimRobot, n: int) -> list[float]:
        """n standard normal draws from r's own stream (drawn in blocks: numpy per call
        would cost more than the whole sample)."""
        buf = self._noise_buf[r.index]
        if len(buf) < n:
            buf.extend(self._rngs[r.index].standard_normal(4096).tolist())
        out = buf[-n:]
        del buf[-n:]
        return out

    def sample_mag(self, r: SimRobot, now: float | None = None) -> MagSample:
        """A noisy magnetometer reading with the IMU yaw (draws from r's noise stream)."""
        sim = self.cfg.sim
        n0, n1, n2, n3 = self._normals(r, 4)
        bx, by, bz = self.mag_field(r)
        sig = sim.mag_noise_ut * UT
        r.mag_seq += 1
        yaw = math.remainder(r.yaw + math.radians(sim.yaw_noise_deg) * n3, math.tau)
        return MagSample(self.t if now is None else now, r.mag_seq,
                         bx + sig * n0, by + sig * n1, bz + sig * n2, yaw, r.omega)

    def sample_pose(self, r: SimRobot, now: float | None = None) -> Pose:
        """A pose with position noise; v and omega are the shell's true speeds."""
        nx, ny = self._normals(r, 2)
        sig = self.cfg.sim.pose_noise_m
        r.pose_seq += 1
        return Pose(self.t if now is None else now, r.pose_seq, r.x + sig * nx,
                    r.y + sig * ny, r.yaw, r.v, r.omega)

    def status(self, r: SimRobot, now: float | None = None) -> PlantStatus:
        r.status_seq += 1
        faults = ("tumbled",) if r.tumbled else ()
        return PlantStatus(
            self.t if now is None else now, r.status_seq, tumbled=r.tumbled,
            contact=r.contact, watchdog_stopped=r.watchdog_stopped, faults=faults,
            counters={"contacts": r.contacts, "watchdog_trips": r.watchdog_trips,
                      "tumbles": int(r.tumbled), "commands": r.commands,
                      "mag_samples": r.mag_seq, "pose_samples": r.pose_seq},
        )

    def _emit(self, kind: SampleKind, now: float, periodic: bool = True) -> None:
        """Take each subscribed robot's `kind` sample at `now` (noise drawn and sequence
        counted even for a subscription without a callback of that kind) and hand it to
        its callbacks. Statuses go out on the `periodic` beat, or at once on a change."""
        sample = self._samplers[kind]
        for rid, subs in self._subs.items():
            r = self.robots[rid]
            if kind == "status":
                if not (periodic or r._status_dirty):
                    continue
                r._status_dirty = False
            value = sample(r, now)
            for callbacks in subs:
                cb = callbacks.get(kind)
                if cb is not None:
                    cb(rid, value)

    # -- results -------------------------------------------------------------

    def summary(self) -> dict[str, dict[str, object]]:
        """Per robot: what happened (for reports and scenario tests), SI units."""
        return {
            r.robot_id: {
                "x_m": r.x, "y_m": r.y, "yaw_rad": r.yaw,
                "path_length_m": r.path_length_m,
                "min_clearance_m": r.min_clearance_m,
                "contacts": r.contacts,
                "tumbled": r.tumbled,
                "tumble": None if r.tumble is None else {
                    "t": r.tumble.t, "speed_mps": r.tumble.speed_mps,
                    "decel_mps2": r.tumble.decel_mps2},
                "watchdog_trips": r.watchdog_trips,
            }
            for r in self._order if not r.parked
        }
