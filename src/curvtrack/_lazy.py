"""Names of a package that load from their modules on first use (PEP 562), so that
``import curvtrack`` and ``import curvtrack.sweep`` stay cheap, as scientific Python's
``lazy_loader.attach`` does it."""

from __future__ import annotations

import importlib
import sys
from collections.abc import Callable, Mapping
from typing import Any


def attach(
    package: str, homes: Mapping[str, str]
) -> tuple[Callable[[str], Any], Callable[[], list[str]]]:
    """The ``__getattr__`` and ``__dir__`` of ``package``, for the names of ``homes`` (each
    name's module). ``__dir__`` lists them with what the package holds already, so that
    ``dir()``, completion and ``help()`` show them before their first use."""

    def __getattr__(name: str) -> Any:
        if name in homes:
            return getattr(importlib.import_module(homes[name]), name)
        raise AttributeError(f"module {package!r} has no attribute {name!r}")

    def __dir__() -> list[str]:
        return sorted({*vars(sys.modules[package]), *homes})

    return __getattr__, __dir__
