"""The one error hierarchy of amprl.

Every error a user can cause (a bad file, a bad flag, a bad config) is an ``AmprlError`` whose
message names the thing at fault (file, frame, field, value) and, where there is one, the fix.
"""


class AmprlError(Exception):
    """Base class: a problem the user can act on. The CLI prints the message, not a traceback."""


class MotionFormatError(AmprlError):
    """A motion file that cannot be read: wrong format, bad values, unknown bodies."""

    def __init__(self, path, problem: str, *, frame: int | None = None, field: str | None = None):
        where = str(path)
        if frame is not None:
            where += f", frame {frame}"
        if field is not None:
            where += f", field '{field}'"
        super().__init__(f"{where}: {problem}")
        self.path, self.frame, self.field, self.problem = path, frame, field, problem


class UnsafePickleError(MotionFormatError):
    """A pickled file tried to load something other than plain arrays and dicts."""


class CharacterError(AmprlError):
    """A character model that does not have the structure amprl relies on."""


class DownloadError(AmprlError):
    """A download that failed or did not match its pinned checksum."""


class ConfigError(AmprlError):
    """A bad configuration value or command-line option."""
