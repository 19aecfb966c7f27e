"""The few exception types vehest raises, each carrying its exit code.

Exit codes (documented in the README):

* 0 success
* 1 a trip failed (batch: some trips failed)
* 2 usage or configuration error (bad option, bad config, channel the log lacks)
* 3 unreadable or corrupt input with nothing usable
* 4 ``vehest batch``: another batch run holds the output folder (``batch/lock.py``)
"""

from __future__ import annotations

EXIT_OK = 0
EXIT_TRIP_FAILED = 1
EXIT_USAGE = 2
EXIT_BAD_INPUT = 3


class VehestError(Exception):
    """Root of every error vehest reports to a user.

    The message is what the CLI prints: one or two lines saying what went wrong,
    where, and how to fix it.
    """

    exit_code = EXIT_TRIP_FAILED


class ConfigError(VehestError):
    """The YAML config (or a command-line option standing in for it) is invalid."""

    exit_code = EXIT_USAGE


class MissingChannelError(ConfigError):
    """A channel mapping names a signal or topic field the log does not have."""


class LogFormatError(VehestError):
    """A log cannot be read at all: unknown format, empty, or damaged before any data."""

    exit_code = EXIT_BAD_INPUT


class TimestampError(VehestError):
    """Timestamps that cannot be aligned (non-monotonic beyond repair, duplicated)."""

    exit_code = EXIT_BAD_INPUT
