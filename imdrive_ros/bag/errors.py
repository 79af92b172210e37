"""The one exception of the bag package."""


class BagError(RuntimeError):
    """A bag cannot be read or written as asked: the message names the file and the problem."""
