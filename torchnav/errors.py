"""Error types. Every error names the file and line, or the configuration field, that was wrong."""

from __future__ import annotations


class TorchnavError(ValueError):
    """Base class of every error torchnav raises for bad input. The CLI prints it without a traceback."""


class MapFormatError(TorchnavError):
    """A map or scenario file is malformed, or a domain is invalid.

    The message reads ``FILE:LINE: what was wrong (expected ...)``; ``line`` is 1-based or None.
    """

    def __init__(self, source: str, message: str, line: int | None = None):
        self.source = str(source)
        self.line = line
        where = self.source if line is None else f"{self.source}:{line}"
        super().__init__(f"{where}: {message}")


class ConfigError(TorchnavError):
    """A configuration value is missing, of the wrong type, or out of range. Names the field."""

    def __init__(self, field: str, message: str, source: str | None = None):
        self.field = field
        self.source = source
        where = f"{source}: " if source else ""
        super().__init__(f"{where}{field}: {message}")
