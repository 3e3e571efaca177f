"""Exceptions raised when a log cannot be read as asked.

Every message is one line and names the file.
"""


def _one_line(text: object) -> str:
    return " ".join(str(text).split())


class LogError(Exception):
    """Base class: a shearbox log that cannot be read as asked."""

    def __init__(self, path: object, reason: str):
        self.path = str(path)
        self.reason = _one_line(reason)
        super().__init__(f"{self.path}: {self.reason}")


class MissingLog(LogError, FileNotFoundError):
    """The file does not exist or cannot be opened."""


class NotAShearboxLog(LogError):
    """Not an MCAP file, or an MCAP file that shearbox did not write (no "shearbox" metadata
    record, or no /state channel)."""


class TruncatedLog(LogError):
    """The file is cut short (a copy that stopped early, or a killed writer's ``.partial``
    file): it has no MCAP footer, or its data ends in the middle of a record. Open it with
    ``complete_chunks_only=True`` to read what its complete chunks hold."""


class CorruptLog(LogError):
    """The file is complete but a record or message does not decode: a chunk fails its CRC or
    does not decompress, or a message does not match its layout."""


class UnsupportedLayout(LogError):
    """A message has a layout version this package does not read."""


class MissingChannel(LogError):
    """The log has no such channel (e.g. /collisions in a run logged without --collisions)."""
