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
        self.message = message
        where = self.source if line is None else f"{self.source}:{line}"
        super().__init__(f"{where}: {message}")

    def __reduce__(self):  # picklable (a Ray worker's error reaches the driver whole)
        return type(self), (self.source, self.message, self.line)


class ConfigError(TorchnavError):
    """A configuration value is missing, of the wrong type, or out of range. Names the field."""

    def __init__(self, field: str, message: str, source: str | None = None):
        self.field = field
        self.source = source
        self.message = message
        where = f"{source}: " if source else ""
        super().__init__(f"{where}{field}: {message}")

    def __reduce__(self):  # picklable, as MapFormatError
        return type(self), (self.field, self.message, self.source)
