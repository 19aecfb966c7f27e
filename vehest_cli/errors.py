"""The few exception types vehest raises, each carrying its exit code.

Exit codes (documented in the README):

* 0 success
* 1 a trip failed (batch: some trips failed)
* 2 usage or configuration error (bad option, bad config, channel the log lacks)
* 3 unreadable or corrupt input with nothing usable
* 4 ``vehest batch``: another batch run holds the output folder (``batch/lock.py``)
* 5 an output cannot be written: disk full, read-only file system, permission denied, or a
  link inside the output folder (what was written before is kept whole)
"""

from __future__ import annotations

EXIT_OK = 0
EXIT_TRIP_FAILED = 1
EXIT_USAGE = 2
EXIT_BAD_INPUT = 3
EXIT_OUTPUT = 5

# the errno values that mean "this output cannot be written here"
WRITE_ERRNOS = frozenset({28, 30, 122, 27, 13, 1})  # ENOSPC, EROFS, EDQUOT, EFBIG, EACCES, EPERM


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


class OutputError(VehestError):
    """An output file or folder cannot be written (disk full, read-only, no permission, or a
    link where vehest writes)."""

    exit_code = EXIT_OUTPUT


def output_error(path, exc: OSError) -> OutputError:
    """The one message for a failed write: what, where, and how to fix it."""
    why = exc.strerror or str(exc)
    hint = {28: "free some space", 122: "free some space (quota)", 30: "choose a writable -o folder",
            13: "check the folder's permissions", 1: "check the folder's permissions"}.get(exc.errno, "")
    return OutputError(f"cannot write {path}: {why}" + (f"; {hint}" if hint else "")
                       + " (files written before were kept whole)")
