"""Typed checks of settings at the API boundaries (constructors, controller specs, the CLI).

Each check returns the value (numbers as given, integers as ``int``) or raises
:class:`~mpcvs.errors.ConfigurationError` with the message ``"<field> = <value!r>: <reason>"``.
The checks are strict, because a controller spec or a scenario file gives strings and a typo must
not become a setting: a bool is neither a number nor an integer (``True`` would otherwise be
read as 1), a string is not a bool, and NaN is never a number of anything.
"""

from __future__ import annotations

import math
import numbers
from typing import Any, Collection

import numpy as np

from .errors import ConfigurationError

__all__ = ["MAX_PERIOD", "check_period", "numeric_array", "check_array", "fail", "check_integer", "check_number", "check_bool", "check_choice", "check_optional_positive",
           "check_optional_integer", "check_string"]


def fail(name: str, value: Any, reason: str) -> None:
    """Raise the :class:`~mpcvs.errors.ConfigurationError` of field ``name`` holding ``value``.

    Parameters
    ----------
    name : str
        The field's name (for the error message).
    value : object
        The value to check.
    reason : str
        What is wrong.
    """
    raise ConfigurationError(f"{name} = {value!r}: {reason}")


def _is_bool(value: Any) -> bool:
    return isinstance(value, (bool, np.bool_))


def check_integer(name: str, value: Any, minimum: int | None = None, maximum: int | None = None) -> int:
    """An integer (``int`` or NumPy integer, never a bool or a float) in ``[minimum, maximum]``.

    Parameters
    ----------
    name : str
        The field's name (for the error message).
    value : object
        The value to check.
    minimum, maximum : int, optional
        Inclusive bounds.

    Returns
    -------
    int
        The integer.
    """
    bounds = _bounds_text(minimum, maximum)
    if _is_bool(value) or not isinstance(value, numbers.Integral):
        fail(name, value, "must be an integer" + bounds)
    if (minimum is not None and value < minimum) or (maximum is not None and value > maximum):
        fail(name, value, "must be an integer" + bounds)
    return int(value)


def check_optional_integer(name: str, value: Any, minimum: int | None = None,
                           maximum: int | None = None) -> int | None:
    """None, or :func:`check_integer`.

    Parameters
    ----------
    name : str
        The field's name (for the error message).
    value : object
        The value to check.
    minimum, maximum : int, optional
        Inclusive bounds.

    Returns
    -------
    int or None
        The integer, or None.
    """
    if value is None:
        return None
    try:
        return check_integer(name, value, minimum, maximum)
    except ConfigurationError:
        fail(name, value, "must be None or an integer" + _bounds_text(minimum, maximum))
        raise  # pragma: no cover - fail raises


def check_number(name: str, value: Any, *, minimum: float | None = None, maximum: float | None = None,
                 positive: bool = False, allow_inf: bool = False) -> float:
    """A real number (never a bool, a string or NaN), finite unless ``allow_inf``.

    ``minimum`` and ``maximum`` are inclusive; ``positive`` asks for ``value > 0``.

    Parameters
    ----------
    name : str
        The field's name (for the error message).
    value : object
        The value to check.
    minimum, maximum : float, optional
        Inclusive bounds.
    positive : bool, optional
        Require ``value > 0``.
    allow_inf : bool, optional
        Accept infinities.

    Returns
    -------
    float
        The number.
    """
    what = ("a number" if allow_inf else "a finite number") + _bounds_text(minimum, maximum) + \
        (" > 0" if positive else "")
    if _is_bool(value) or not isinstance(value, numbers.Real):
        fail(name, value, f"must be {what}")
    x = float(value)
    if math.isnan(x) or (math.isinf(x) and not allow_inf):
        fail(name, value, f"must be {what}")
    if (minimum is not None and x < minimum) or (maximum is not None and x > maximum) or (positive and x <= 0):
        fail(name, value, f"must be {what}")
    return value


def _not_a_number(value: Any) -> bool:
    """A bool, a string or bytes, anywhere in nested lists and tuples (NumPy would turn them into
    numbers: ``np.asarray(["0.1", True], float)``)."""
    if isinstance(value, (bool, np.bool_, str, bytes)):
        return True
    if isinstance(value, (list, tuple)):
        return any(_not_a_number(v) for v in value)
    return False


def numeric_array(value: Any) -> np.ndarray:
    """``value`` as a float array when it holds numbers only (integers, floats, their NumPy types);
    raises TypeError for strings, bools, objects or ragged nesting.

    Parameters
    ----------
    value : object
        Number, sequence or array.

    Returns
    -------
    numpy.ndarray
        The float array.
    """
    if _not_a_number(value) or (isinstance(value, np.ndarray) and value.dtype.kind not in "iuf"):
        raise TypeError("not an array of numbers")
    try:
        return np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise TypeError("not an array of numbers") from None


