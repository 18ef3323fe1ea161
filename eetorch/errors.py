"""The exceptions that mean "the input is wrong", not "eetorch is broken".

``python -m eetorch.run`` prints an :class:`InputError` as one line (the file or setting
and what is wrong) and exits non-zero; any other exception is a bug and keeps its
traceback. Every reader and check of user input raises a subclass of :class:`InputError`.
"""

from __future__ import annotations

import errno
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

__all__ = [
    "DISK_FULL",
    "ConfigError",
    "InputError",
    "StoppedEarlyError",
    "WriteError",
    "disk_full",
    "is_number",
    "read_text",
    "writing",
]


class InputError(ValueError):
    """Bad user input: the message names the file or setting and what is wrong with it."""


class ConfigError(InputError):
    """A setting of the run's configuration is invalid (e.g. ``particles=0``)."""


class StoppedEarlyError(Exception):
    """Tracking stopped before the last frame (e.g. at a frame that cannot be read); the
    frames tracked before it are written. ``python -m eetorch.run`` prints it as one line."""


class WriteError(OSError):
    """A result could not be written (a full disk, a file-size limit, an I/O error): the
    command lines print it as one line and exit 2 (:mod:`eetorch.cli`), as for bad input.

    ``str()`` is one line naming the file: ``"<path>: could not be written (<reason>)"``;
    ``errno``, ``strerror`` and ``filename`` are those of the failure.
    """

    def __init__(self, path: str | Path, err: BaseException) -> None:
        reason = getattr(err, "strerror", None) or str(err) or type(err).__name__
        super().__init__(getattr(err, "errno", None), " ".join(str(reason).split()), str(path))

    def __str__(self) -> str:
        return f"{self.filename}: could not be written ({self.strerror})"


DISK_FULL = frozenset({errno.ENOSPC, errno.EDQUOT, errno.EFBIG})
"""The errnos of a file system that takes no more: full, over quota, over a file-size limit."""


def read_text(path: Path, error: type[InputError] = InputError) -> str:
    """The UTF-8 text of the input file ``path``.

    Raises:
        InputError: ``error``, in one line naming the file, where it cannot be read or is not
            UTF-8.
    """
    try:
        return path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as e:
        raise error(f"{path}: cannot read ({getattr(e, 'strerror', None) or e})") from None


def is_number(token: str) -> bool:
    """Whether a token of an input file's text reads as a number (``float`` takes it)."""
    try:
        float(token)
    except ValueError:
        return False
    return True


def disk_full(err: BaseException) -> bool:
    """Whether ``err`` is a write refused by a full file system (:data:`DISK_FULL`)."""
    return isinstance(err, OSError) and err.errno in DISK_FULL


@contextmanager
def writing(path: str | Path) -> Iterator[None]:
    """Within the block, a write refused by a full file system (:func:`disk_full`) is a
    :class:`WriteError` naming ``path``."""
    try:
        yield
    except OSError as err:
        if disk_full(err) and not isinstance(err, WriteError):
            raise WriteError(path, err) from err
        raise
