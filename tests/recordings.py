"""Small recordings for the replay and plot tests, written through `Recording` from a
simulated world: the robot drives straight at paper_right's steel cube, the real
`Detector` judges every sample, and the robot stops when it flags.

`runtime_view=True` writes what the runtime's own recording would (mag, pose, wheels,
a detection per sample with the speed given, transitions, config, world);
`runtime_view=False` only what a recorder on the wire sees (mag, pose, wheels, events
with the transition in its wire form): no detection channel, no config, no world.
"""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

from virgort.detector.detector import Detector
from virgort.harness import scenario_config, shipped_scenario
from virgort.messages import MagSample, Pose, WheelCommand
from virgort.record.writer import Recording, sim_ns
from virgort.sim.scenario import load_scenario


def approach_recording(path: Path, *, runtime_view: bool = True, robot: str = "r1",
                       seconds: float = 20.0, after_stop_s: float = 2.0,
                       tamper_seq: int | None = None, overrides: tuple[str, ...] = (),
                       config_extra: dict | None = None) -> dict:
    """Write the recording; return what happened (flag time, α, pose at the flag).
    `tamper_seq`: the recorded verdict of that sample gets an α one ulp off;
    `overrides`: `--set` texts for the config the detector runs with (and is recorded);
    `config_extra`: {section: {key: value}} added to the recorded config only (as a file
    from another version of virgort would carry)."""
    scen = load_scenario(shipped_scenario("paper_right"))
    cfg = scenario_config(scen, overrides=[f"robot_id={robot}", *overrides])
    world = scen.build_world(cfg)
    det = Detector(cfg.detector)
    state: dict = {"pose": None, "flag_t": None, "seq": 0}
    speed = 0.03
    rec = Recording(path, kind="scenario" if runtime_view else "recorder")
    if runtime_view:
        data = cfg.model_dump(mode="json")
        for section, keys in (config_extra or {}).items():
            data[section] = {**data[section], **keys}
        rec.config(robot, data)
        rec.world({"obstacles": [ob.model_dump() for ob in scen.obstacles],
                   "robots": [{"id": robot, "start": [0.0, 0.0],
                               "waypoints": [[w.x_m, w.y_m] for w in scen.waypoints]}]})

    def event(t: float, kind: str, body: dict) -> None:
        state["seq"] += 1
        rec.event(robot, t, state["seq"], kind, body, sim_ns(t))

    def on_pose(_rid: str, p: Pose) -> None:
        state["pose"] = p
        rec.pose(robot, p, sim_ns(p.t))

    def on_mag(_rid: str, s: MagSample) -> None:
        p = state["pose"]
        v = None if p is None else p.v
        d = det.update(s, v)
        rec.mag(robot, s, sim_ns(s.t))
        if runtime_view:
            if s.seq == tamper_seq:
                d = replace(d, alpha=math.nextafter(d.alpha, math.inf))
            rec.detection(robot, d, v, sim_ns(s.t))
        if d.flagged and state["flag_t"] is None and p is not None:
            state.update(flag_t=s.t, alpha=d.alpha, x=p.x, y=p.y)
            world.command(robot, 0.0, 0.0)
            rec.wheels(robot, WheelCommand(s.t, 2, 0.0, 0.0, "stop"), sim_ns(s.t))
            # where the turn would take it: L1 to the side away from the obstacle
            side = 1.0 if d.alpha < 0 else -1.0
            pi = [p.x + 0.12 * math.cos(p.yaw + side * math.pi / 2),
                  p.y + 0.12 * math.sin(p.yaw + side * math.pi / 2)]
            wire = {"t_s": round(s.t, 4), "type": "transition", "from": "tracking",
                    "to": "stopping", "reason": "obstacle",
                    "alpha_deg": math.degrees(d.alpha), "turn": "ccw" if side > 0 else "cw",
                    "speed_at_detection_mps": p.v, "braked": False, "intermediate": None}
            turning = {**wire, "from": "stopped", "to": "turning", "reason": "settled",
                       "intermediate": pi}
            if runtime_view:
                rec.transition(robot, wire, sim_ns(s.t))
                rec.transition(robot, turning, sim_ns(s.t))
            event(s.t, "transition", wire)
            event(s.t, "transition", turning)
            state["pi"] = pi

    world.subscribe(robot, on_mag=on_mag, on_pose=on_pose)
    world.start(0.0)
    world.command(robot, speed, speed)
    rec.wheels(robot, WheelCommand(0.0, 1, speed, speed, "track"), 0)
    event(0.0, "mission", {"t_s": 0.0, "type": "mission", "id": 1, "waypoints": 1})
    t = 0.0
    while t < seconds:
        t += 0.01
        world.advance_to(t)
        stopped = state["flag_t"] is not None
        world.command(robot, 0.0 if stopped else speed, 0.0 if stopped else speed)  # watchdog
        if state["flag_t"] is not None and t > state["flag_t"] + after_stop_s:
            break
    rec.close()
    return state
