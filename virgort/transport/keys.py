"""The Zenoh key layout: the one place that spells `virgo/<robot>/...`.

Every publisher, subscriber, queryable and liveliness token in virgort takes its key
from here, so the sim, the serial bridge, the runtime and the operator client agree.
"""

from __future__ import annotations

import re

ROOT = "virgo"

# Robot ids are path segments: no '/', no Zenoh wildcards ('*', '$', '?', '#').
ROBOT_ID_RE = re.compile(r"^[A-Za-z0-9_-]{1,32}$")
VERB_RE = re.compile(r"^[a-z][a-z0-9_-]{0,31}$")
# A robot-id glob for fleet commands: id characters and '*' (any run of them).
ROBOT_GLOB_RE = re.compile(r"^[A-Za-z0-9_*-]{1,32}$")

# Relative keys under virgo/<robot>/ (docs/zenoh.md lists each payload).
SENSOR_MAG = "sensor/mag"
STATE_POSE = "state/pose"
PLANT_STATUS = "plant/status"
DRIVE_WHEELS = "drive/wheels"
RUNTIME_STATUS = "runtime/status"
RUNTIME_EVENTS = "runtime/events"
CMD_PREFIX = "cmd"
# Liveliness: each session declares its own token under these, `<prefix>/<zenoh id>`, so
# that two runtimes (or two plants) for one robot can be told apart and counted; watchers
# subscribe to `<prefix>/**` (which also matches a bare `<prefix>` of older versions).
ALIVE_RUNTIME = "alive/runtime"
ALIVE_PLANT = "alive/plant"

VERBS = ("goto", "waypoints", "stop", "resume", "estop", "reset", "status", "config")


def robot_chunk(glob: str) -> str:
    """A robot-id glob (`r*`, `*`, `lab-*-a`) as one Zenoh key chunk (`r$*`, `*`,
    `lab-$*-a`); ValueError if it is not one."""
    if not isinstance(glob, str) or not ROBOT_GLOB_RE.match(glob) or "**" in glob:
        raise ValueError(f"invalid robot pattern {glob!r}: use [A-Za-z0-9_-] and '*'")
    return "*" if glob == "*" else glob.replace("*", "$*")


def check_robot_id(robot_id: str) -> str:
    """Return `robot_id` if it is a valid single key segment, else raise ValueError."""
    if not isinstance(robot_id, str) or not ROBOT_ID_RE.match(robot_id):
        raise ValueError(f"invalid robot id {robot_id!r}: use 1-32 of [A-Za-z0-9_-]")
    return robot_id


class RobotKeys:
    """All the keys of one robot (immutable, compared by robot id). A plain class, not a
    dataclass: `dataclasses` imports `inspect`, a sixth of `virgort cmd`'s start-up."""

    __slots__ = ("robot_id",)
    robot_id: str

    def __init__(self, robot_id: str) -> None:
        object.__setattr__(self, "robot_id", check_robot_id(robot_id))

    def __setattr__(self, name: str, value: object) -> None:
        raise AttributeError(f"RobotKeys is immutable: cannot assign to {name!r}")

    def __eq__(self, other: object) -> bool:
        return type(other) is RobotKeys and other.robot_id == self.robot_id

    def __hash__(self) -> int:
        return hash((RobotKeys, self.robot_id))

    def __repr__(self) -> str:
        return f"RobotKeys(robot_id={self.robot_id!r})"

    @property
    def base(self) -> str:
        return f"{ROOT}/{self.robot_id}"

    def _k(self, rel: str) -> str:
        return f"{self.base}/{rel}"

    @property
    def mag(self) -> str:
        return self._k(SENSOR_MAG)

    @property
    def pose(self) -> str:
        return self._k(STATE_POSE)

    @property
    def plant_status(self) -> str:
        return self._k(PLANT_STATUS)

    @property
    def wheels(self) -> str:
        return self._k(DRIVE_WHEELS)

    @property
    def runtime_status(self) -> str:
        return self._k(RUNTIME_STATUS)

    @property
    def events(self) -> str:
        return self._k(RUNTIME_EVENTS)

    @property
    def alive_runtime(self) -> str:
        """Every runtime token of this robot (subscribe or query with this)."""
        return self._k(f"{ALIVE_RUNTIME}/**")

    @property
    def alive_plant(self) -> str:
        """Every plant token of this robot (subscribe or query with this)."""
        return self._k(f"{ALIVE_PLANT}/**")

    def runtime_token(self, owner: str) -> str:
        """The runtime token one session (`owner`: its Zenoh id) declares."""
        return self._k(f"{ALIVE_RUNTIME}/{_segment(owner)}")

    def plant_token(self, owner: str) -> str:
        """The plant token one session (`owner`: its Zenoh id) declares."""
        return self._k(f"{ALIVE_PLANT}/{_segment(owner)}")

    def cmd(self, verb: str) -> str:
        """Key of one command verb (any well-formed verb: unknown ones get a typed reply)."""
        if not VERB_RE.match(verb):
            raise ValueError(f"invalid command verb {verb!r}")
        return self._k(f"{CMD_PREFIX}/{verb}")

    @property
    def cmd_all(self) -> str:
        """Wildcard the command server declares its queryable on."""
        return self._k(f"{CMD_PREFIX}/*")

    @property
    def all(self) -> str:
        return self._k("**")


def _segment(owner: str) -> str:
    if not ROBOT_ID_RE.match(owner):
        raise ValueError(f"invalid token owner {owner!r}")
    return owner


def token_owner(key: str) -> str:
    """The owner segment of a liveliness token key (the bare prefix: "")."""
    parts = str(key).split("/")
    return parts[4] if len(parts) > 4 else ""


def verb_of(key: str) -> str | None:
    """The verb of a `virgo/<robot>/cmd/<verb>` key, or None if it is not a command key."""
    parts = str(key).split("/")
    if len(parts) == 4 and parts[0] == ROOT and parts[2] == CMD_PREFIX:
        return parts[3]
    return None


def robot_of(key: str) -> str | None:
    """The robot id of any `virgo/<robot>/...` key, or None."""
    parts = str(key).split("/")
    if len(parts) >= 3 and parts[0] == ROOT and ROBOT_ID_RE.match(parts[1]):
        return parts[1]
    return None
