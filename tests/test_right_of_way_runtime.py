"""The right-of-way rule in the runtime: each runtime follows the other robots' poses
(ageing them) and yields by the rule; on the virtual clock, robots that meet do not
touch, the one with the other on its right waits, and both reach their goals."""

from __future__ import annotations

from typing import Any

import pytest

from virgort.harness import RobotOutcome, run_scenario, scenario_config, shipped_scenario
from virgort.messages import Pose
from virgort.runtime.neighbours import IDLE_AFTER_S, Neighbours, Seen, body
from virgort.sim.scenario import Scenario, load_scenario

pytestmark = pytest.mark.slow


class _Clock:
    """A clock that moves only when the test sets `t`."""

    def __init__(self) -> None:
        self.t = 0.0

    def now(self) -> float:
        return self.t


def _pose(x: float, y: float, yaw: float, v: float) -> Pose:
    return Pose(t=0.0, seq=0, x=x, y=y, yaw=yaw, v=v)


def test_a_stale_neighbour_is_unknown_and_a_still_one_turns_idle() -> None:
    """A pose older than the maximum age is left out; a neighbour standing still is
    taken to mean to drive on (at our cruise) until it has stood still IDLE_AFTER_S."""
    clock = _Clock()
    nb = Neighbours(clock)  # type: ignore[arg-type]  # (only `now` is used)
    nb.update("r2", _pose(0.1, 0.0, 0.0, 0.03))
    clock.t = 0.2
    nb.update("r3", _pose(0.0, 0.1, 0.0, 0.0))
    clock.t = 0.6
    assert [s.rid for s in nb.fresh(clock.t, 0.5)] == ["r3"]  # r2's pose is 0.6 s old
    r3 = nb.fresh(clock.t, 0.5)[0]
    still = body(r3, clock.t, cruise=0.04)
    assert still is not None and still.speed == 0.04 and not still.moving
    moving = body(Seen("r2", _pose(0, 0, 0.0, -0.02), 0.0, 0.0), 0.0, cruise=0.04)
    assert moving is not None and moving.moving and moving.speed == 0.02
    assert moving.heading == pytest.approx(3.14159, abs=1e-4)  # backing up: the other way
    assert body(r3, r3.moved + IDLE_AFTER_S + 0.01, cruise=0.04) is None


def _crossing(enabled: bool, seed: int = 3) -> list[RobotOutcome]:
    """r1 from the west heading east, r2 from the south heading north, both at 3 cm/s,
    meeting at the origin at the same time: r2 is on r1's right."""
    scen = Scenario.model_validate({
        "name": "crossing",
        "robots": [
            {"id": "r1", "x_m": -0.3, "y_m": 0.0, "heading_deg": 0.0,
             "cruise_speed_mps": 0.03, "waypoints": [{"x_m": 0.3, "y_m": 0.0}]},
            {"id": "r2", "x_m": 0.0, "y_m": -0.3, "heading_deg": 90.0,
             "cruise_speed_mps": 0.03, "waypoints": [{"x_m": 0.0, "y_m": 0.3}]},
        ],
        "sim": {"seed": seed, "duration_s": 60.0, "mag_noise_ut": 3.0},
        "set": {"right_of_way.enabled": enabled},
    })
    return run_scenario(scen, scenario_config(scen)).robots


def _duties(r: RobotOutcome) -> list[Any]:
    return [e["duty"] for e in r.right_of_way]


def test_at_a_crossing_the_robot_with_the_other_on_its_right_waits() -> None:
    """r1 gives way to r2 (and names it), r2 never gives way; neither touches, both reach."""
    r1, r2 = _crossing(True)
    assert "give_way:r2" in _duties(r1), r1.right_of_way
    assert not any(d and d.startswith("give_way") for d in _duties(r2)), r2.right_of_way
    for r in (r1, r2):
        assert r.contacts == 0 and r.reached_target, (r.robot, r.contacts, r.mission_state)


def test_multi_robot_toml_ends_without_contact() -> None:
    """The shipped three-robot crossing (2 contacts by magnetic stop-turn-go alone):
    with the rule, no contact and every robot at its goal."""
    path = shipped_scenario("multi_robot")
    scen = load_scenario(path)
    robots = run_scenario(scen, scenario_config(scen)).robots
    assert [r.contacts for r in robots] == [0, 0, 0]
    assert all(r.reached_target for r in robots), [r.mission_state for r in robots]
    assert any(r.right_of_way for r in robots)


def test_a_flag_near_a_known_neighbour_turns_away_from_where_it_is() -> None:
    """A shallow (35°) crossing (bench.swarm crossing case 4): the one that stood on got
    a magnetic flag from the other, which had stopped to give way ahead and to its
    right; the field read as coming from its left (α ≈ +88°), so the protocol turned it
    right, into the other (1 contact each). With the neighbour's pose, it turns away
    from where the neighbour is."""
    scen = Scenario.model_validate({
        "name": "shallow-crossing",
        "robots": [
            {"id": "r1", "x_m": -0.34, "y_m": 0.0, "heading_deg": 0.0,
             "cruise_speed_mps": 0.03, "waypoints": [{"x_m": 0.35, "y_m": 0.0}]},
            {"id": "r2", "x_m": -0.2479, "y_m": -0.1736, "heading_deg": 35.0072,
             "cruise_speed_mps": 0.03, "waypoints": [{"x_m": 0.2867, "y_m": 0.2008}]},
        ],
        "sim": {"seed": 921385094, "duration_s": 90.0, "mag_noise_ut": 3.0},
    })
    robots = run_scenario(scen, scenario_config(scen)).robots
    assert [r.contacts for r in robots] == [0, 0], [(r.robot, r.avoidance_events)
                                                   for r in robots]
    assert all(r.reached_target for r in robots)
