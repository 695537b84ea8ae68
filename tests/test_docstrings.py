"""Every public definition of mpcvs has a numpydoc docstring whose Parameters agree with its signature.

Public means: named in a module's ``__all__`` (and defined in that module), not starting with ``_``;
for a public class also its methods and properties defined in the class body whose names do not
start with ``_`` (an override without a docstring of its own inherits its base's, checked there). Each is validated by ``numpydoc.validate.validate`` and fails on these codes:

- GL08  the object has no docstring
- SS01  no one-line summary at the start
- PR01  a parameter of the signature is not documented
- PR02  a documented parameter is not in the signature
- PR03  the documented parameters are not in the signature's order
- RT01  no Returns section although the function returns a value

Classes are checked against their constructor's signature (dataclass fields included; a field
documented under Attributes counts as documented), properties only for GL08 and SS01 (they take no
parameters and describe a value).
"""

from __future__ import annotations

import importlib
import inspect
import pkgutil

import pytest

numpydoc_validate = pytest.importorskip("numpydoc.validate")

import mpcvs  # noqa: E402

CODES = frozenset({"GL08", "SS01", "PR01", "PR02", "PR03", "RT01"})
PROPERTY_CODES = frozenset({"GL08", "SS01"})

def module_names() -> list[str]:
    """Every module of the mpcvs package, the package itself included, sorted."""
    names = ["mpcvs"]
    names += [info.name for info in pkgutil.walk_packages(mpcvs.__path__, prefix="mpcvs.")]
    return sorted(names)


def _inherits_its_docstring(cls: type, attribute: str, value: object) -> bool:
    """An override without a docstring of its own, of a base-class definition that has one: it is
    documented by the base's docstring (as Sphinx shows it), which is checked where it is defined."""
    function = value.fget if isinstance(value, property) else getattr(value, "__func__", value)
    if getattr(function, "__doc__", None):
        return False
    return any(getattr(vars(base).get(attribute), "__doc__", None) for base in cls.__mro__[1:])


def public_definitions(module_name: str) -> list[tuple[str, frozenset[str]]]:
    """The dotted names of the public definitions of one module and the codes each is checked on."""
    module = importlib.import_module(module_name)
    found: list[tuple[str, frozenset[str]]] = []
    for name in getattr(module, "__all__", ()):
        if name.startswith("_"):
            continue
        obj = getattr(module, name)
        if not (inspect.isclass(obj) or inspect.isfunction(obj)):
            continue  # constants and instances have no signature to check
        if getattr(obj, "__module__", None) != module_name:
            continue  # a re-export: checked in the module that defines it
        found.append((f"{module_name}.{name}", CODES))
        if inspect.isclass(obj):
            for attribute, value in vars(obj).items():
                if attribute.startswith("_") or _inherits_its_docstring(obj, attribute, value):
                    continue
                function = getattr(value, "__func__", value)
                if not str(getattr(function, "__module__", None) or "mpcvs").startswith("mpcvs"):
                    continue  # an alias of a library's function (NumpyOps.sin = numpy.sin): its docs
                if isinstance(value, property):
                    found.append((f"{module_name}.{name}.{attribute}", PROPERTY_CODES))
                elif isinstance(value, (staticmethod, classmethod)) or inspect.isfunction(value):
                    found.append((f"{module_name}.{name}.{attribute}", CODES))
    return found


def all_definitions() -> list[tuple[str, frozenset[str]]]:
    """The public definitions of every module."""
    return [item for module in module_names() for item in public_definitions(module)]


def _load(dotted: str) -> object:
    """The object of a dotted name: the longest importable module prefix, then attributes (a
    class's own ``__dict__`` entry, so that a property is the property object)."""
    parts = dotted.split(".")
    for cut in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:cut]))
        except ImportError:
            continue
        for name in parts[cut:]:
            obj = vars(obj)[name] if inspect.isclass(obj) and name in vars(obj) else getattr(obj, name)
        return obj
    raise ImportError(dotted)


def docstring_errors(dotted: str, codes: frozenset[str]) -> list[str]:
    """The numpydoc errors of one definition among ``codes``, each as ``'CODE message'``.

    A class's constructor parameters may be documented in its Parameters or, the dataclass way,
    its Attributes section (a field is both); a protocol's ``*args, **kwargs`` need no entry.
    """
    obj = _load(dotted)
    if isinstance(obj, property) and not obj.__doc__:
        return ["GL08 The object does not have a docstring"]  # numpydoc fails on a lambda's source
    try:
        result = numpydoc_validate.validate(dotted)
    except Exception as exc:  # an object numpydoc cannot read is reported, not skipped
        return [f"ERROR numpydoc could not validate it: {exc!r}"]
    errors = [(code, message) for code, message in result["errors"] if code in codes]
    if inspect.isclass(obj) and any(code == "PR01" for code, _ in errors):
        validator = numpydoc_validate.Validator(numpydoc_validate.get_doc_object(obj))
        attributes = {name.strip() for a in validator.doc["Attributes"] for name in a.name.split(",")}
        documented = set(validator.doc_parameters) | attributes
        protocol = getattr(obj, "_is_protocol", False)
        missing = [name for name in validator.signature_parameters
                   if name not in documented and not (protocol and name.startswith("*"))]
        errors = [(code, message) for code, message in errors if code != "PR01"]
        if missing:
            errors.append(("PR01", f"Parameters {missing} not documented"))
    return [f"{code} {message}" for code, message in errors]


DEFINITIONS = all_definitions()


def test_there_are_public_definitions_to_check():
    assert len(DEFINITIONS) > 100
    assert any(name == "mpcvs.geometry.skew" for name, _ in DEFINITIONS)


def test_validator_catches_a_bad_docstring():
    """The checks themselves fail on a docstring that disagrees with its signature."""

    def documented_wrongly(a, b):
        """Add two numbers.

        Parameters
        ----------
        a : float
            First.
        c : float
            Not a parameter.
        """
        return a + b

    import sys
    module = sys.modules[__name__]
    module.documented_wrongly = documented_wrongly
    try:
        codes = {e.split()[0] for e in docstring_errors(f"{__name__}.documented_wrongly", CODES)}
    finally:
        del module.documented_wrongly
    assert {"PR01", "PR02", "RT01"} <= codes


@pytest.mark.parametrize("dotted, codes", DEFINITIONS, ids=[name for name, _ in DEFINITIONS])
def test_public_definition_has_a_numpydoc_docstring(dotted, codes):
    errors = docstring_errors(dotted, codes)
    assert not errors, f"{dotted}:\n  " + "\n  ".join(errors)


if __name__ == "__main__":  # python tests/test_docstrings.py: the failing definitions
    failing = 0
    for module in module_names():
        for dotted, codes in public_definitions(module):
            errors = docstring_errors(dotted, codes)
            if errors:
                failing += 1
                print(f"{dotted}: {'; '.join(errors)}")
    print(f"{failing} of {len(DEFINITIONS)} public definitions fail")
