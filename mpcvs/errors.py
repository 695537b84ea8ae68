"""Exceptions raised by mpcvs.

Every error that mpcvs raises on purpose derives from :class:`MpcvsError`, so a caller can catch
the whole family with one ``except``. The subclasses also derive from the matching built-in
(``ValueError`` for bad input, ``RuntimeError`` for failures at run time) so that generic code
keeps working.
"""

from __future__ import annotations

__all__ = [
    "MpcvsError",
    "ConfigurationError",
    "ScenarioError",
    "GeometryError",
    "CompilationError",
]


class MpcvsError(Exception):
    """Base class of every exception raised by mpcvs."""


class ConfigurationError(MpcvsError, ValueError):
    """A controller, camera or simulation setting is out of range (the message names it)."""


class ScenarioError(MpcvsError, ValueError):
    """A scenario file or table has a missing, mistyped or out-of-range field.

    Parameters
    ----------
    field : str
        Dotted path of the offending field.
    value : object
        The value found there.
    reason : str
        What is wrong with it.
    source : str, optional
        The file or table it came from.

    Attributes
    ----------
    field : str
        Dotted path of the offending field, e.g. ``"camera.fx"``.
    value : object
        The value found there (``None`` when the field is missing).
    """

    def __init__(self, field: str, value: object, reason: str, source: str | None = None):
        self.field = field
        self.value = value
        self.reason = reason
        self.source = source
        where = f"{source}: " if source else ""
        super().__init__(f"{where}field '{field}' = {value!r}: {reason}")


class GeometryError(MpcvsError, ValueError):
    """A geometric configuration is degenerate (point behind the camera, non-rigid pose ...)."""


class CompilationError(MpcvsError, RuntimeError):
    """Generated C code could not be compiled or loaded."""

