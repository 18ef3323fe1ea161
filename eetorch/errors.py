"""The exceptions that mean "the input is wrong", not "eetorch is broken".

``python -m eetorch.run`` prints an :class:`InputError` as one line (the file or setting
and what is wrong) and exits non-zero; any other exception is a bug and keeps its
traceback. Every reader and check of user input raises a subclass of :class:`InputError`.
"""

from __future__ import annotations

__all__ = ["ConfigError", "InputError", "StoppedEarlyError"]


class InputError(ValueError):
    """Bad user input: the message names the file or setting and what is wrong with it."""


class ConfigError(InputError):
    """A setting of the run's configuration is invalid (e.g. ``particles=0``)."""


class StoppedEarlyError(Exception):
    """Tracking stopped before the last frame (e.g. at a frame that cannot be read); the
    frames tracked before it are written. ``python -m eetorch.run`` prints it as one line."""
