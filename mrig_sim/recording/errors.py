"""Errors raised by :mod:`mrig_sim.recording`.

Every error derives from :class:`RecordingError`, so callers that only want to know "the bag
could not be written/recovered" catch that one class.
"""

from __future__ import annotations


class RecordingError(Exception):
    """Base class of every error raised by the recording package."""


class InvalidArgumentError(RecordingError, ValueError):
    """An argument has the wrong value or type (also a :class:`ValueError`)."""


class BagExistsError(RecordingError, FileExistsError):
    """The bag directory exists already; bags are never overwritten."""


class UnknownMessageTypeError(RecordingError):
    """No ``.msg`` definition was found for a message type name."""


class UnknownTopicError(RecordingError):
    """A message was written to a topic that was not registered with ``add_topic``."""


class TopicConflictError(RecordingError):
    """A topic was registered twice with a different type or QoS."""


class MessageTypeMismatchError(RecordingError):
    """A message object does not have the type its topic was registered with."""


class BagClosedError(RecordingError):
    """The writer was used after :meth:`BagWriter.close`."""


class RecoveryError(RecordingError):
    """A bag directory cannot be recovered (not a crashed bag, no readable MCAP, ...)."""


class BagCompleteError(RecoveryError):
    """Recovery was asked for a complete bag (it has a ``metadata.yaml``): nothing to do."""


class DiskFullError(RecordingError):
    """A chunk did not fit on the disk; the bag was closed with everything before it."""
