"""Package attributes imported on first use (stdlib only): a package's ``__getattr__`` built from a
table of its public names, so that importing the package loads none of its submodules."""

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
