"""The one exception of the bag package."""

from ..core.errors import ImdriveError


class BagError(ImdriveError, RuntimeError):
    """A bag cannot be read or written as asked: the message names the file and the problem."""


def os_error_text(exc: OSError) -> str:
    """One line for an OSError: its text ("No space left on device") and the file when the
    error names one (a full disk's write does not: no "(None)")."""
    text = exc.strerror or " ".join(str(exc).split()) or type(exc).__name__
    return f"{text} ({exc.filename})" if exc.filename else text
