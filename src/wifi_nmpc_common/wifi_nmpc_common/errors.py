"""The exception hierarchy of wifi-nmpc.

Every error the project raises on purpose derives from :class:`WifiNmpcError`,
so a caller (a node, a CLI) can catch the project's errors in one place and let
programming errors surface as tracebacks.
"""

from __future__ import annotations

EXIT_BAD_INPUT = 2
"""Exit status of every command and node refusing bad input (one line on stderr, no traceback)."""


class WifiNmpcError(Exception):
    """Base of every error raised on purpose by wifi-nmpc."""


class ConfigError(WifiNmpcError, ValueError):
    """A configuration value is missing, of the wrong type or out of its range.

    The message names the field (dotted path where it is nested, for example
    ``link.twt.wake_interval``) and the allowed range.
    """

    def __init__(self, field: str, message: str) -> None:
        self.field = field
        super().__init__(f"{field}: {message}")


class SolverError(WifiNmpcError):
    """An optimisation problem could not be built or solved."""


class BagError(WifiNmpcError):
    """A bag could not be written, read or recovered."""
