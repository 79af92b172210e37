"""The one exception of the bag package."""

from ..core.errors import ImdriveError


class BagError(ImdriveError, RuntimeError):
    """A bag cannot be read or written as asked: the message names the file and the problem."""
