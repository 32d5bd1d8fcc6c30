"""Exceptions raised by :mod:`aedist_ros.bag`.

Every class derives from a built-in exception (``ValueError``, ``TypeError``,
``FileNotFoundError``, ``FileExistsError``) so callers can catch either the precise
class or the familiar built-in one.
"""


class MessageDefinitionNotFoundError(FileNotFoundError):
    """No ``.msg`` file for a message type (or one of its dependencies) was found."""


class MessageDefinitionSyntaxError(ValueError):
    """A ``.msg`` file (or a message definition given as text) could not be parsed."""


class BagExistsError(FileExistsError):
    """The bag directory already exists and is not empty; a writer refuses to overwrite it."""


class UnknownTopicError(ValueError):
    """A message was written to a topic that was never registered with ``add_topic``."""


class WriterClosedError(ValueError):
    """An operation was attempted on a :class:`~aedist_ros.bag.writer.BagWriter` that is closed."""


class BagReadError(ValueError):
    """A path is not a readable bag (not a directory with ``.mcap`` files, nor an ``.mcap``)."""
