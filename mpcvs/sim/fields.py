"""Reading TOML tables field by field: names, types and ranges, errors naming the dotted field."""

from __future__ import annotations

import math
from typing import Any, Sequence

import numpy as np

from ..errors import ScenarioError
from ..validation import numeric_array

__all__ = ["Table"]


class Table:
    """Reads one TOML table, checking names, types and ranges; reports the dotted field name.

    Parameters
    ----------
    data : dict
        The table, as ``tomllib`` read it.
    path : str
        Its dotted name (``""`` for the root).
    source : str or None
        The file, for the messages.

    Raises
    ------
    ScenarioError
        When ``data`` is not a table.
    """

    def __init__(self, data: Any, path: str, source: str | None):
        if not isinstance(data, dict):
            raise ScenarioError(path or "<root>", data, "must be a table", source)
        self.data, self.path, self.source = data, path, source
        self.used: set[str] = set()

    def _name(self, key: str) -> str:
        return f"{self.path}.{key}" if self.path else key

    def fail(self, key: str, reason: str) -> None:
        """Raise the error of a malformed field.

        Parameters
        ----------
        key : str
            The field's name in this table.
        reason : str
            What the value must be.

        Raises
        ------
        ScenarioError
            Naming the dotted field, its value and ``reason``.
        """
        raise ScenarioError(self._name(key), self.data.get(key), reason, self.source)

    def has(self, key: str) -> bool:
        """Whether the table gives ``key`` (without marking it read).

        Parameters
        ----------
        key : str
            The field's name in this table.

        Returns
        -------
        bool
            True when it is present.
        """
        return key in self.data

    def raw(self, key: str, default: Any = ...) -> Any:
        """The field's value as it is, marked read.

        Parameters
        ----------
        key : str
            The field's name in this table.
        default : object, optional
            The value when the field is missing; none (``...``): the field is required.

        Returns
        -------
        object
            The value, or ``default`` when it is missing.

        Raises
        ------
        ScenarioError
            When it is missing and required.
        """
        self.used.add(key)
        if key not in self.data:
            if default is ...:
                raise ScenarioError(self._name(key), None, "missing required field", self.source)
            return default
        return self.data[key]

    def absent(self, key: str, default: Any) -> bool:
        """Mark ``key`` as read and say whether it is missing.

        Parameters
        ----------
        key : str
            The field's name in this table.
        default : object
            Its default; ``...``: the field is required.

        Returns
        -------
        bool
            True when it is missing and has a default.

        Raises
        ------
        ScenarioError
            When it is missing and required.
        """
        self.raw(key, default)
        return key not in self.data

    def number(self, key: str, default: Any = ..., *, minimum: float | None = None,
               positive: bool = False, allow_inf: bool = False) -> Any:
        """A number field, as a float.

        Parameters
        ----------
        key : str
            The field's name in this table.
        default : object, optional
            The value when the field is missing; none (``...``): the field is required.
        minimum : float, optional
            The smallest value allowed.
        positive : bool, optional
            Require a value > 0.
        allow_inf : bool, optional
            Allow ``inf`` (never NaN).

        Returns
        -------
        float or object
            The value, or ``default`` when it is missing.

        Raises
        ------
        ScenarioError
            Naming the dotted field when it is missing and required, or malformed.
        """
        if self.absent(key, default):
            return default
        value = self.data[key]
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            self.fail(key, "must be a number")
        if math.isnan(value) or (math.isinf(value) and not allow_inf):
            self.fail(key, "must be a finite number")
        if positive and value <= 0:
            self.fail(key, "must be > 0")
        if minimum is not None and value < minimum:
            self.fail(key, f"must be >= {minimum}")
        return float(value)

    def integer(self, key: str, default: Any = ..., *, positive: bool = False, minimum: int | None = None) -> Any:
        """An integer field (not a boolean).

        Parameters
        ----------
        key : str
            The field's name in this table.
        default : object, optional
            The value when the field is missing; none (``...``): the field is required.
        positive : bool, optional
            Require a value > 0.
        minimum : int, optional
            The smallest value allowed.

        Returns
        -------
        int or object
            The value, or ``default`` when it is missing.

        Raises
        ------
        ScenarioError
            Naming the dotted field when it is missing and required, or malformed.
        """
        if self.absent(key, default):
            return default
        value = self.data[key]
        if isinstance(value, bool) or not isinstance(value, int):
            self.fail(key, "must be an integer")
        if positive and value <= 0:
            self.fail(key, "must be > 0")
        if minimum is not None and value < minimum:
            self.fail(key, f"must be >= {minimum}")
        return int(value)

    def string(self, key: str, default: Any = ..., choices: Sequence[str] | None = None) -> Any:
        """A string field.

        Parameters
        ----------
        key : str
            The field's name in this table.
        default : object, optional
            The value when the field is missing; none (``...``): the field is required.
        choices : sequence of str, optional
            The values allowed.

        Returns
        -------
        str or object
            The value, or ``default`` when it is missing.

        Raises
        ------
        ScenarioError
            Naming the dotted field when it is missing and required, or malformed.
        """
        if self.absent(key, default):
            return default
        value = self.data[key]
        if not isinstance(value, str):
            self.fail(key, "must be a string")
        if choices is not None and value not in choices:
            self.fail(key, f"must be one of {tuple(choices)}")
        return value

    def boolean(self, key: str, default: Any = ...) -> Any:
        """A ``true``/``false`` field.

        Parameters
        ----------
        key : str
            The field's name in this table.
        default : object, optional
            The value when the field is missing; none (``...``): the field is required.

        Returns
        -------
        bool or object
            The value, or ``default`` when it is missing.

        Raises
        ------
        ScenarioError
            Naming the dotted field when it is missing and required, or malformed.
        """
        if self.absent(key, default):
            return default
        value = self.data[key]
        if not isinstance(value, bool):
            self.fail(key, "must be true or false")
        return value

    def array(self, key: str, default: Any = ..., *, shape: tuple[int | None, ...],
              allow_inf: bool = False) -> Any:
        """An array-of-numbers field of a given shape.

        Parameters
        ----------
        key : str
            The field's name in this table.
        default : object, optional
            The value when the field is missing; none (``...``): the field is required.
        shape : tuple of int or None
            The shape required; None: any size along that axis.
        allow_inf : bool, optional
            Allow ``inf`` (never NaN).

        Returns
        -------
        numpy.ndarray or object
            The float array, or ``default`` when it is missing.

        Raises
        ------
        ScenarioError
            Naming the dotted field when it is missing and required, or malformed.
        """
        if self.absent(key, default):
            return default
        value = self.data[key]
        try:
            arr = numeric_array(value)
        except TypeError:
            self.fail(key, f"must be an array of numbers of shape {_shape_text(shape)}")
        if arr.ndim != len(shape) or any(s is not None and s != a for s, a in zip(shape, arr.shape)):
            self.fail(key, f"must have shape {_shape_text(shape)}, got {arr.shape}")
        if np.isnan(arr).any() or (not allow_inf and not np.isfinite(arr).all()):
            self.fail(key, "must contain finite numbers")
        return arr

    def bound(self, key: str) -> Any:
        """A positive bound: one number or three (``inf`` allowed, the default).

        Parameters
        ----------
        key : str
            The field's name in this table.

        Returns
        -------
        float or tuple of float
            The bound, ``inf`` when it is missing.

        Raises
        ------
        ScenarioError
            Naming the dotted field when it is missing and required, or malformed.
        """
        if isinstance(self.data.get(key), list):
            arr = self.array(key, shape=(3,), allow_inf=True)
            if (arr <= 0).any():
                self.fail(key, "bounds must be > 0")
            return tuple(float(v) for v in arr)
        return self.number(key, math.inf, positive=True, allow_inf=True)

    def table(self, key: str, required: bool = False) -> "Table":
        """A sub-table, read by a :class:`Table` of its own.

        Parameters
        ----------
        key : str
            The field's name in this table.
        required : bool, optional
            Require it; else a missing table reads as empty.

        Returns
        -------
        Table
            The sub-table, its dotted name ``path.key``.

        Raises
        ------
        ScenarioError
            Naming the dotted field when it is missing and required, or malformed.
        """
        if key not in self.data and not required:
            self.used.add(key)
            return Table({}, self._name(key), self.source)
        return Table(self.raw(key), self._name(key), self.source)

    def done(self) -> None:
        """Check that every field of the table was read.

        Raises
        ------
        ScenarioError
            Naming the first unknown field and the known ones.
        """
        unknown = sorted(set(self.data) - self.used)
        if unknown:
            key = unknown[0]
            known = ", ".join(sorted(self.used)) or "none"
            self.fail(key, f"unknown field (known here: {known})")


def _shape_text(shape: tuple[int | None, ...]) -> str:
    return "(" + ", ".join("N" if s is None else str(s) for s in shape) + ")"
