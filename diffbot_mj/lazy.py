"""A lazy front door: a package whose ``__init__`` loads nothing until one of its names is used.

A package with a lazy door lists its names and the private module that owns each (``_EXPORTS``) and hands
the map to :func:`front_door`; ``import diffbot_mj.report`` then costs nothing, and ``report.plot_dynamics``
imports ``report._plots`` (and matplotlib) the first time it is read. The architecture test reads the same
``_EXPORTS`` to follow an import through the door to the module that owns the name.
"""

from __future__ import annotations

import importlib
from typing import Any, Callable, Mapping

__all__ = ["front_door"]


def front_door(package: str, exports: Mapping[str, str],
               namespace: dict[str, Any]) -> tuple[Callable[[str], Any], Callable[[], list[str]]]:
    """The module-level ``__getattr__`` and ``__dir__`` of a lazy front door.

    Args:
        package: the package's ``__name__``.
        exports: public name -> the module (relative to ``package``, e.g. ``"_plots"``) that defines it.
        namespace: the package's ``globals()``: a name, once imported, is stored there, so the next read does
            not come back here.

    Returns:
        ``(__getattr__, __dir__)`` for the package to assign.
    """
    def __getattr__(name: str) -> Any:
        mod = exports.get(name)
        if mod is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(f".{mod.lstrip('.')}", package), name)
        namespace[name] = value
        return value

    def __dir__() -> list[str]:
        return sorted(set(namespace) | set(exports))

    return __getattr__, __dir__
