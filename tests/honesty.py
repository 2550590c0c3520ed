"""The honesty suite's walker: everything a method can reach from what it is handed."""

from __future__ import annotations

import dataclasses
import types
from typing import Any

import numpy as np


def reachable(root: Any, limit: int = 400_000) -> list[Any]:
    """Every object reachable from ``root``: attributes (``vars``/``__dict__``, ``__slots__``,
    dataclass fields, properties are not called), container items, closures of functions and
    bound methods. Private attributes are followed too: a method that walks them is caught."""
    seen: set[int] = set()
    stack: list[Any] = [root]
    out: list[Any] = []
    while stack and len(out) < limit:
        obj = stack.pop()
        if id(obj) in seen or isinstance(obj, str | bytes | int | float | bool | type(None)):
            continue
        if isinstance(obj, type | types.ModuleType):
            continue  # classes and modules hold code, not a mission's state
        seen.add(id(obj))
        out.append(obj)
        if isinstance(obj, dict):
            stack.extend(obj.keys())
            stack.extend(obj.values())
        elif isinstance(obj, list | tuple | set | frozenset):
            stack.extend(obj)
        elif hasattr(obj, "__len__") and hasattr(obj, "maxlen"):  # deque
            stack.extend(obj)
        elif isinstance(obj, np.ndarray):
            if obj.base is not None:
                stack.append(obj.base)
            if obj.dtype == object:
                stack.extend(obj.ravel().tolist())
        elif isinstance(obj, np.random.Generator):
            continue
        elif isinstance(obj, types.MethodType):
            stack.append(obj.__self__)
            stack.append(obj.__func__)
        elif isinstance(obj, types.FunctionType):
            for cell in obj.__closure__ or ():
                try:
                    stack.append(cell.cell_contents)
                except ValueError:  # an empty cell
                    pass
            stack.extend(obj.__defaults__ or ())
        else:
            if dataclasses.is_dataclass(obj):
                stack.extend(getattr(obj, f.name) for f in dataclasses.fields(obj))
            stack.extend(getattr(obj, "__dict__", {}).values())
            for klass in type(obj).__mro__:
                for slot in getattr(klass, "__slots__", ()):
                    if hasattr(obj, slot):
                        stack.append(getattr(obj, slot))
    return out
