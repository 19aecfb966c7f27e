"""What the commands print on stderr, in one style: ``warning: ...``, ``error: ...`` and
``config: ...`` lines (the libraries' own log records and ``warnings.warn`` too, which Python's
default formats printed as ``WARNING name: ...`` and ``path:line: Category: ...``), or with
``--log-json`` one JSON object per line for cron and log collectors::

    {"level": "warning", "message": "...", "command": "estimate"}
    {"level": "error", "message": "...", "command": "estimate", "exit_code": 2}

Standard library and click only: every command imports it.
"""

from __future__ import annotations

import json
import logging
import sys
import warnings

import click


LEVELS = ("debug", "info", "warning", "error", "critical", "internal error")


class Style:
    json = False
    quiet = False
    command: str | None = None


def emit(level: str, message: str, **fields) -> None:
    """One line on stderr.  Warnings and notes are silenced by ``--quiet``; errors (and a batch's failed
    trips) never are."""
    if Style.quiet and level not in ("error", "internal error", "failed"):
        return
    if Style.json:
        if level not in LEVELS:  # "config: ...", "failed: ...": a kind of line, not a level
            message, level = f"{level}: {message}", ("error" if level == "failed" else "info")
        record = {"level": level, "message": str(message), "command": Style.command, **fields}
        click.echo(json.dumps(record, default=str), err=True)
    else:
        click.echo(f"{level}: {message}", err=True)


class _Handler(logging.Handler):
    """Library and vehest log records as ``emit`` lines (the logger's name only with --debug)."""

    def __init__(self, debug: bool):
        super().__init__()
        self.debug = debug

    def emit(self, record: logging.LogRecord) -> None:  # noqa: D102 - logging's interface
        level = record.levelname.lower()
        msg = record.getMessage()
        if self.debug and not Style.json:
            msg = f"{record.name}: {msg}"
        emit(level, msg, **({"logger": record.name} if Style.json else {}))


_PYTHON_SHOWWARNING = warnings.showwarning


def setup(debug: bool, quiet: bool, as_json: bool, command: str | None) -> None:
    Style.quiet, Style.json, Style.command = quiet, as_json, command
    root = logging.getLogger()
    for h in list(root.handlers):
        if isinstance(h, _Handler):
            root.removeHandler(h)
    root.addHandler(_Handler(debug))
    root.setLevel(logging.DEBUG if debug else (logging.ERROR if quiet else logging.WARNING))
    warnings.showwarning = _PYTHON_SHOWWARNING if debug else _show_warning  # --debug: the path and source line


def _show_warning(message, category, filename, lineno, file=None, line=None) -> None:
    """A library's ``warnings.warn`` (numpy's RuntimeWarning on hostile values, a deprecation)
    as an ``emit`` line, where Python printed ``path:line: Category: message`` and the source
    line."""
    where = f"{category.__name__}, {filename.rsplit('/', 1)[-1]}:{lineno}"
    emit("warning", f"{message} ({where})", **({"category": category.__name__} if Style.json else {}))


def is_tty() -> bool:
    """Progress bars and spinners only on a terminal, never in JSON mode."""
    return sys.stderr.isatty() and not Style.json