def check_array(name: str, value: Any, shape: tuple[int | None, ...] | None = None, *,
                finite: bool = True) -> np.ndarray:
    """A float array of numbers only (:func:`numeric_array`), of ``shape`` (None: any length of
    that axis) when given, finite when ``finite``; errors name ``name`` and the value.

    Parameters
    ----------
    name : str
        The field's name (for the error message).
    value : object
        The value to check.
    shape : tuple of (int or None), optional
        Required shape, None for any length of an axis.
    finite : bool, optional
        Refuse NaN and infinities.

    Returns
    -------
    numpy.ndarray
        The float array.
    """
    want = "an array of numbers" if shape is None else \
        "an array of numbers of shape (" + ", ".join("N" if s is None else str(s) for s in shape) + ")"
    try:
        arr = numeric_array(value)
    except TypeError:
        fail(name, value, f"must be {want}")
    if shape is not None and (arr.ndim != len(shape) or any(s is not None and s != a for s, a in zip(shape, arr.shape))):
        fail(name, value, f"must be {want}, got shape {arr.shape}")
    if finite and not np.isfinite(arr).all():
        fail(name, value, f"must be {want}, all finite")
    return arr


#: The longest control period (s) mpcvs accepts: a servo loop slower than this is not one, and
#: longer periods overflow the exponentials of the plant and of the prediction models.
MAX_PERIOD = 10.0


def check_period(name: str, value: Any) -> float:
    """A control period: a finite number of seconds in ``(0, MAX_PERIOD]``.

    Parameters
    ----------
    name : str
        The field's name (for the error message).
    value : object
        The value to check.

    Returns
    -------
    float
        The period (s).
    """
    check_number(name, value, positive=True)
    if float(value) > MAX_PERIOD:
        fail(name, value, f"must be a control period in (0, {MAX_PERIOD:g}] s")
    return value


def check_optional_positive(name: str, value: Any, *, allow_inf: bool = False) -> float | None:
    """None, or a number > 0 (finite unless ``allow_inf``).

    Parameters
    ----------
    name : str
        The field's name (for the error message).
    value : object
        The value to check.
    allow_inf : bool, optional
        Accept infinity.

    Returns
    -------
    float or None
        The number, or None.
    """
    if value is None:
        return None
    what = "a number > 0" if allow_inf else "a finite number > 0"
    if _is_bool(value) or not isinstance(value, numbers.Real) or math.isnan(float(value)) \
            or float(value) <= 0 or (math.isinf(float(value)) and not allow_inf):
        fail(name, value, f"must be {what} or None")
    return value


def check_bool(name: str, value: Any) -> bool:
    """``True`` or ``False`` (a string such as ``"no"`` or a number is refused).

    Parameters
    ----------
    name : str
        The field's name (for the error message).
    value : object
        The value to check.

    Returns
    -------
    bool
        The value.
    """
    if not _is_bool(value):
        fail(name, value, "must be true or false")
    return bool(value)


def check_string(name: str, value: Any, *, optional: bool = False) -> str | None:
    """A non-empty string (or None when ``optional``).

    Parameters
    ----------
    name : str
        The field's name (for the error message).
    value : object
        The value to check.
    optional : bool, optional
        Accept None.

    Returns
    -------
    str or None
        The string.
    """
    if value is None and optional:
        return None
    if not isinstance(value, str) or not value.strip():
        fail(name, value, "must be a non-empty string" + (" or None" if optional else ""))
    return value


def check_choice(name: str, value: Any, choices: Collection[Any]) -> Any:
    """One of ``choices`` (compared by type and value, so ``True`` is not ``1``).

    Parameters
    ----------
    name : str
        The field's name (for the error message).
    value : object
        The value to check.
    choices : collection
        The allowed values.

    Returns
    -------
    object
        The value.
    """
    for choice in choices:
        if type(value) is type(choice) and value == choice:
            return value
    fail(name, value, "must be one of " + ", ".join(repr(c) for c in choices))
    raise AssertionError  # pragma: no cover - fail raises


def _bounds_text(minimum: float | None, maximum: float | None) -> str:
    if minimum is not None and maximum is not None:
        return f" in [{minimum:g}, {maximum:g}]"
    if minimum is not None:
        return f" >= {minimum:g}"
    if maximum is not None:
        return f" <= {maximum:g}"
    return ""
