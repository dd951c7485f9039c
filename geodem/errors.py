"""Errors raised by geodem: bad input (``ConfigError``) and runs that went wrong (``SimulationError``)."""

__all__ = ["ConfigError", "SimulationError"]


class ConfigError(ValueError):
    """A configuration value is out of its allowed range; the message names the field and the range."""


class SimulationError(RuntimeError):
    """A run was stopped by a guard (speed, overlap, list capacity); the message says what and where;
    ``env`` is the env that tripped it (None when not one env's: a lost barrier)."""

    def __init__(self, msg: str, env: int | None = None):
        super().__init__(msg)
        self.env = env
