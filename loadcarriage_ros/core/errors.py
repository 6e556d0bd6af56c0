"""Error types shared by every layer.

User errors (bad files, bad parameters, bad data) raise one of these with a message that names
the source (file, key or frame) and what was expected; the CLI prints the message on one line
and exits non-zero without a traceback.
"""


class LoadCarriageError(Exception):
    """Base class of every user-facing error of the package."""


class ConfigError(LoadCarriageError, ValueError):
    """A parameter or YAML entry is missing, of the wrong type or physically impossible."""


class DataError(LoadCarriageError, ValueError):
    """Input data (markers, frames, force plates) is malformed, incomplete or implausible."""
