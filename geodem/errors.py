"""Errors raised by geodem: bad input (``ConfigError``) and runs that went wrong (``SimulationError``)."""

__all__ = ["ConfigError", "SimulationError"]


class ConfigError(ValueError):
    """A configuration value is out of its allowed range; the message names the field and the range."""


class SimulationError(RuntimeError):
    """A run was stopped by a guard (speed, overlap, list capacity); the message says what and where."""
