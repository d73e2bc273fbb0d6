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

    `message` says what is wrong, `source` names the file or override, `field` the
    dotted key; `str()` is `source: field: message` (the parts that are given).
    """

    def __init__(self, message: str, *, source: str | None = None,
                 field: str | None = None) -> None:
        self.message = message
        self.source = source
        self.field = field
        super().__init__(message)

    def __str__(self) -> str:
        return "".join(f"{p}: " for p in (self.source, self.field) if p) + self.message


class ScenarioError(ConfigError):
    """A scenario file is invalid."""


class ChannelError(VirgortError):
    """Base of channel errors."""


class ChannelClosed(ChannelError):
    """This end of the channel was closed; it may not be used any more."""


class PeerGone(ChannelError):
    """The other end of the channel was closed; nothing more will arrive."""


class TransportError(VirgortError):
    """A Zenoh or serial transport failed."""


class FrameError(TransportError):
    """A serial frame could not be decoded, or a value cannot be encoded into one."""

    def __init__(self, message: str, *, kind: str) -> None:
        # "framing" | "crc" | "version" | "length" | "type" (decoding), "range" (encoding
        # a value that is not finite)
        self.kind = kind
        super().__init__(message)


class CommandError(VirgortError):
    """A remote command was rejected; `code` is machine-readable, e.g. 'bad_request'.

    `message` and `field` are the reply's `error.message` and `error.field`; `str()` is
    `code: message`.
    """

    def __init__(self, code: str, message: str, *, field: str | None = None) -> None:
        self.code = code
        self.message = message
        self.field = field
        super().__init__(code, message)

    def __str__(self) -> str:
        return f"{self.code}: {self.message}"


class UsageError(VirgortError):
    """The command line asks for something that cannot be done (a flag, a verb, a robot
    id given twice); `field` names the flag or argument. `str()` is the message alone:
    the CLI prints `virgort PROG: error: MESSAGE` and exits 2."""

    def __init__(self, message: str, *, field: str | None = None) -> None:
        self.message = message
        self.field = field
        super().__init__(message)
