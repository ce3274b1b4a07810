"""Package attributes imported on first use (stdlib only): a package's ``__getattr__``, ``__dir__``
and ``__all__`` built from a table of its public names, so that importing the package loads none
of its submodules while ``dir()``, tab completion and ``from package import *`` still see them."""

from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping


def lazy_getattr(namespace: dict, exports: Mapping[str, str]) -> Callable[[str], object]:
    """The module ``__getattr__`` of the package whose globals are ``namespace``: a name of
    ``exports`` (public name -> the module that defines it) is imported on first use and kept in
    ``namespace``; any other name raises ``AttributeError`` naming the package."""
    package = namespace["__name__"]

    def __getattr__(name: str):
        module = exports.get(name)
        if module is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(module), name)
        namespace[name] = value
        return value

    return __getattr__


def lazy_exports(namespace: dict, exports: Mapping[str, str]) -> None:
    """Make ``exports`` (public name -> the module that defines it) the public API of the package
    whose globals are ``namespace``: sets its ``__all__`` (sorted), its ``__getattr__``
    (:func:`lazy_getattr`) and a ``__dir__`` that lists the names not yet imported too."""
    namespace["__all__"] = sorted(exports)
    namespace["__getattr__"] = lazy_getattr(namespace, exports)

    def __dir__() -> list[str]:
        return sorted(set(namespace) | set(exports))

    namespace["__dir__"] = __dir__
