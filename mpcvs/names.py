"""Lookup by name: one mechanism for controllers, feature sets, estimators and rigs.

A :class:`Registry` maps a name to an :class:`Entry`: a builder and a one-line description. A
name it does not hold, written ``"package.module:Name"``, is the user's own object, imported
(:func:`import_object`) and then used as a registered builder would be; callers that take keywords
read them after a second colon (``"mylab.servo:MyLaw:gain=2"``, :func:`mpcvs.registry.parse_spec`).
Every error names the field and the value, in one wording for the four kinds:
``"<field> = '<spec>': unknown <kind> '<name>'; available: a, b (or 'package.module:Name')"``.
"""

from __future__ import annotations

import importlib
from collections.abc import Iterator, MutableMapping
from dataclasses import dataclass
from typing import Any, Callable

from .errors import ConfigurationError

__all__ = ["Entry", "Registry", "import_object", "is_import_name"]


@dataclass(frozen=True)
class Entry:
    """A registered object: how to build it and a one-line description."""

    name: str
    builder: Callable[..., Any]
    description: str


def is_import_name(name: str) -> bool:
    """True for ``"package.module:Name"`` (a module part, a colon, an attribute part)."""
    module, sep, attribute = name.partition(":")
    return bool(sep and module.strip() and attribute.strip())


def import_object(spec: str, field: str) -> Any:
    """The object named by ``"package.module:Name"``; errors name ``field`` and the spec."""
    module_name, _, attribute = spec.partition(":")
    try:
        module = importlib.import_module(module_name)
    except Exception as exc:  # ImportError, or the module's own SyntaxError, NameError ... at import
        raise ConfigurationError(f"{field} = {spec!r}: cannot import {module_name!r} "
                                 f"({type(exc).__name__}: {exc})") from None
    try:
        return getattr(module, attribute)
    except AttributeError:
        raise ConfigurationError(f"{field} = {spec!r}: module {module_name!r} has no {attribute!r}") from None


class Registry(MutableMapping[str, Entry]):
    """Names -> :class:`Entry` of one kind of object (module docstring).

    Parameters
    ----------
    kind : str
        What the entries are, for messages (``"controller"``, ``"feature set"``, ``"rig"`` ...).
    base : type
        What a built object (or, for :meth:`resolve_class`, the class) must be an instance (a
        subclass) of.
    alternatives : str
        What else the field accepts, for the message of an unknown name.
    """

    def __init__(self, kind: str, base: type, alternatives: str = "'package.module:Name'"):
        self.kind, self.base, self.alternatives = kind, base, alternatives
        self._entries: dict[str, Entry] = {}

    def register(self, name: str, builder: Callable[..., Any], description: str) -> None:
        """Make ``builder`` available as ``name``."""
        self._entries[name] = Entry(name, builder, description)

    def __getitem__(self, name: str) -> Entry:
        return self._entries[name]

    def __setitem__(self, name: str, entry: Entry) -> None:
        self._entries[name] = entry

    def __delitem__(self, name: str) -> None:
        del self._entries[name]

    def __iter__(self) -> Iterator[str]:
        return iter(self._entries)

    def __len__(self) -> int:
        return len(self._entries)

    def builder(self, name: str, field: str, spec: str | None = None) -> Callable[..., Any]:
        """The builder of the registered ``name`` or the user's ``"package.module:Name"``;
        ``spec`` (default ``name``) is the value the error messages quote."""
        spec = name if spec is None else spec
        if isinstance(name, str) and name in self._entries:
            return self._entries[name].builder
        if isinstance(name, str) and is_import_name(name):
            found = import_object(name, field)
            if not callable(found):
                raise ConfigurationError(f"{field} = {spec!r}: {name!r} is not a class or a factory")
            return found
        raise ConfigurationError(f"{field} = {spec!r}: unknown {self.kind} {name!r}; available: "
                                 f"{', '.join(sorted(self._entries))} (or {self.alternatives})")

    def build(self, name: str, field: str, args: tuple[Any, ...] = (), kwargs: dict[str, Any] | None = None,
              spec: str | None = None) -> Any:
        """``builder(*args, **kwargs)`` checked to be a ``base``; a builder's failure (the user's,
        say) is a :class:`~mpcvs.errors.ConfigurationError` naming the field and the spec."""
        spec = name if spec is None else spec
        builder = self.builder(name, field, spec)
        try:
            made = builder(*args, **(kwargs or {}))
        except (TypeError, ConfigurationError) as exc:
            raise ConfigurationError(f"{field} = {spec!r}: {exc}") from None
        except Exception as exc:  # named, without a traceback
            raise ConfigurationError(f"{field} = {spec!r}: {type(exc).__name__}: {exc}") from None
        if not isinstance(made, self.base):
            raise ConfigurationError(f"{field} = {spec!r}: {type(made).__name__} is not a mpcvs {self.base.__name__}")
        return made

    def resolve_class(self, name: str, field: str) -> type:
        """The class registered as ``name`` or named ``"package.module:Name"``, checked to be a
        subclass of ``base`` (for kinds built by a class method, as rigs are by ``placed``)."""
        cls = self.builder(name, field)
        if not (isinstance(cls, type) and issubclass(cls, self.base)):
            raise ConfigurationError(f"{field} = {name!r}: not a mpcvs {self.base.__name__} subclass")
        return cls
