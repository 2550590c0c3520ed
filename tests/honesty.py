"""Shared test helper: walk everything a method can reach, looking for ground truth."""

import dataclasses

import numpy as np


def reachable(root, limit=200_000):
    """Every object reachable from ``root`` through attributes, containers and dataclass fields."""
    seen, stack, out = set(), [root], []
    while stack and len(out) < limit:
        obj = stack.pop()
        if id(obj) in seen or isinstance(obj, str | bytes | int | float | bool | type(None)):
            continue
        seen.add(id(obj))
        out.append(obj)
        if isinstance(obj, dict):
            stack.extend(obj.keys())
            stack.extend(obj.values())
        elif isinstance(obj, list | tuple | set | frozenset):
            stack.extend(obj)
        elif hasattr(obj, "__len__") and hasattr(obj, "maxlen"):  # deque
            stack.extend(obj)
        elif isinstance(obj, np.ndarray | np.random.Generator):
            continue
        else:
            if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
                stack.extend(getattr(obj, f.name) for f in dataclasses.fields(obj))
            stack.extend(getattr(obj, "__dict__", {}).values())
            for slot in getattr(type(obj), "__slots__", ()):
                if hasattr(obj, slot):
                    stack.append(getattr(obj, slot))
    return out
