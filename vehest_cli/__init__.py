"""vehest: vehicle logs to mass estimates and terrain maps."""

from . import _startup

__version__ = "0.2.0"

_startup.install()
