"""The package's error types: every user error derives from ScaraQPError (the CLI exits 2)."""

from __future__ import annotations


class ScaraQPError(Exception):
    """Base of every error caused by user input (a file, a field, an option)."""


class ConfigError(ScaraQPError):
    """A scenario or sweep file is malformed: names the file, the field and what is allowed."""

    def __init__(self, source: str, field: str, message: str) -> None:
        self.source, self.field, self.message = source, field, message
        where = f"{source}: {field}" if field else source
        super().__init__(f"{where}: {message}")


class BackendError(ScaraQPError):
    """An unknown backend, an unknown option, or a solver package that is not installed."""
