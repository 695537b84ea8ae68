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
    """A registered object: how to build it and a one-line description.

    Attributes
    ----------
    name : str
        The name it is registered as.
    builder : callable
        A class or a factory.
    description : str
        One line, for listings.
    """

    name: str
    builder: Callable[..., Any]
    description: str


def is_import_name(name: str) -> bool:
    """Whether ``name`` is written ``"package.module:Name"``.

    Parameters
    ----------
    name : str
        The name.

    Returns
    -------
    bool
        True when it has a module part, a colon and an attribute part.
    """
    module, sep, attribute = name.partition(":")
    return bool(sep and module.strip() and attribute.strip())


def import_object(spec: str, field: str) -> Any:
    """The object named by ``"package.module:Name"``.

    Parameters
    ----------
    spec : str
        ``"package.module:Name"``.
    field : str
        The field the name was given in, for the messages.

    Returns
    -------
    object
        The module's attribute.

    Raises
    ------
    ConfigurationError
        Naming ``field`` and the spec when the module cannot be imported or has no such attribute.
    """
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
        """Make ``builder`` available as ``name``.

        Parameters
        ----------
        name : str
            The name.
        builder : callable
            A class or a factory.
        description : str
            One line, for listings.
        """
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
        """The builder of the registered ``name`` or the user's ``"package.module:Name"``.

        Parameters
        ----------
        name : str
            A registered name or ``"package.module:Name"``.
        field : str
            The field the name was given in, for the messages.
        spec : str, optional
            The value the error messages quote (``name`` by default).

        Returns
        -------
        callable
            The builder.

        Raises
        ------
        ConfigurationError
            When the name is unknown or the imported object is not callable.
        """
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
        """Build ``name``: ``builder(*args, **kwargs)``, checked to be a ``base``.

        Parameters
        ----------
        name : str
            A registered name or ``"package.module:Name"``.
        field : str
            The field the name was given in, for the messages.
        args : tuple, optional
            Positional arguments of the builder.
        kwargs : dict, optional
            Keyword arguments of the builder.
        spec : str, optional
            The value the error messages quote (``name`` by default).

        Returns
        -------
        object
            The built instance of ``base``.

        Raises
        ------
        ConfigurationError
            Naming the field and the spec when the name is unknown, the builder fails (the user's,
            say) or what it builds is not a ``base``.
        """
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
        """The class registered as ``name`` or named ``"package.module:Name"``.

        For kinds built by a class method, as rigs are by ``placed``.

        Parameters
        ----------
        name : str
            A registered name or ``"package.module:Name"``.
        field : str
            The field the name was given in, for the messages.

        Returns
        -------
        type
            The class, a subclass of ``base``.

        Raises
        ------
        ConfigurationError
            When the name is unknown or not a subclass of ``base``.
        """
        cls = self.builder(name, field)
        if not (isinstance(cls, type) and issubclass(cls, self.base)):
            raise ConfigurationError(f"{field} = {name!r}: not a mpcvs {self.base.__name__} subclass")
        return cls
