"""The one error class of the bag package."""

from __future__ import annotations

__all__ = ['BagError']


class BagError(Exception):
    """A bag cannot be written, read or recovered; the message says which file and why.

    Raised for an unwritable directory, a full disk, a truncated or corrupt ``.mcap``, a
    malformed ``metadata.yaml`` or an unknown message type. Command-line verbs turn it into
    one line on stderr and a non-zero exit code, never a traceback.
    """
