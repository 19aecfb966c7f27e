"""vehest: vehicle logs to mass estimates and terrain maps."""

__version__ = "0.2.0"
