"""Exceptions and warnings raised by spinevtk.

Every error the toolkit raises on purpose derives from :class:`SpinevtkError`, so a caller can catch
the toolkit's errors without catching programming errors. Each message names the file or parameter
that was wrong and why.
"""

from __future__ import annotations

__all__ = [
    "SpinevtkError",
    "DicomError",
    "ParameterError",
    "FormatError",
    "RenderError",
    "SpinevtkWarning",
]


class SpinevtkError(Exception):
    """Base class of every error raised by spinevtk."""


class DicomError(SpinevtkError):
    """A DICOM file or series cannot be read as asked.

    Parameters
    ----------
    message : str
        What is wrong.
    path : str or os.PathLike, optional
        The file or folder concerned; it is prefixed to the message.
    """

    def __init__(self, message: str, path=None):
        self.path = None if path is None else str(path)
        super().__init__(f"{self.path}: {message}" if self.path else message)


class FormatError(SpinevtkError):
    """An image file (NIfTI, NRRD, MetaImage, DICOM SEG) cannot be read or written as asked.

    Parameters
    ----------
    message : str
        What is wrong.
    path : str or os.PathLike, optional
        The file concerned; it is prefixed to the message.
    """

    def __init__(self, message: str, path=None):
        self.path = None if path is None else str(path)
        super().__init__(f"{self.path}: {message}" if self.path else message)


class ParameterError(SpinevtkError, ValueError):
    """A function argument is out of range or of the wrong kind."""


class RenderError(SpinevtkError):
    """VTK could not render a scene (for example a mode's shader failed to compile)."""


class SpinevtkWarning(UserWarning):
    """Something was repaired or guessed; the result is usable but the caller should know."""
