"""The client's errors: leaves of `virgort.errors.VirgortError`, each carrying the context
a script needs (the robot, the verb, the remote error code).

A refusal from the runtime is a `RemoteError` (a `CommandError`: `code`, `message`,
`field`), raised as the leaf that matches its code; a missing answer or an unfinished
wait is a `TimeoutError` as well, so ``except TimeoutError`` catches both.
"""

from __future__ import annotations

from virgort.errors import CommandError, VirgortError


class ClientError(VirgortError):
    """Root of the errors `virgort.client` raises."""


class ClientClosed(ClientError):
    """The connection was closed; its robot may not be used any more."""


class RemoteError(CommandError, ClientError):
    """The runtime answered with an error reply.

    Attributes
    ----------
    code : str
        The reply's machine-readable `error.code` (e.g. ``"estopped"``).
    message : str
        The reply's `error.message`.
    field : str or None
        The request field the error names, if any.
    robot : str
        The robot that answered.
    verb : str
        The command that was refused.
    """

    def __init__(self, code: str, message: str, *, field: str | None = None,
                 robot: str = "", verb: str = "") -> None:
        super().__init__(code, message, field=field)
        self.robot = robot
        self.verb = verb

    def __str__(self) -> str:
        return f"{self.robot} {self.verb}: {self.code}: {self.message}"


class BadRequest(RemoteError):
    """``bad_request``: the request was malformed or out of bounds (see `field`)."""


class UnknownVerb(RemoteError):
    """``unknown_verb``: the runtime has no such command."""


class Busy(RemoteError):
    """``busy``: rate-limited or too many commands in flight; retry later."""


class Estopped(RemoteError):
    """``estopped``: the emergency stop is latched; send `reset` first."""


class Held(RemoteError):
    """``held``: the robot may not start moving now (no plant link, stale inputs)."""


class InternalError(RemoteError):
    """``internal``: the runtime failed to carry out the command."""


REMOTE_ERRORS: dict[str, type[RemoteError]] = {
    "bad_request": BadRequest, "unknown_verb": UnknownVerb, "busy": Busy,
    "estopped": Estopped, "held": Held, "internal": InternalError,
}


def remote_error(code: str, message: str, *, field: str | None = None, robot: str = "",
                 verb: str = "") -> RemoteError:
    """The `RemoteError` leaf for `code` (a plain `RemoteError` for a code not known here).

    Parameters
    ----------
    code, message, field : str
        The reply's `error` object.
    robot, verb : str
        Who answered, and to what.

    Returns
    -------
    RemoteError
        The exception to raise.
    """
    cls = REMOTE_ERRORS.get(code, RemoteError)
    return cls(code, message, field=field, robot=robot, verb=verb)


class NoReply(ClientError, TimeoutError):
    """No reply came within the timeout: no runtime for the robot, or access control
    denied the query (Zenoh denies silently).

    Attributes
    ----------
    robot, verb : str
        Where the query went.
    timeout : float
        How long it waited, s.
    """

    def __init__(self, robot: str, verb: str, timeout: float) -> None:
        self.robot = robot
        self.verb = verb
        self.timeout = timeout
        super().__init__(f"{robot} {verb}: no reply after {timeout:.1f} s "
                         "(runtime not running, or access denied)")


class WaitTimeout(ClientError, TimeoutError):
    """`Robot.wait` gave up: the mission had not ended within the timeout.

    Attributes
    ----------
    robot : str
        The robot.
    mission : int
        The mission waited for.
    timeout : float
        How long it waited, s.
    """

    def __init__(self, robot: str, mission: int, timeout: float) -> None:
        self.robot = robot
        self.mission = mission
        self.timeout = timeout
        super().__init__(f"{robot}: mission {mission} still not ended after {timeout:g} s")


class RuntimeRestarted(ClientError):
    """The robot's runtime was replaced by a new process while a mission was waited for:
    the mission is lost (the new runtime numbers its missions afresh).

    Attributes
    ----------
    robot : str
        The robot.
    """

    def __init__(self, robot: str) -> None:
        self.robot = robot
        super().__init__(f"{robot}: the runtime restarted; its missions are gone")


class ProtocolError(ClientError):
    """A reply or a publication could not be understood (not the documented wire form)."""
