"""One exception tree for the whole project.

Every error virgort raises on purpose derives from `VirgortError`; leaves carry the
context a user needs (file, field, key, frame). Foreign errors are translated at the
edge with ``raise ... from exc``.
"""

from __future__ import annotations


class VirgortError(Exception):
    """Root of every error virgort raises on purpose."""


class ConfigError(VirgortError):
    """A config or scenario file (or a --set override) is invalid.

    `source` names the file or override, `field` the dotted key that was wrong.
    """

    def __init__(self, message: str, *, source: str | None = None,
                 field: str | None = None) -> None:
        self.source = source
        self.field = field
        prefix = ""
        if source:
            prefix += f"{source}: "
        if field:
            prefix += f"{field}: "
        super().__init__(prefix + message)


class ScenarioError(ConfigError):
    """A scenario file is invalid."""


class ChannelError(VirgortError):
    """Base of channel errors."""


class ChannelClosed(ChannelError):
    """This end of the channel was closed; it may not be used any more."""


class PeerGone(ChannelError):
    """The other end of the channel was closed; nothing more will arrive."""


class SafetyStop(VirgortError):
    """The runtime stopped the robot on purpose; `reason` says why."""

    def __init__(self, reason: str) -> None:
        self.reason = reason
        super().__init__(reason)


class TumbleError(VirgortError):
    """The simulated ball tumbled (abrupt deceleration above the stability speed)."""


class TransportError(VirgortError):
    """A Zenoh or serial transport failed."""


class FrameError(TransportError):
    """A serial frame could not be decoded (framing, CRC, version, length, type)."""

    def __init__(self, message: str, *, kind: str) -> None:
        self.kind = kind  # "framing" | "crc" | "version" | "length" | "type"
        super().__init__(message)


class CommandError(VirgortError):
    """A remote command was rejected; `code` is machine-readable, e.g. 'bad_request'."""

    def __init__(self, code: str, message: str, *, field: str | None = None) -> None:
        self.code = code
        self.field = field
        super().__init__(f"{code}: {message}")
